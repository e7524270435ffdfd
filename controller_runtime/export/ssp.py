"""`acv export ssp`: the closed loop as an SSP 1.0 file (the FMI family's standard for connected
FMUs): the controller FMU and the plant FMU (FMI 2, co-simulation) in resources/, their
connections in SystemStructure.ssd, the scenario's parameter values in resources/loop.ssv bound
to the system, and the control period as the fixed step of the system's master.

A master runs it as it couples components. FMPy's (fmpy.ssp.simulation.simulate_ssp) is a Jacobi
master: each step, every component steps on the values its inputs got after the step before, and
its connectors start at 0. The controller thus sees the plant's state one step late, its first
step sees a state of zeros, and the plant takes each command one step after it was computed."""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

from controller_runtime.export.controller_fmu import build_controller_fmu
from controller_runtime.export.parameters import COMMANDS, INPUTS, OUTPUTS, STATE, check_loop
from fmu_plant.build import ensure_fmu

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETERS = "resources/loop.ssv"
COMPONENTS = ("plant", "controller")  # the order a master steps them in
STEP_ANNOTATION = "org.acv-cosim.step"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _connector(parent: ET.Element, name: str, kind: str, unit: str = "", boolean: bool = False) -> None:
    c = ET.SubElement(parent, _q("ssd", "Connector"), name=name, kind=kind)
    ET.SubElement(c, _q("ssc", "Boolean" if boolean else "Real"), **({"unit": unit} if unit else {}))


def system_structure(scenario: Any, sources: dict[str, str]) -> str:
    """SystemStructure.ssd: both components with their connectors, the connections, the binding."""
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=f"{scenario.name}_loop",
                      generationTool="acv-cosim")
    system = ET.SubElement(root, _q("ssd", "System"), name="loop",
                           description=f"Scenario {scenario.name}: the controller FMU flying the plant FMU")
    bindings = ET.SubElement(system, _q("ssd", "ParameterBindings"))
    ET.SubElement(bindings, _q("ssd", "ParameterBinding"), source=PARAMETERS)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    units = {n: u for n, u, _ in (*INPUTS, *OUTPUTS)}
    plant = ET.SubElement(elements, _q("ssd", "Component"), name="plant", type=FMU_TYPE, source=sources["plant"])
    pc = ET.SubElement(plant, _q("ssd", "Connectors"))
    for name in COMMANDS:
        _connector(pc, name, "input", units[name])
    for name in STATE:
        _connector(pc, name, "output", units[name])
    for name, value in scenario.plant_parameters().items():
        _connector(pc, name, "parameter", boolean=isinstance(value, bool))
    ctrl = ET.SubElement(elements, _q("ssd", "Component"), name="controller", type=FMU_TYPE,
                         source=sources["controller"])
    cc = ET.SubElement(ctrl, _q("ssd", "Connectors"))
    for name, unit, _ in INPUTS:
        _connector(cc, name, "input", unit)
    for name, unit, _ in OUTPUTS:
        _connector(cc, name, "output", unit)
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for name in STATE:
        ET.SubElement(connections, _q("ssd", "Connection"), startElement="plant", startConnector=name,
                      endElement="controller", endConnector=name)
    for name in COMMANDS:
        ET.SubElement(connections, _q("ssd", "Connection"), startElement="controller", startConnector=name,
                      endElement="plant", endConnector=name)
    # SSP 1.0 has no element for a master's step: an annotation of our own carries it
    note = ET.SubElement(ET.SubElement(system, _q("ssd", "Annotations")), _q("ssc", "Annotation"), type=STEP_ANNOTATION)
    ET.SubElement(note, "FixedStep", stepSize=repr(1.0 / scenario.rate), description="the control period")
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(scenario.duration))
    return _text(root)


def parameter_values(scenario: Any) -> str:
    """loop.ssv: the plant's parameters of the scenario, by the system's names (plant.m, ...)."""
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=f"{scenario.name}")
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for name, value in scenario.plant_parameters().items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), name=f"plant.{name}")
        if isinstance(value, bool):
            ET.SubElement(p, _q("ssv", "Boolean"), value="true" if value else "false")
        else:
            ET.SubElement(p, _q("ssv", "Real"), value=repr(float(value)))
    return _text(root)


def _text(root: ET.Element) -> str:
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_ssp(scenario: Any, out: Path) -> Path:
    """The scenario's loop as an SSP at `out`; UserError for what the SSP cannot hold."""
    check_loop(scenario, "the SSP")
    with tempfile.TemporaryDirectory(prefix="acv-ssp-") as tmp:
        files = {"plant": ensure_fmu(2), "controller": build_controller_fmu(scenario, 2, tmp)[0]}
        return _pack(scenario, files, Path(out))


def _pack(scenario: Any, files: dict[str, Path], out: Path) -> Path:
    sources = {name: f"resources/{name}.fmu" for name in files}
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".part", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as raw, zipfile.ZipFile(raw, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", system_structure(scenario, sources))
            zf.writestr(PARAMETERS, parameter_values(scenario))
            for name, path in files.items():
                zf.write(path, sources[name])
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
