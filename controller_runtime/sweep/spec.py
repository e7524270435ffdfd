"""The sweep file: a scenario, overrides for every run, and what varies from run to run; its
rows, each a complete scenario table, counted, then decoded and checked before anything runs,
so a misspelled key or a value a scenario would refuse is an error naming it (exit 2).

```toml
scenario = "paper"                 # a built-in name or a scenario file (relative to this file)
[overrides]                        # every run; dotted keys or tables, as in a scenario file
duration = 5.0
[sweep]
mode = "random"                    # random, lhs, sobol: `runs` rows from `seed`; grid: every combination;
                                   # saltelli: runs * (keys + 2) rows, for [analysis]
runs = 120
seed = 7
[sweep.vary]                       # dotted scenario keys
"initial.u" = { uniform = [-2.0, 2.0] }
"initial.v" = { normal = [0.0, 1.0] }
"controller.type" = ["fxtsmc", "finite_time_tsmc"]   # a list: choices (random, lhs, sobol), an axis (grid)
"model_mismatch.mass" = { linspace = [0.8, 1.2, 5] } # grid only
[analysis]                         # with mode = "saltelli": Sobol' indices of these results columns
sobol_indices = ["rms_position_m", "settling_velocity_s"]
```
How the rows are drawn: sweep.designs."""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller_runtime.errors import ConfigError
from controller_runtime.scenario import dotted, parse_scenario
from controller_runtime.scenario.loader import merge, read_toml, resolve_scenario
from controller_runtime.sweep.designs import MODES, Choice, Design, Distribution, Normal, Uniform

MAX_RUNS = 1_000_000
_TOP_KEYS = {"scenario", "overrides", "sweep", "analysis"}
_SWEEP_KEYS = {"mode", "runs", "seed", "vary"}
_NORMAL_REACH = 9.0  # sd: the farthest a normal draw goes (the inverse CDF at 2^-53 is 8.2 sd)


@dataclass
class SweepSpec:
    """A decoded sweep: where its scenario comes from, that scenario with the overrides merged
    (base), the design (its rows, each a dict of dotted key -> value) and each row's scenario
    digest."""

    scenario: str
    config: Path | None
    mode: str
    seed: int
    vary: dict[str, Distribution]
    rows: Design
    base: dict[str, Any]  # the scenario table with the overrides merged, before any row's values
    source: tuple[str, str] = ("", "")  # the scenario file's text and name
    text: str = ""
    analysis: list[str] = field(default_factory=list)  # the results columns whose Sobol' indices are wanted
    digests: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint64))
    _controllers: dict[tuple, Any] = field(default_factory=dict, repr=False)

    @property
    def keys(self) -> list[str]:
        return list(self.vary)

    @property
    def source_file(self) -> str:
        """The file a changed scenario is blamed on: the scenario file, or the built-in's name."""
        return str(self.config) if self.config is not None else f"the built-in scenario {self.scenario!r}"

    def table_for(self, values: dict[str, Any]) -> dict[str, Any]:
        return merge(self.base, dotted(values)) if values else self.base

    def scenario_for(self, values: dict[str, Any]):
        return parse_scenario(self.table_for(values), source=self.source[0], source_name=self.source[1])

    def digest(self, run: int) -> str:
        """Run `run`'s resolved scenario, as 16 hex digits of its SHA-256 (the resume check)."""
        return f"{int(self.digests[run]):016x}"

    def controller_for(self, run: int) -> Any:
        """Run `run`'s controller parameters, decoded once for each set of controller.* values."""
        values = self.rows[run]
        key = tuple((k, repr(v)) for k, v in values.items() if k.split(".")[0] == "controller")
        if key not in self._controllers:
            self._controllers[key] = self.scenario_for(values).config.controller
        return self._controllers[key]


def table_digest(table: dict[str, Any]) -> int:
    text = json.dumps(table, sort_keys=True, default=str, separators=(",", ":"))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big")


def _numbers(args: Any, n: int) -> bool:
    return (isinstance(args, list) and len(args) == n
            and all(isinstance(a, int | float) and not isinstance(a, bool) and math.isfinite(a) for a in args))


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    return {str: "a string", dict: "a table"}.get(type(value), type(value).__name__)


