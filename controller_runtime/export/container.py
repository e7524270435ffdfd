"""`acv export container`: the closed loop as one co-simulation FMU, made by FMPy's container
(fmpy.container_fmu) from the plant FMU and the controller FMU, for a master that takes single
FMUs.

FMPy's container steps every component, then passes every connection in the order configured
(and passes them once before the first step, at the end of initialization). The plant's state goes
to the controller first, then the controller's commands, which depend on its inputs directly, to
the plant: each step then is the runtime's cycle (read, update, write, plant step). The container's
step is the control period; its parameters are the plant's, with the scenario's values."""

from __future__ import annotations

import os
import tempfile
import uuid
from pathlib import Path
from typing import Any

from controller_runtime.export.controller_fmu import build_controller_fmu
from controller_runtime.export.parameters import COMMANDS, STATE, check_loop
from controller_runtime.export.parameters import OUTPUTS as CONTROLLER_OUTPUTS
from fmu_plant.build import ensure_fmu

OUTPUTS = {"plant": STATE, "controller": tuple(n for n, _, _ in CONTROLLER_OUTPUTS)}  # the container's


def _literal(value: float | bool) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else repr(float(value))


def write_container(scenario: Any, out: Path) -> Path:
    """The container FMU (FMI 3, both components FMI 3) of the scenario's loop at `out`;
    UserError when its controller has no C version."""
    check_loop(scenario, "the container")
    with tempfile.TemporaryDirectory(prefix="acv-container-") as tmp:
        files = {"plant": ensure_fmu(3), "controller": build_controller_fmu(scenario, 3, tmp)[0]}
        return _pack(scenario, files, Path(out), Path(tmp) / "unzipped")


def _pack(scenario: Any, files: dict[str, Path], out: Path, unzipdir: Path) -> Path:
    from fmpy import read_model_description
    from fmpy.container_fmu import Configuration
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable

    period = 1.0 / scenario.rate
    components = {n: Component(name=n, filename=Path(f), modelDescription=read_model_description(str(f)))
                  for n, f in files.items()}
    by_name = {n: {v.name: v for v in c.modelDescription.modelVariables} for n, c in components.items()}
    md = ModelDescription(fmiVersion="3.0", modelName=f"{scenario.name}_loop",
                          instantiationToken="{" + str(uuid.uuid4()) + "}",
                          description=f"The closed loop of scenario {scenario.name}: plant and controller",
                          generationTool="acv-cosim with fmpy.container_fmu",
                          coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=period),
                          defaultExperiment=DefaultExperiment(startTime="0.0", stopTime=repr(scenario.duration),
                                                              stepSize=repr(period)))
    md.modelVariables.append(ModelVariable(name="time", type="Float64", causality="independent",
                                           variability="continuous"))
    mappings: dict[Any, list[tuple[Any, Any]]] = {}
    for comp, names in OUTPUTS.items():
        for name in names:
            v = ModelVariable(name=f"{comp}.{name}", type="Float64", causality="output", variability="continuous"
                              if comp == "plant" else "discrete", initial="calculated")
            md.modelVariables.append(v)
            md.outputs.append(_unknown(v))
            mappings[v] = [(components[comp], by_name[comp][name])]
    for name, value in scenario.plant_parameters().items():
        inner = by_name["plant"][name]
        v = ModelVariable(name=f"plant.{name}", type=inner.type, causality="parameter", variability="fixed",
                          initial="exact")
        v.start = _literal(value)
        md.modelVariables.append(v)
        mappings[v] = [(components["plant"], inner)]
    connections = [Connection(components["plant"], [by_name["plant"][n] for n in STATE], components["controller"],
                              [by_name["controller"][n] for n in STATE]),
                   Connection(components["controller"], [by_name["controller"][n] for n in COMMANDS],
                              components["plant"], [by_name["plant"][n] for n in COMMANDS])]
    config = Configuration(parallelDoStep=False, modelDescription=md, components=list(components.values()),
                           connections=connections, variableMappings=mappings)
    out.parent.mkdir(parents=True, exist_ok=True)
    unzipdir.mkdir()
    part = out.with_name(out.name + ".part")
    create_container_fmu(config, unzipdir, part)
    os.replace(part, out)  # a reader never sees half a container
    return out


def _unknown(variable: Any) -> Any:
    from fmpy.model_description import Unknown

    return Unknown(variable=variable)
