"""Scenario files: TOML, read as UTF-8, with `extends = "paper"` (a built-in name or a path
relative to the file) resolved by merging this file's tables over the base's. A table whose
`type` differs from the base's replaces it instead of merging (a circle's keys mean nothing to
a figure-eight). Overrides (command-line options, sweep rows) are dotted keys merged the same
way, and the result is decoded once against scenario.schema."""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from controller_runtime.errors import ConfigError
from controller_runtime.scenario.scenario import Scenario
from controller_runtime.scenario.schema import ScenarioConfig
from controller_runtime.scenario.validation import decode

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"
MAX_FILE_BYTES = 1 << 20
_MAX_EXTENDS = 8


def builtin_scenarios() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def _builtin_path(name: str) -> Path:
    path = BUILTIN_DIR / f"{name}.toml"
    if "/" in name or "\\" in name or not path.is_file():
        raise ConfigError(f"no built-in scenario {name!r} (built-in: {', '.join(builtin_scenarios())})")
    return path


def read_toml(path: Path) -> tuple[dict[str, Any], str]:
    """(table, text) of a TOML file; unreadable, non-UTF-8 or invalid files are refused by name.
    Only a regular file is read (not a FIFO, /dev/zero or /dev/urandom, which never end), and at
    most MAX_FILE_BYTES + 1 of it; nesting too deep for the parser is refused, not a crash."""
    try:
        if path.is_dir():
            raise ConfigError(f"scenario file {path} is a directory")
        not_regular = ConfigError(f"scenario file {path} is not a regular file (a device, FIFO or socket)")
        if path.exists() and not path.is_file():
            raise not_regular  # before opening it: a FIFO's open() waits for a writer
        with open(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise not_regular
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read scenario file {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(f"scenario file {path} is larger than {MAX_FILE_BYTES >> 20} MiB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"scenario file {path} is not UTF-8 text (byte {exc.start})") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario file {path} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"scenario file {path} nests tables or arrays too deeply to be a scenario") from None


def copy_tree(value: Any) -> Any:
    """A copy of a TOML value: its tables and arrays new, its scalars (immutable) shared; a
    tenth of copy.deepcopy's time, which a million-row sweep pays per row."""
    if isinstance(value, dict):
        return {k: copy_tree(v) for k, v in value.items()}
    if isinstance(value, list):
        return [copy_tree(v) for v in value]
    return value


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """`over` merged into a copy of `base`, table by table; lists and values replace."""
    out = copy_tree(base)
    for key, value in over.items():
        old = out.get(key)
        if isinstance(value, dict) and isinstance(old, dict) and value.get("type", old.get("type")) == old.get("type"):
            out[key] = merge(old, value)
        else:
            out[key] = copy_tree(value)
    return out


def dotted(overrides: dict[str, Any]) -> dict[str, Any]:
    """{"initial.u": 1.0} -> {"initial": {"u": 1.0}} (tables given as tables pass through)."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        *tables, last = str(key).split(".")
        node = out
        for name in tables:
            nxt = node.setdefault(name, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {key}: {name} is a value, not a table")
            node = nxt
        # a copy: the caller's tables (a sweep's list of them, shared by many rows) are never written into
        node[last] = merge(node[last], value) if isinstance(value, dict) and isinstance(node.get(last), dict) \
            else copy_tree(value)
    return out


def _fmu_beside(data: dict[str, Any], path: Path) -> None:
    """[fmu] path, relative to the file that names it (a file it extends included)."""
    fmu = data.get("fmu")
    if isinstance(fmu, dict) and isinstance(fmu.get("path"), str) and fmu["path"]:
        fmu["path"] = str((path.parent / fmu["path"]).resolve())


def _resolve(path: Path, chain: tuple[Path, ...] = ()) -> tuple[dict[str, Any], str]:
    data, text = read_toml(path)
    _fmu_beside(data, path)
    base_name = data.pop("extends", None)
    if base_name is None:
        return data, text
    if not isinstance(base_name, str) or not base_name:
        raise ConfigError(f"extends must be a built-in scenario name or a file path, got {base_name!r}")
    if len(chain) >= _MAX_EXTENDS:
        raise ConfigError(f"extends chains deeper than {_MAX_EXTENDS} files: {' -> '.join(map(str, chain))}")
    candidate = (path.parent / base_name) if base_name.endswith(".toml") else _builtin_path(base_name)
    base_path = candidate.resolve()
    if base_path in chain or base_path == path.resolve():
        raise ConfigError(f"extends loops back to {base_path}")
    base, _ = _resolve(base_path, (*chain, path.resolve()))
    return merge(base, data), text


def _with_defaults(data: dict[str, Any]) -> dict[str, Any]:
    """`type` may be left out of [controller] (fxtsmc) and [reference] (paper)."""
    for table, default in (("controller", "fxtsmc"), ("reference", "paper")):
        if isinstance(data.get(table), dict):
            data[table] = {"type": default, **data[table]}
    return data


def parse_scenario(data: dict[str, Any], source: str = "", source_name: str = "") -> Scenario:
    """Decode a scenario table (already merged) against the schema."""
    if not isinstance(data, dict):
        raise ConfigError(f"a scenario is a table, got {type(data).__name__}")
    data = _with_defaults(copy_tree(data))
    data.pop("extends", None)
    if source_name and "name" not in data:
        data["name"] = Path(source_name).stem
    return Scenario(decode(ScenarioConfig, data), source=source, source_name=source_name, table=data)


def resolve_scenario(name_or_path: str | None = None, config: str | Path | None = None,
                     overrides: dict[str, Any] | None = None) -> tuple[dict[str, Any], str, str]:
    """(table, source text, file name) that load_scenario decodes: the file and what it extends
    merged, the dotted overrides over them, not yet decoded."""
    path = Path(config) if config is not None else _builtin_path(name_or_path or "paper")
    data, text = _resolve(path)
    data = _with_defaults(data)
    if overrides:
        data = merge(data, dotted(overrides))
    return data, text, path.name


def load_scenario(name_or_path: str | None = None, config: str | Path | None = None,
                  overrides: dict[str, Any] | None = None) -> Scenario:
    """A built-in scenario by name, or a TOML file (--config wins over --scenario), with dotted
    overrides applied before it is decoded."""
    data, text, name = resolve_scenario(name_or_path, config, overrides)
    return parse_scenario(data, source=text, source_name=name)


def with_overrides(scenario: Scenario, duration: float | None = None, rate: float | None = None) -> Scenario:
    """The scenario with command-line --duration / --rate applied and decoded again. A new
    --rate takes the plant rate with it unless the plant rate is still a whole multiple."""
    over: dict[str, Any] = {}
    if duration is not None:
        over["duration"] = duration
    if rate is not None:
        over["rate"] = rate
        plant = scenario.plant_rate
        ratio = plant / rate if isinstance(rate, int | float) and rate > 0 else 0.0
        over["plant_rate"] = plant if ratio >= 1 and abs(ratio - round(ratio)) <= 1e-9 else rate
    if not over:
        return scenario
    return parse_scenario(merge(scenario.table, over), source=scenario.source, source_name=scenario.source_name)