def _choices(key: str, values: list) -> Choice:
    """A list of one kind of value (numbers, strings, booleans or tables) that a results column holds."""
    if not values:
        raise ConfigError(f"sweep.vary.{key} must list at least one value")
    kinds = sorted({_kind(v) for v in values})
    if len(kinds) > 1:
        raise ConfigError(f"sweep.vary.{key} mixes {' and '.join(kinds)}: a results column holds one kind of value")
    if kinds[0] not in ("a boolean", "a number", "a string", "a table"):
        raise ConfigError(f"sweep.vary.{key} lists {kinds[0]} values: numbers, strings, booleans or tables")
    import pyarrow as pa

    try:
        pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError) as exc:
        raise ConfigError(f"sweep.vary.{key}: its values cannot share a results column ({exc})") from None
    return Choice(tuple(values))


def _distribution(key: str, spec: Any, mode: str) -> Distribution:
    """A varied key's values: a list (choices or an axis) or one of the distributions."""
    if key.split(".")[0] == "extends":
        raise ConfigError("sweep.vary cannot vary extends: a sweep has one scenario (give a scenario file per sweep)")
    if isinstance(spec, list):
        return _choices(key, spec)
    if not isinstance(spec, dict) or len(spec) != 1:
        raise ConfigError(f"sweep.vary.{key} must be a list or one of {{uniform, normal, linspace}} = [...], "
                          f"got {spec!r}")
    (kind, args), = spec.items()
    arity = {"uniform": 2, "normal": 2, "linspace": 3}
    if kind not in arity:
        raise ConfigError(f"sweep.vary.{key}: unknown distribution {kind!r} (uniform, normal, linspace)")
    if not _numbers(args, arity[kind]):
        raise ConfigError(f"sweep.vary.{key}.{kind} must be {arity[kind]} finite numbers, got {args!r}")
    if kind == "linspace":
        if mode != "grid" or not float(args[2]).is_integer() or not 1 <= args[2] <= MAX_RUNS:
            raise ConfigError(f"sweep.vary.{key}.linspace = [a, b, n] needs mode = \"grid\" and a whole n in "
                              f"1..{MAX_RUNS}, got {args!r}")
        if not math.isfinite(float(args[1]) - float(args[0])):
            raise ConfigError(f"sweep.vary.{key}.linspace = [a, b, n]: b - a is not a finite number")
        return Choice(tuple(float(x) for x in np.linspace(args[0], args[1], int(args[2]))))
    if mode == "grid":
        raise ConfigError(f"sweep.vary.{key}.{kind} draws at random: use mode = \"random\", \"lhs\" or \"sobol\" "
                          f"(or a list or linspace)")
    a, b = float(args[0]), float(args[1])
    if kind == "uniform":
        if not a < b or not math.isfinite(b - a):
            raise ConfigError(f"sweep.vary.{key}.uniform = [low, high] needs low < high with high - low a finite "
                              f"number, got {args}")
        return Uniform(a, b)
    if not b > 0 or not (math.isfinite(a - _NORMAL_REACH * b) and math.isfinite(a + _NORMAL_REACH * b)):
        raise ConfigError(f"sweep.vary.{key}.normal = [mean, sd] needs sd > 0 and mean +- {_NORMAL_REACH:g} sd "
                          f"finite, got {args}")
    return Normal(a, b)


def _analysis(data: Any, mode: str, vary: dict[str, Any]) -> list[str]:
    """[analysis] sobol_indices: results columns, with the saltelli design they are estimated from."""
    from controller_runtime.sweep.runs import METRICS

    if not isinstance(data, dict):
        raise ConfigError("analysis must be a table: [analysis] sobol_indices = [results columns]")
    unknown = sorted(set(data) - {"sobol_indices"})
    if unknown:
        raise ConfigError(f"unknown key analysis.{unknown[0]} (sobol_indices)")
    columns = data.get("sobol_indices", [])
    if not isinstance(columns, list) or not columns or not all(isinstance(c, str) for c in columns):
        raise ConfigError("analysis.sobol_indices must list results columns, e.g. [\"rms_position_m\"]")
    bad = [c for c in columns if c not in METRICS]
    if bad:
        raise ConfigError(f"analysis.sobol_indices: {bad[0]!r} is no results column ({', '.join(METRICS)})")
    if mode != "saltelli":
        raise ConfigError("analysis.sobol_indices needs sweep.mode = \"saltelli\", the design Sobol' indices are "
                          "estimated from")
    if not vary:
        raise ConfigError("analysis.sobol_indices needs at least one key in sweep.vary")
    return list(dict.fromkeys(columns))


