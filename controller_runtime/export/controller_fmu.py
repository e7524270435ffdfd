"""`acv fmu build --controller`: the scenario's controller as a co-simulation FMU (FMI 2 or 3).

Its binary is compiled from the files the simulated clock's tick loop runs (native/sliding_mode.c,
native/acv_native.h), the controller's model logic (native/fmu/) and the FMI wrappers the plant FMU
is built from (fmu_plant/src/), with a config.h written here for the scenario: the law, allocation
and reference as constants, every parameter with its start value. The same sources go into the FMU's
sources/, so another platform rebuilds it."""

from __future__ import annotations

import hashlib
import shutil
import uuid
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from controller_runtime.export.parameters import FIRST_PARAMETER, INPUTS, OUTPUTS, Parameter, controller_parameters
from fmu_plant.build import build_staged, cmake_options, default_fmu_dir
from fmu_plant.model_description import log_categories_element, serialize, units_element
from fmu_plant.variables import SOURCE_DIR as WRAPPER_DIR

MODEL_IDENTIFIER = "AcvController"
MODEL_VERSION = "1.0.0"
NATIVE_DIR = Path(__file__).resolve().parent.parent / "native"
# file -> folder, as staged into sources/ (config.h is written, the rest copied as they are)
SOURCES = {"model.h": WRAPPER_DIR, "model_common.c": WRAPPER_DIR, "acv_native.h": NATIVE_DIR,
           "sliding_mode.c": NATIVE_DIR, "model_data.h": NATIVE_DIR / "fmu", "controller_model.c": NATIVE_DIR / "fmu"}
COMPILED = ("controller_model.c", "model_common.c", "sliding_mode.c")
# bit for bit the Python controller's operations: no fused multiply-adds (sliding_mode.c's header)
FP_FLAGS = " -ffp-contract=off"
DESCRIPTION = ("Trajectory-tracking sliding-mode controller of Karami & Ghasemi (2020) for an air-cushion vehicle: "
               "guidance (4)-(9), surfaces (12), equivalent control (17)-(18), reaching terms (19)-(21)")


def _wrapper(fmi_version: int) -> str:
    return f"fmi{fmi_version}_functions.c"


def config_header(modes: dict[str, str | int], reference: str, params: list[Parameter], token: str) -> str:
    """config.h of one controller: identity, the constant modes and the parameter table."""
    rows = [f'P({FIRST_PARAMETER + i}, "{p.name}", {p.member}, {float(p.start)!r}, {p.rule}, {int(p.tunable)}, '
            f'"{p.unit}")' for i, p in enumerate(params)]
    return "\n".join([
        "/* Written by acv fmu build --controller (controller_runtime/export/controller_fmu.py) for one scenario. */",
        "#ifndef ACV_CONFIG_H", "#define ACV_CONFIG_H", "",
        f'#define MODEL_IDENTIFIER "{MODEL_IDENTIFIER}"', f'#define INSTANTIATION_TOKEN "{token}"',
        f'#define MODEL_VERSION "{MODEL_VERSION}"', "",
        f"#define CONTROLLER_LAW {modes['law']}", f"#define CONTROLLER_ALLOCATION {modes['allocation']}",
        f"#define CONTROLLER_REFERENCE {reference}", f"#define CONTROLLER_FORCE_REACHING {modes['force_reaching']}",
        f"#define CONTROLLER_SIGMOID_SWITCHING {modes['sigmoid_switching']}",
        f"#define CONTROLLER_LIMITS {modes['limits_enabled']}", "",
        "/* P(value reference, name, ModelData member, start, rule, tunable, unit) */",
        "#define CONTROLLER_PARAMETERS(P) \\", " \\\n".join(rows), "", "#endif", ""])


def _token(modes: dict[str, str | int], reference: str, params: list[Parameter], fmi_version: int) -> str:
    """The instantiation token: a digest of the configuration and of every source file."""
    h = hashlib.sha256(config_header(modes, reference, params, "").encode() + f"fmi{fmi_version}".encode())
    for name, folder in sorted({**SOURCES, _wrapper(fmi_version): WRAPPER_DIR}.items()):
        h.update(name.encode() + b"\0" + (folder / name).read_bytes())
    h.update(Path(__file__).read_bytes() + (Path(__file__).parent / "parameters.py").read_bytes())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16])) + "}"


def _variables(params: list[Parameter]) -> list[dict[str, Any]]:
    """Every variable by value reference: name, causality, variability, unit, start, description."""
    out: list[dict[str, Any]] = [{"name": "time", "causality": "independent", "variability": "continuous",
                                  "unit": "s", "description": "Simulation time"}]
    out += [{"name": n, "causality": "input", "variability": "continuous", "unit": u, "start": 0.0, "description": d}
            for n, u, d in INPUTS]
    out += [{"name": n, "causality": "output", "variability": "discrete", "initial": "calculated", "unit": u,
             "description": d} for n, u, d in OUTPUTS]
    out += [{"name": p.name, "causality": "parameter", "variability": "tunable" if p.tunable else "fixed",
             "initial": "exact", "unit": p.unit, "start": p.start, "description": p.description} for p in params]
    return out


