"""The sweep file: a scenario, overrides for every run, and what varies from run to run; its
rows, each a complete scenario table, decoded and checked before anything runs, so a
misspelled key or a value a scenario would refuse is an error naming it (exit 2).

```toml
scenario = "paper"                 # a built-in name or a scenario file (relative to this file)
[overrides]                        # every run; dotted keys or tables, as in a scenario file
duration = 5.0
[sweep]
mode = "random"                    # random: `runs` draws from `seed`; grid: every combination
runs = 120
seed = 7
[sweep.vary]                       # dotted scenario keys
"initial.u" = { uniform = [-2.0, 2.0] }
"initial.v" = { normal = [0.0, 1.0] }
"controller.type" = ["fxtsmc", "finite_time_tsmc"]   # a list: choices (random), an axis (grid)
"model_mismatch.mass" = { linspace = [0.8, 1.2, 5] } # grid only
```
Row i of a random sweep draws from its own generator, numpy's default_rng([seed, i]), so a row
is the same whichever worker runs it and whatever else runs."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller_runtime.errors import ConfigError
from controller_runtime.scenario import dotted, load_scenario
from controller_runtime.scenario.loader import read_toml

MAX_RUNS = 1_000_000
_TOP_KEYS = {"scenario", "overrides", "sweep"}
_SWEEP_KEYS = {"mode", "runs", "seed", "vary"}


@dataclass
class SweepSpec:
    """A decoded sweep: where its scenario comes from, the overrides, and one dict of values
    (dotted key -> value) per run."""

    scenario: str
    config: Path | None
    overrides: dict[str, Any]
    mode: str
    seed: int
    vary: dict[str, Any]
    rows: list[dict[str, Any]] = field(default_factory=list)
    text: str = ""
    _controllers: dict[tuple, Any] = field(default_factory=dict, repr=False)

    @property
    def keys(self) -> list[str]:
        return list(self.vary)

    def scenario_for(self, values: dict[str, Any]):
        return load_scenario(self.scenario, self.config, {**self.overrides, **values})

    def controller_for(self, run: int) -> Any:
        """Run `run`'s controller parameters, decoded once for each set of controller.* values."""
        values = self.rows[run]
        key = tuple((k, repr(v)) for k, v in values.items() if k.split(".")[0] == "controller")
        if key not in self._controllers:
            self._controllers[key] = self.scenario_for(values).config.controller
        return self._controllers[key]


def _distribution(key: str, spec: Any, mode: str) -> Any:
    """A varied key's values: a list (choices or an axis) or one of the distributions."""
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(f"sweep.vary.{key} must list at least one value")
        return spec
    if not isinstance(spec, dict) or len(spec) != 1:
        raise ConfigError(f"sweep.vary.{key} must be a list or one of {{uniform, normal, linspace}} = [...], "
                          f"got {spec!r}")
    (kind, args), = spec.items()
    arity = {"uniform": 2, "normal": 2, "linspace": 3}
    if kind not in arity:
        raise ConfigError(f"sweep.vary.{key}: unknown distribution {kind!r} (uniform, normal, linspace)")
    if (not isinstance(args, list) or len(args) != arity[kind]
            or not all(isinstance(a, int | float) and not isinstance(a, bool) and math.isfinite(a) for a in args)):
        raise ConfigError(f"sweep.vary.{key}.{kind} must be {arity[kind]} finite numbers, got {args!r}")
    if kind == "linspace":
        if mode != "grid" or not float(args[2]).is_integer() or args[2] < 1:
            raise ConfigError(f"sweep.vary.{key}.linspace = [a, b, n] needs mode = \"grid\" and a whole n >= 1")
        return [float(x) for x in np.linspace(args[0], args[1], int(args[2]))]
    if mode == "grid":
        raise ConfigError(f"sweep.vary.{key}.{kind} draws at random: use mode = \"random\" (or a list or linspace)")
    if kind == "uniform" and not args[0] < args[1]:
        raise ConfigError(f"sweep.vary.{key}.uniform = [low, high] needs low < high, got {args}")
    if kind == "normal" and not args[1] > 0:
        raise ConfigError(f"sweep.vary.{key}.normal = [mean, sd] needs sd > 0, got {args}")
    return (kind, float(args[0]), float(args[1]))


def _draw(value: Any, rng: np.random.Generator) -> Any:
    if isinstance(value, list):
        return value[int(rng.integers(len(value)))]
    kind, a, b = value
    return float(rng.uniform(a, b)) if kind == "uniform" else float(rng.normal(a, b))


def make_rows(mode: str, vary: dict[str, Any], runs: int, seed: int) -> list[dict[str, Any]]:
    if mode == "grid":
        return [dict(zip(vary, combo, strict=True)) for combo in itertools.product(*vary.values())]
    return [{k: _draw(v, np.random.default_rng([seed, i])) for k, v in vary.items()} for i in range(runs)]


def _checked_table(data: dict[str, Any]) -> tuple[str, dict[str, Any], str, int, int, dict[str, Any]]:
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]} in the sweep file (scenario, overrides, sweep)")
    scenario, overrides, sweep = data.get("scenario", "paper"), data.get("overrides", {}), data.get("sweep", {})
    if not isinstance(scenario, str) or not scenario:
        raise ConfigError(f"scenario must be a built-in name or a scenario file, got {scenario!r}")
    if not isinstance(overrides, dict) or not isinstance(sweep, dict):
        raise ConfigError("overrides and sweep must be tables")
    unknown = sorted(set(sweep) - _SWEEP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key sweep.{unknown[0]} (mode, runs, seed, vary)")
    mode, runs, seed, vary = sweep.get("mode", "random"), sweep.get("runs", 1), sweep.get("seed", 0), \
        sweep.get("vary", {})
    if mode not in ("random", "grid"):
        raise ConfigError(f"sweep.mode must be random or grid, got {mode!r}")
    for name, value in (("runs", runs), ("seed", seed)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 0 or value > MAX_RUNS * 1000:
            raise ConfigError(f"sweep.{name} must be a whole number >= 0, got {value!r}")
    if mode == "random" and not 1 <= runs <= MAX_RUNS:
        raise ConfigError(f"sweep.runs must be 1..{MAX_RUNS}, got {runs}")
    if not isinstance(vary, dict):
        raise ConfigError("sweep.vary must be a table of dotted scenario keys")
    return scenario, overrides, mode, runs, seed, vary


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file: every row's scenario is decoded here, before anything runs."""
    path = Path(path)
    data, text = read_toml(path)
    scenario, overrides, mode, runs, seed, vary = _checked_table(data)
    is_file = scenario.endswith(".toml") or "/" in scenario
    config = (path.parent / scenario) if is_file else None
    spec = SweepSpec(scenario=scenario, config=config, overrides=dotted(overrides), mode=mode, seed=seed,
                     vary={k: _distribution(k, v, mode) for k, v in vary.items()}, text=text)
    spec.rows = make_rows(mode, spec.vary, runs, seed)
    if len(spec.rows) > MAX_RUNS:
        raise ConfigError(f"the grid has {len(spec.rows)} runs, more than {MAX_RUNS}")
    spec.scenario_for({})  # the base: its errors name the overrides' keys
    for i, row in enumerate(spec.rows):
        try:
            spec.scenario_for(row)
        except ConfigError as exc:
            raise ConfigError(f"run {i} ({', '.join(f'{k} = {v!r}' for k, v in row.items())}): {exc}") from None
    return spec
