"""The layout as the architecture says it is: dependencies point one way, and nothing grows
past the size a reader can hold. Read from the sources' own import statements (ast)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("controller_runtime", "hil", "fmu_plant")
# what each part may import of ours (besides itself); the CLI alone joins both sides
BASE = {"controller_runtime.errors", "controller_runtime.exit_status"}  # what every part may import
ALLOWED = {
    "controller_runtime": set(),  # the package's own __init__ (its version)
    "controller_runtime.errors": set(),
    "controller_runtime.exit_status": set(),
    "controller_runtime.control": {*BASE},
    "controller_runtime.log": {*BASE},
    "controller_runtime.scenario": {*BASE, "controller_runtime.control"},
    "controller_runtime.runtime": {*BASE, "controller_runtime.control", "controller_runtime.log",
                                   "controller_runtime.scenario", "controller_runtime", "fmu_plant"},
    "controller_runtime.sweep": {*BASE, "controller_runtime.control", "controller_runtime.log",
                                 "controller_runtime.scenario", "controller_runtime.runtime", "fmu_plant"},
    "controller_runtime.cli": {"controller_runtime", "hil", "fmu_plant"},
    "hil": {*BASE, "controller_runtime.control", "controller_runtime.log",
            "controller_runtime.scenario", "controller_runtime.runtime", "fmu_plant"},
    "fmu_plant": set(),
}
MAX_FILE_LINES = 350
MAX_FUNCTION_LINES = 80


def _modules() -> list[tuple[str, Path]]:
    out = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
            out.append((name, path))
    return out


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return {n for n in names if n.split(".")[0] in PACKAGES}


def _part(module: str) -> str:
    for part in sorted(ALLOWED, key=len, reverse=True):
        if module == part or module.startswith(part + "."):
            return part
    return module


def _within(target: str, allowed: set[str]) -> bool:
    return any(target == a or target.startswith(a + ".") for a in allowed) or target == "controller_runtime"


@pytest.mark.parametrize(("module", "path"), _modules(), ids=[m for m, _ in _modules()])
def test_imports_point_one_way(module, path):
    part = _part(module)
    assert part in ALLOWED and (part != "controller_runtime" or module == part), \
        f"{module} belongs to no part of the layout"
    bad = sorted(t for t in _imports(path) if _part(t) != part and not _within(t, ALLOWED[part]))
    assert not bad, f"{module} ({part}) imports {bad}"


def test_controller_runtime_never_imports_hil_but_in_the_cli():
    offenders = [m for m, p in _modules() if m.startswith("controller_runtime") and not m.startswith(
        "controller_runtime.cli") and any(t.split(".")[0] == "hil" for t in _imports(p))]
    assert offenders == []


@pytest.mark.parametrize(("module", "path"), _modules(), ids=[m for m, _ in _modules()])
def test_files_and_functions_stay_small(module, path):
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_FILE_LINES, f"{path.name}: {len(text.splitlines())} lines"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            assert length <= MAX_FUNCTION_LINES, f"{module}.{node.name}: {length} lines"


def test_the_log_names_the_state_as_the_controller_does():
    from controller_runtime.control import STATE_NAMES
    from controller_runtime.log.messages import TICK_FIELDS
    from controller_runtime.runtime.plant_fmu import OUTPUTS

    assert TICK_FIELDS[1:7] == STATE_NAMES == OUTPUTS[:6]
