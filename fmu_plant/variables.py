"""The FMU's variable table, read from the C sources (``src/variables.h``, ``src/config.h``).

The C header is the single source of truth: value references, names, causality and start
values used by ``model.c`` are the very rows the model descriptions are written from.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

SOURCE_DIR = Path(__file__).resolve().parent / "src"
SOURCES = {2: ["model.c", "model_common.c", "plant_math.c", "fmi2_functions.c"],
           3: ["model.c", "model_common.c", "plant_math.c", "fmi3_functions.c"]}
HEADERS = ["model.h", "model_data.h", "plant_math.h", "variables.h", "config.h"]

_ROW = re.compile(
    r"X\(\s*(?P<enum>\w+)\s*,\s*(?P<vr>\d+)\s*,\s*\"(?P<name>[^\"]*)\"\s*,\s*(?P<type>\w+)\s*,"
    r"\s*(?P<causality>\w+)\s*,\s*(?P<variability>\w+)\s*,\s*(?P<initial>\w+)\s*,"
    r"\s*(?P<start>[-+0-9.eE]+)\s*,\s*\"(?P<unit>[^\"]*)\"\s*,\s*(?P<derivative>\w+)\s*,"
    r"\s*\"(?P<description>[^\"]*)\"\s*\)"
)
_DEFINE = re.compile(r'#define\s+(\w+)\s+"([^"]*)"')
_DEPENDENCY = re.compile(r'D\(\s*(?P<enum>VR_\w+)\s*,\s*"(?P<names>[^"]*)"\s*\)')


@dataclass(frozen=True)
class Variable:
    """One row of ``MODEL_VARIABLES``."""

    enum: str
    vr: int
    name: str
    type: str  # "REAL" or "BOOL"
    causality: str  # lower case FMI causality
    variability: str
    initial: str | None
    start: float
    unit: str
    derivative_of: int | None  # value reference of the state this is the derivative of
    description: str


def read_config(source_dir: Path = SOURCE_DIR) -> dict[str, str]:
    """The string macros of ``config.h``: MODEL_IDENTIFIER, INSTANTIATION_TOKEN, MODEL_VERSION."""
    return dict(_DEFINE.findall((source_dir / "config.h").read_text()))


def read_variables(source_dir: Path = SOURCE_DIR) -> list[Variable]:
    """Parse the X-macro rows of ``variables.h`` into :class:`Variable` records, by value reference."""
    text = (source_dir / "variables.h").read_text()
    rows = [m.groupdict() for m in _ROW.finditer(text)]
    enum_to_vr = {row["enum"]: int(row["vr"]) for row in rows}
    variables = []
    for row in rows:
        derivative = row["derivative"]
        variables.append(
            Variable(
                enum=row["enum"],
                vr=int(row["vr"]),
                name=row["name"],
                type=row["type"],
                causality=row["causality"].lower(),
                variability=row["variability"].lower(),
                initial=None if row["initial"] == "NONE" else row["initial"].lower(),
                start=float(row["start"]),
                unit=row["unit"],
                derivative_of=None if derivative == "NO_VR" else enum_to_vr[derivative],
                description=row["description"],
            )
        )
    if [v.vr for v in variables] != list(range(len(variables))):
        raise ValueError("variables.h rows must be numbered 0, 1, 2, ... in order")
    return variables


def states(variables: list[Variable]) -> list[Variable]:
    """Continuous states in ModelStructure order: the order of their derivatives in the table."""
    by_vr = {v.vr: v for v in variables}
    order = [v.derivative_of for v in variables if v.derivative_of is not None]
    return [by_vr[vr] for vr in sorted(order)]


def derivatives(variables: list[Variable]) -> list[Variable]:
    """The derivative variables, ordered like :func:`states`."""
    return sorted((v for v in variables if v.derivative_of is not None), key=lambda v: v.derivative_of)


def event_indicators(variables: list[Variable]) -> list[Variable]:
    """The local variables named ``z_*`` that model.c reports as event indicators, in order."""
    return [v for v in variables if v.causality == "local" and v.name.startswith("z_")]


def value_references(source_dir: Path = SOURCE_DIR) -> dict[str, int]:
    """Variable name -> value reference."""
    return {v.name: v.vr for v in read_variables(source_dir)}


def dependencies(source_dir: Path = SOURCE_DIR) -> dict[str, list[str]]:
    """Variable name -> the names (states and inputs) it depends on, from MODEL_DEPENDENCIES."""
    text = (source_dir / "variables.h").read_text()
    by_enum = {v.enum: v.name for v in read_variables(source_dir)}
    return {by_enum[m["enum"]]: m["names"].split() for m in _DEPENDENCY.finditer(text)}


def reinit_states(source_dir: Path = SOURCE_DIR) -> list[str]:
    """The states declared reinit="true" (REINIT_STATES of variables.h)."""
    match = re.search(r'#define\s+REINIT_STATES\s+"([^"]*)"', (source_dir / "variables.h").read_text())
    return match[1].split() if match else []