def _checked_table(data: dict[str, Any]) -> tuple[str, dict[str, Any], str, int, int, dict[str, Any]]:
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]} in the sweep file (scenario, overrides, sweep, analysis)")
    scenario, overrides, sweep = data.get("scenario", "paper"), data.get("overrides", {}), data.get("sweep", {})
    if not isinstance(scenario, str) or not scenario:
        raise ConfigError(f"scenario must be a built-in name or a scenario file, got {scenario!r}")
    if not isinstance(overrides, dict) or not isinstance(sweep, dict):
        raise ConfigError("overrides and sweep must be tables")
    if any(str(k).split(".")[0] == "extends" for k in overrides):
        raise ConfigError("overrides cannot set extends: name the scenario in `scenario = ...` instead")
    unknown = sorted(set(sweep) - _SWEEP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key sweep.{unknown[0]} (mode, runs, seed, vary)")
    mode, runs, seed, vary = sweep.get("mode", "random"), sweep.get("runs", 1), sweep.get("seed", 0), \
        sweep.get("vary", {})
    if mode not in MODES:
        raise ConfigError(f"sweep.mode must be one of {', '.join(MODES)}, got {mode!r}")
    for name, value in (("runs", runs), ("seed", seed)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 0 or value >= 2 ** 63:
            raise ConfigError(f"sweep.{name} must be a whole number >= 0, got {value!r}")
    if mode != "grid" and not 1 <= runs <= MAX_RUNS:
        raise ConfigError(f"sweep.runs must be 1..{MAX_RUNS}, got {runs}")
    if not isinstance(vary, dict):
        raise ConfigError("sweep.vary must be a table of dotted scenario keys")
    return scenario, overrides, mode, runs, seed, vary


def load_sweep(path: str | Path, progress: Callable[[int, int], None] | None = None) -> SweepSpec:
    """Read and check a sweep file: counted first, then every row's scenario decoded (with
    `progress(done, total)` every 2 s), before anything runs."""
    path = Path(path)
    data, text = read_toml(path)
    scenario, overrides, mode, runs, seed, vary = _checked_table(data)
    is_file = scenario.endswith(".toml") or "/" in scenario
    config = (path.parent / scenario) if is_file else None
    dists = {k: _distribution(k, v, mode) for k, v in vary.items()}
    analysis = _analysis(data["analysis"], mode, dists) if "analysis" in data else []
    if mode == "saltelli" and runs * (len(dists) + 2) > MAX_RUNS:
        raise ConfigError(f"sweep.runs = {runs} with {len(dists)} keys is {runs * (len(dists) + 2)} saltelli rows, "
                          f"more than {MAX_RUNS}")
    if mode == "grid":
        size = math.prod(len(d.values) for d in dists.values())
        if size > MAX_RUNS:
            raise ConfigError(f"the grid has {size} runs, more than {MAX_RUNS}")
    base, source, source_name = resolve_scenario(scenario, config, overrides)
    spec = SweepSpec(scenario=scenario, config=config, mode=mode, seed=seed, vary=dists,
                     rows=Design(mode, dists, runs, seed), base=base, source=(source, source_name), text=text,
                     analysis=analysis)
    spec.scenario_for({})  # the base: its errors name the overrides' keys
    _check_rows(spec, progress or _print_progress)
    return spec


def _check_rows(spec: SweepSpec, progress: Callable[[int, int], None]) -> None:
    """Each row's scenario decoded (errors name the run and its values) and digested."""
    n = len(spec.rows)
    spec.digests = np.zeros(n, np.uint64)
    last = time.monotonic()
    for i in range(n):
        row = spec.rows[i]
        try:
            spec.digests[i] = table_digest(spec.scenario_for(row).table)
        except ConfigError as exc:
            raise ConfigError(f"run {i} ({', '.join(f'{k} = {v!r}' for k, v in row.items())}): {exc}") from None
        if time.monotonic() - last >= 2.0:
            progress(i + 1, n)
            last = time.monotonic()


def _print_progress(done: int, total: int) -> None:
    print(f"acv sweep: checking the rows' scenarios: {done}/{total}", file=sys.stderr, flush=True)