def _feedthrough(name: str) -> list[str]:
    """The inputs an output depends on directly: the commands and surfaces on all six, the
    reference point on none (it is a function of time)."""
    return [] if name in ("x_d", "y_d") else [n for n, _, _ in INPUTS]


def model_description(fmi_version: int, params: list[Parameter], token: str, period: float) -> str:
    """modelDescription.xml of the controller FMU (co-simulation only)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": f"{fmi_version}.0", "modelName": MODEL_IDENTIFIER, "description": DESCRIPTION,
        "version": MODEL_VERSION, "generationTool": "acv-cosim", "variableNamingConvention": "flat",
        ("guid" if fmi_version == 2 else "instantiationToken"): token})
    variables = _variables(params)
    caps = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}
    if fmi_version == 3:
        caps = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true", "hasEventMode": "false",
                "providesIntermediateUpdate": "false", "fixedInternalStepSize": repr(period)}
    cs = ET.SubElement(root, "CoSimulation", modelIdentifier=MODEL_IDENTIFIER,
                       canHandleVariableCommunicationStepSize="true", **caps)
    if fmi_version == 2:
        files = ET.SubElement(cs, "SourceFiles")
        for name in (*COMPILED, _wrapper(2)):
            ET.SubElement(files, "File", name=name)
    root.append(units_element({v["unit"] for v in variables if v["unit"]}))
    root.append(log_categories_element())
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0", stepSize=repr(period))
    mv = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables):
        attrs = {"name": v["name"], "valueReference": str(vr), "causality": v["causality"],
                 "variability": v["variability"], "description": v["description"]}
        if "initial" in v:
            attrs["initial"] = v["initial"]
        typed = {"unit": v["unit"]} if v["unit"] else {}
        if "start" in v:
            typed["start"] = repr(float(v["start"]))
        if fmi_version == 3:
            ET.SubElement(mv, "Float64", {**attrs, **typed})
        else:
            ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), "Real", typed)
    _model_structure(root, fmi_version, variables)
    return serialize(root)


def _model_structure(root: ET.Element, fmi_version: int, variables: list[dict[str, Any]]) -> None:
    number = {v["name"]: (vr if fmi_version == 3 else vr + 1) for vr, v in enumerate(variables)}
    outputs = [(number[n], _feedthrough(n)) for n, _, _ in OUTPUTS]
    ms = ET.SubElement(root, "ModelStructure")
    if fmi_version == 3:
        for tag in ("Output", "InitialUnknown"):
            for ref, deps in outputs:
                ET.SubElement(ms, tag, valueReference=str(ref), dependencies=" ".join(str(number[d]) for d in deps))
        return
    for tag in ("Outputs", "InitialUnknowns"):
        group = ET.SubElement(ms, tag)
        for ref, deps in outputs:
            ET.SubElement(group, "Unknown", index=str(ref), dependencies=" ".join(str(number[d]) for d in deps))


def build_description() -> str:
    """sources/buildDescription.xml (FMI 3): the C sources and libm."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=MODEL_IDENTIFIER)
    files = ET.SubElement(bc, "SourceFileSet", language="C99", compilerOptions=FP_FLAGS.strip())
    for name in (*COMPILED, _wrapper(3)):
        ET.SubElement(files, "SourceFile", name=name)
    ET.SubElement(bc, "Library", name="m")
    return serialize(root)


def fmu_filename(scenario: Any, fmi_version: int, sanitize: bool = False) -> str:
    return f"{MODEL_IDENTIFIER}-{scenario.name}-fmi{fmi_version}{'-sanitized' if sanitize else ''}.fmu"


def build_controller_fmu(scenario: Any, fmi_version: int = 3, out_dir: Path | None = None, force: bool = False,
                         sanitize: bool = False) -> tuple[Path, bool]:
    """The scenario's controller FMU; (path, whether it was built). UserError when the scenario's
    controller has no C version."""
    modes, reference, params = controller_parameters(scenario)
    token = _token(modes, reference, params, fmi_version)
    period = next(p.start for p in params if p.name == "period")

    def stage(root: Path) -> None:
        (root / "modelDescription.xml").write_text(model_description(fmi_version, params, token, period))
        sources = root / "sources"
        sources.mkdir()
        for name, folder in {**SOURCES, _wrapper(fmi_version): WRAPPER_DIR}.items():
            shutil.copy2(folder / name, sources / name)
        (sources / "config.h").write_text(config_header(modes, reference, params, token))
        if fmi_version == 3:
            (sources / "buildDescription.xml").write_text(build_description())

    options = cmake_options(sanitize, libraries="-lm")
    options["CMAKE_C_FLAGS:STRING"] += FP_FLAGS
    out = Path(out_dir or default_fmu_dir()).resolve()
    path = out / fmu_filename(scenario, fmi_version, sanitize)
    return path, build_staged(path, token + ("-sanitized" if sanitize else ""), stage, options, force)
