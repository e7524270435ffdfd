"""The layout as docs/architecture.md draws it: each room imports only the rooms below it, no
module imports itself round a circle (function-local imports included), and nothing grows past
the size a reader can hold. Read from the sources' own import statements (ast)."""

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
    "controller_runtime.identify": {*BASE, "controller_runtime.control", "controller_runtime.log",
                                    "controller_runtime.scenario", "controller_runtime.runtime", "fmu_plant"},
    "controller_runtime.export": {*BASE, "controller_runtime.runtime", "fmu_plant"},
    "controller_runtime.cli": {"controller_runtime", "hil", "fmu_plant"},
    "fmu_plant": set(),
}
# hil's rooms: ArduPilot and PX4 are siblings that never import each other, and nothing below
# them imports either; what both need lives in hil.sitl, hil.bridge, hil.mavlink or hil.craft
RUNTIME = {*BASE, "controller_runtime.control", "controller_runtime.log", "controller_runtime.scenario",
           "controller_runtime.runtime", "fmu_plant"}
ALLOWED |= {
    "hil": set(),  # the package's own __init__
    "hil.mavlink": {*BASE, "controller_runtime.log"},
    "hil.craft": {*BASE, "controller_runtime.scenario"},
    "hil.bridge": {*RUNTIME, "hil.mavlink", "hil.craft"},
    "hil.vehicle": {*RUNTIME, "hil.mavlink", "hil.craft"},
    "hil.sitl": {*RUNTIME, "hil.bridge", "hil.mavlink", "hil.craft"},
    "hil.ardupilot": {*RUNTIME, "hil.sitl", "hil.bridge", "hil.mavlink", "hil.craft"},
    "hil.px4": {*RUNTIME, "hil.sitl", "hil.bridge", "hil.mavlink", "hil.craft"},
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


MODULES = {name for name, _ in _modules()}


def _imports(path: Path) -> set[str]:
    """Every module of ours `path` imports, at the top or inside a function; `from a import b`
    imports a.b where b is a module, and a where it is a name a defines."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            submodules = {f"{node.module}.{a.name}" for a in node.names} & MODULES
            names |= submodules
            if len(submodules) < len(node.names):  # something the package itself defines
                names.add(node.module)
    return {n for n in names if n.split(".")[0] in PACKAGES}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node, or with a self-loop (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                component.append(w)
            component.append(v)
            if len(component) > 1 or v in graph.get(v, ()):
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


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


def test_no_module_imports_itself_round_a_circle():
    graph = {m: {t for t in _imports(p) if t in MODULES and t != m} for m, p in _modules()}
    assert _cycles(graph) == []


def test_no_room_imports_itself_round_a_circle():
    rooms: dict[str, set[str]] = {}
    for module, path in _modules():
        part = _part(module)
        rooms.setdefault(part, set()).update(_part(t) for t in _imports(path) if _part(t) != part)
    assert _cycles(rooms) == []


def test_the_autopilots_are_siblings():
    for module, path in _modules():
        for a, b in (("hil.ardupilot", "hil.px4"), ("hil.px4", "hil.ardupilot")):
            if _part(module) == a:
                assert not any(_part(t) == b for t in _imports(path)), f"{module} imports {b}"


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


def test_each_autopilot_is_one_class_of_the_flight_interface():
    from hil.ardupilot.sitl import ArduPilotSitl
    from hil.px4.sitl import Px4Sitl
    from hil.sitl.flight import Autopilot

    for cls in (ArduPilotSitl, Px4Sitl):
        assert issubclass(cls, Autopilot) and not cls.__abstractmethods__, cls
        assert len(cls.process_name.encode()) <= 15, cls.process_name  # what Linux keeps of a process's name
