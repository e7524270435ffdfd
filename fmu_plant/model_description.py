"""Writes the FMI 2.0 and FMI 3.0 model descriptions (and FMI 3's build description) from the
variable table of the C sources, so both FMUs describe exactly what ``model.c`` implements."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from fmu_plant.variables import (
    SOURCES,
    Variable,
    dependencies,
    derivatives,
    event_indicators,
    read_config,
    read_variables,
    reinit_states,
    states,
)

DESCRIPTION = (
    "Air-cushion vehicle (hovercraft) plant of Karami & Ghasemi (2020), eq. (3): planar 3-DOF "
    "rigid body with thrust T and rudder delta, viscous and Coulomb friction, body-frame disturbances."
)
LOG_CATEGORIES = {
    "logEvents": "Non-error messages (only with debug logging on)",
    "logStatusWarning": "Warnings",
    "logStatusError": "Errors: bad values, calls in the wrong state, divergence",
}
# Unit name -> SI base-unit exponents.
BASE_UNITS: dict[str, dict[str, int]] = {
    "s": {"s": 1},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "kg": {"kg": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "1/s": {"s": -1},
}


def _fmt(value: float) -> str:
    return repr(float(value))


def units_element(units: set[str]) -> ET.Element:
    """UnitDefinitions of these units (every one in BASE_UNITS)."""
    defs = ET.Element("UnitDefinitions")
    for name in sorted(units):
        if name not in BASE_UNITS:
            raise ValueError(f"unit {name!r} has no BASE_UNITS entry")
        unit = ET.SubElement(defs, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in BASE_UNITS[name].items()})
    return defs


def log_categories_element() -> ET.Element:
    cats = ET.Element("LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", name=name, description=text)
    return cats


def _root(fmi_version: int) -> ET.Element:
    cfg = read_config()
    attrs = {
        "fmiVersion": f"{fmi_version}.0",
        "modelName": cfg["MODEL_IDENTIFIER"],
        "description": DESCRIPTION,
        "version": cfg["MODEL_VERSION"],
        "generationTool": "acv-cosim",
        "variableNamingConvention": "flat",
    }
    token_key = "guid" if fmi_version == 2 else "instantiationToken"
    attrs[token_key] = cfg["INSTANTIATION_TOKEN"]
    if fmi_version == 2:
        attrs["numberOfEventIndicators"] = str(len(event_indicators(read_variables())))
    return ET.Element("fmiModelDescription", attrs)


def _initial_unknowns(variables: list[Variable]) -> list[Variable]:
    """Outputs, states and state derivatives computed during initialization."""
    ders = {v.vr for v in derivatives(variables)} | {v.vr for v in states(variables)}
    return [
        v
        for v in variables
        if v.initial == "calculated" and (v.causality == "output" or v.vr in ders)
    ]


def _common_attrs(v: Variable) -> dict[str, str]:
    attrs = {"name": v.name, "valueReference": str(v.vr), "causality": v.causality, "variability": v.variability}
    if v.initial and v.causality != "input":
        attrs["initial"] = v.initial
    if v.description:
        attrs["description"] = v.description
    return attrs


def _has_start(v: Variable) -> bool:
    return v.causality in ("parameter", "input")


def fmi3_model_description() -> str:
    """modelDescription.xml of the FMI 3.0 FMU (model exchange and co-simulation)."""
    cfg = read_config()
    variables = read_variables()
    root = _root(3)
    ident = cfg["MODEL_IDENTIFIER"]
    caps = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true"}
    ET.SubElement(root, "ModelExchange", modelIdentifier=ident, needsCompletedIntegratorStep="false", **caps)
    ET.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=ident,
        canHandleVariableCommunicationStepSize="true",
        hasEventMode="false",
        providesIntermediateUpdate="false",
        **caps,
    )
    root.append(units_element({v.unit for v in variables if v.unit}))
    root.append(log_categories_element())
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0", stepSize="0.001")
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attrs = _common_attrs(v)
        if v.type == "BOOL":
            if _has_start(v):
                attrs["start"] = "true" if v.start else "false"
            ET.SubElement(mv, "Boolean", attrs)
            continue
        if _has_start(v):
            attrs["start"] = _fmt(v.start)
        if v.unit:
            attrs["unit"] = v.unit
        if v.derivative_of is not None:
            attrs["derivative"] = str(v.derivative_of)
        if v.name in reinit_states():
            attrs["reinit"] = "true"
        ET.SubElement(mv, "Float64", attrs)
    ms = ET.SubElement(root, "ModelStructure")
    vr = {v.name: v.vr for v in variables}
    for v in variables:
        if v.causality == "output":
            ET.SubElement(ms, "Output", valueReference=str(v.vr), **_dependencies(v, vr))
    for v in derivatives(variables):
        ET.SubElement(ms, "ContinuousStateDerivative", valueReference=str(v.vr), **_dependencies(v, vr))
    for v in _initial_unknowns(variables):
        ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr))
    for v in event_indicators(variables):
        ET.SubElement(ms, "EventIndicator", valueReference=str(v.vr))
    return serialize(root)


def _dependencies(v: Variable, number: dict[str, int]) -> dict[str, str]:
    """The variables v depends on (states and inputs), all of kind `dependent`, each by its
    number: the value reference in FMI 3, the 1-based index in FMI 2."""
    names = dependencies().get(v.name)
    if names is None:
        return {}
    return {"dependencies": " ".join(str(number[n]) for n in names),
            "dependenciesKind": " ".join(["dependent"] * len(names))}


def fmi2_model_description() -> str:
    """modelDescription.xml of the FMI 2.0 FMU (model exchange and co-simulation)."""
    cfg = read_config()
    variables = read_variables()
    root = _root(2)
    ident = cfg["MODEL_IDENTIFIER"]
    caps = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}
    me = ET.SubElement(root, "ModelExchange", modelIdentifier=ident, completedIntegratorStepNotNeeded="true", **caps)
    cs = ET.SubElement(root, "CoSimulation", modelIdentifier=ident, canHandleVariableCommunicationStepSize="true",
                       **caps)
    for interface in (me, cs):
        files = ET.SubElement(interface, "SourceFiles")
        for name in SOURCES[2]:
            ET.SubElement(files, "File", name=name)
    root.append(units_element({v.unit for v in variables if v.unit}))
    root.append(log_categories_element())
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0", stepSize="0.001")
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.vr: i + 1 for i, v in enumerate(variables)}  # FMI 2 refers to variables by 1-based index
    for v in variables:
        sv = ET.SubElement(mv, "ScalarVariable", _common_attrs(v))
        if v.type == "BOOL":
            ET.SubElement(sv, "Boolean", {"start": "true" if v.start else "false"} if _has_start(v) else {})
            continue
        attrs = {}
        if _has_start(v):
            attrs["start"] = _fmt(v.start)
        if v.unit:
            attrs["unit"] = v.unit
        if v.derivative_of is not None:
            attrs["derivative"] = str(index[v.derivative_of])
        if v.name in reinit_states():
            attrs["reinit"] = "true"
        ET.SubElement(sv, "Real", attrs)
    ms = ET.SubElement(root, "ModelStructure")
    by_name = {v.name: index[v.vr] for v in variables}
    for tag, group in (
        ("Outputs", [v for v in variables if v.causality == "output"]),
        ("Derivatives", derivatives(variables)),
        ("InitialUnknowns", sorted(_initial_unknowns(variables), key=lambda v: index[v.vr])),
    ):
        el = ET.SubElement(ms, tag)
        for v in group:
            deps = _dependencies(v, by_name) if tag != "InitialUnknowns" else {}
            ET.SubElement(el, "Unknown", index=str(index[v.vr]), **deps)
    return serialize(root)


def fmi3_build_description() -> str:
    """sources/buildDescription.xml of the FMI 3.0 FMU."""
    cfg = read_config()
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=cfg["MODEL_IDENTIFIER"])
    files = ET.SubElement(bc, "SourceFileSet", language="C99")
    for name in SOURCES[3]:
        ET.SubElement(files, "SourceFile", name=name)
    return serialize(root)


def serialize(root: ET.Element) -> str:
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
