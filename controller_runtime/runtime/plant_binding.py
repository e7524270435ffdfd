"""A user's plant FMU bound to the roles the runtime drives: which of its variables is the thrust,
the rudder, each disturbance, each state and state rate, checked against its model description
as the FMI standard defines it before anything runs (`[fmu]` path, variables, start, interface).

Each mapped name must exist, have the role's causality (input, output; a parameter or a state for
a start value), a real type, and, where the FMU declares a unit, one compatible with the role:
its base units (kg, m, s; rad is dimensionless) equal, factor 1 and offset 0 where the FMU defines
the unit, else a name known to mean it. A unit that is not (deg for the rudder) is refused with
the variable named, never converted. The FMU needs a binary for this platform, or sources."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller_runtime.errors import UserError

# role -> (causality, base units as (kg, m, s) exponents)
N, NM, M, RAD, MPS, RADPS, MPS2, RADPS2 = (1, 1, -2), (1, 2, -2), (0, 1, 0), (0, 0, 0), (0, 1, -1), (0, 0, -1), \
    (0, 1, -2), (0, 0, -2)
INPUT_ROLES = {"thrust": N, "rudder": RAD, "F_wu": N, "F_wv": N, "M_wr": NM}
OUTPUT_ROLES = {"x": M, "y": M, "theta": RAD, "u": MPS, "v": MPS, "r": RADPS, "x_dot": MPS, "y_dot": MPS,
                "u_dot": MPS2, "v_dot": MPS2, "r_dot": RADPS2}
REQUIRED = ("thrust", "rudder", "x", "y", "theta", "u", "v", "r")
# the built-in HovercraftPlant's names; a user's FMU is bound by these where [fmu.variables] is silent
BUILTIN_NAMES = {"thrust": "T", "rudder": "delta", **{r: r for r in (*INPUT_ROLES, *OUTPUT_ROLES)
                                                       if r not in ("thrust", "rudder")}}
UNIT_NAMES = {"N": N, "N.m": NM, "N*m": NM, "Nm": NM, "N·m": NM, "m": M, "rad": RAD, "1": RAD, "": RAD,
              "m/s": MPS, "m.s-1": MPS, "rad/s": RADPS, "1/s": RADPS, "s-1": RADPS, "m/s2": MPS2,
              "m/s^2": MPS2, "m.s-2": MPS2, "rad/s2": RADPS2, "rad/s^2": RADPS2, "1/s2": RADPS2}
REAL_TYPES = ("Real", "Float64", "Float32")


@dataclass
class PlantBinding:
    """The FMU's variable for each role (None: it has none), in the runtime's slot order."""

    inputs: dict[str, str | None]
    outputs: dict[str, str | None]
    start: dict[str, float] = field(default_factory=dict)
    builtin: bool = False

    @classmethod
    def of_builtin(cls) -> PlantBinding:
        return cls({r: BUILTIN_NAMES[r] for r in INPUT_ROLES}, {r: BUILTIN_NAMES[r] for r in OUTPUT_ROLES},
                   builtin=True)

    @property
    def complete(self) -> bool:
        return all(self.inputs.values()) and all(self.outputs.values())


def _unit(var: Any) -> str | None:
    if var.unit is not None:
        return var.unit
    declared = getattr(var, "declaredType", None)
    return getattr(declared, "unit", None) if declared is not None else None


def _dimension(md: Any, unit: str) -> tuple[int, int, int] | None:
    """The unit's (kg, m, s) exponents, or None where it is not a plain multiple-free SI unit."""
    for definition in getattr(md, "unitDefinitions", []) or []:
        if definition.name == unit and definition.baseUnit is not None:
            b = definition.baseUnit
            if float(b.factor or 1.0) != 1.0 or float(b.offset or 0.0) != 0.0:
                return None
            return int(b.kg or 0), int(b.m or 0), int(b.s or 0)
    return UNIT_NAMES.get(unit.replace(" ", ""))


def _check_variable(md: Any, variables: dict[str, Any], role: str, name: str, causality: str,
                    expected: tuple[int, int, int]) -> None:
    where = f"[fmu.variables] {role} = {name!r}"
    var = variables.get(name)
    if var is None:
        raise UserError(f"{where}: the FMU has no variable of that name")
    if var.causality != causality:
        raise UserError(f"{where}: the variable is {var.causality}, the {role} must be an {causality}")
    if var.type not in REAL_TYPES:
        raise UserError(f"{where}: the variable is {var.type}, the {role} must be a real (Float64)")
    unit = _unit(var)
    if unit is not None and _dimension(md, unit) != expected:
        raise UserError(f"{where}: the FMU declares its unit {unit!r}, which is not the {role}'s "
                        f"({_unit_name(expected)}); it is refused, not converted")


def _unit_name(dim: tuple[int, int, int]) -> str:
    return next(name for name, d in UNIT_NAMES.items() if d == dim and name)


def bind(md: Any, names: dict[str, str | None], start: dict[str, float]) -> PlantBinding:
    """The binding of a user's FMU: `names` the [fmu.variables] table (None: not given), checked."""
    variables = {v.name: v for v in md.modelVariables}
    chosen: dict[str, str | None] = {}
    for role in (*INPUT_ROLES, *OUTPUT_ROLES):
        given = names.get(role)
        if given is None:  # not given: the built-in's name where the FMU has it, else none
            default = BUILTIN_NAMES[role]
            given = default if default in variables else None
            if given is None and role in REQUIRED:
                raise UserError(f"[fmu.variables] {role}: the FMU has no variable {default!r}; name the "
                                f"variable that is the {role} (acv fmu inspect lists them)")
        chosen[role] = given or None
    for role, name in chosen.items():
        if name is not None:
            causality, dim = ("input", INPUT_ROLES[role]) if role in INPUT_ROLES else ("output", OUTPUT_ROLES[role])
            _check_variable(md, variables, role, name, causality, dim)
    for name in start:
        var = variables.get(name)
        if var is None:
            raise UserError(f"[fmu.start] {name}: the FMU has no variable of that name")
        settable = var.causality == "parameter" and var.variability in ("fixed", "tunable")
        state = var.initial in ("exact", "approx") and var.causality in ("local", "output")
        if not (settable or state) or var.type not in (*REAL_TYPES, "Boolean", "Integer", "Int32"):
            raise UserError(f"[fmu.start] {name}: the variable is a {var.variability} {var.causality} "
                            f"(initial {var.initial}); a start value is for a parameter or an initial state")
    return PlantBinding({r: chosen[r] for r in INPUT_ROLES}, {r: chosen[r] for r in OUTPUT_ROLES}, dict(start))


def platform_problem(path: Path, md: Any, interface: str) -> str:
    """Why the FMU cannot run here ('' when it can): no binary for this platform and no sources."""
    from fmpy import platform, platform_tuple

    kind = md.coSimulation if interface == "cs" else md.modelExchange
    if kind is None:
        offered = " and ".join(k for k, v in (("cs", md.coSimulation), ("me", md.modelExchange)) if v) or "neither"
        return f"it does not offer {'co-simulation' if interface == 'cs' else 'model exchange'} (it offers {offered})"
    folder = platform_tuple if md.fmiVersion.startswith("3") else platform
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    if any(n.startswith(f"binaries/{folder}/{kind.modelIdentifier}.") for n in names):
        return ""
    if any(n.startswith("sources/") and n.endswith(".c") for n in names):
        return ""
    return f"it has no binary for this platform (binaries/{folder}/{kind.modelIdentifier}.so) and no sources to build"
