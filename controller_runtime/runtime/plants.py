"""The scenario's plant, opened the one way every command opens it: the built-in HovercraftPlant
(`[fmu] fmi`), or the user's FMU (`[fmu] path`), checked against its model description before
anything runs (runtime.plant_binding), through co-simulation (runtime.plant_fmu) or model
exchange (runtime.plant_me), started where the scenario's [initial] says the craft is."""

from __future__ import annotations

import math
import shutil
from functools import lru_cache
from pathlib import Path
from typing import Any

from controller_runtime.control.vehicle_model import STATE_NAMES
from controller_runtime.errors import UserError
from controller_runtime.runtime.plant_binding import OUTPUT_ROLES, PlantBinding, bind, platform_problem
from controller_runtime.runtime.plant_fmu import PlantFMU
from controller_runtime.scenario import Scenario

INITIAL_TOLERANCE = 1e-9  # the FMU's start against the scenario's [initial]


def is_builtin(scenario: Scenario) -> bool:
    return not scenario.fmu.path


def plant_fmu_path(scenario: Scenario) -> Path:
    """The FMU file the scenario flies: the user's, made runnable here, or the built-in (built once)."""
    if is_builtin(scenario):
        from fmu_plant.build import ensure_fmu

        return ensure_fmu(scenario.fmu.fmi)
    path = Path(scenario.fmu.path)
    if not path.is_file():
        raise UserError(f"[fmu] path {path}: no such file")
    return _runnable(str(path.resolve()), path.stat().st_mtime_ns)


@lru_cache(maxsize=16)
def _runnable(path: str, _mtime: int) -> Path:
    """The FMU as given when it carries this platform's binary; else a copy in the build folder with
    the binary compiled from its sources (fmpy's compile_platform_binary)."""
    md = model_description(path)
    from fmpy import platform, platform_tuple

    folder = platform_tuple if md.fmiVersion.startswith("3") else platform
    import zipfile

    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    if any(n.startswith(f"binaries/{folder}/") for n in names):
        return Path(path)
    if not any(n.startswith("sources/") and n.endswith(".c") for n in names):
        raise UserError(f"[fmu] path {path}: it has no binary for this platform (binaries/{folder}/) and no sources "
                        "to build one")
    from fmpy.util import compile_platform_binary

    from fmu_plant.build import default_fmu_dir

    copy = default_fmu_dir() / "user" / f"{_mtime}-{Path(path).name}"
    copy.parent.mkdir(parents=True, exist_ok=True)
    if not copy.is_file():
        shutil.copy(path, copy)
        try:
            compile_platform_binary(str(copy))
        except Exception as exc:
            copy.unlink(missing_ok=True)
            raise UserError(f"[fmu] path {path}: its sources did not build here: {exc}") from None
    return copy


@lru_cache(maxsize=16)
def _model_description(path: str, _mtime: int) -> Any:
    from fmpy import read_model_description

    try:
        return read_model_description(path)
    except Exception as exc:
        raise UserError(f"[fmu] path {path}: not an FMU whose model description can be read ({exc})") from None


def model_description(path: str | Path) -> Any:
    p = Path(path)
    return _model_description(str(p.resolve()), p.stat().st_mtime_ns)


def plant_binding(scenario: Scenario) -> PlantBinding:
    """The roles bound to the scenario's FMU, checked (UserError naming the variable)."""
    if is_builtin(scenario):
        return PlantBinding.of_builtin()
    path = plant_fmu_path(scenario)
    md = model_description(path)
    why = platform_problem(path, md, scenario.fmu.interface)
    if why:
        raise UserError(f"[fmu] path {scenario.fmu.path}: {why}")
    names = {role: getattr(scenario.fmu.variables, role) for role in ("thrust", "rudder", "F_wu", "F_wv", "M_wr",
                                                                     *OUTPUT_ROLES)}
    binding = bind(md, names, dict(scenario.fmu.start))
    for key, signal in zip(("F_wu", "F_wv", "M_wr"), scenario.disturbance.signals(), strict=True):
        if binding.inputs[key] is None and (signal.constant or signal.amplitude):
            raise UserError(f"disturbance.{key} acts, but the FMU has no input for it: name one in "
                            f"[fmu.variables] {key}, or leave the disturbance out")
    return binding


def plant_warnings(scenario: Scenario) -> list[str]:
    """What FMPy's validator says of a user's FMU beyond what the binding checks (printed, not refused)."""
    if is_builtin(scenario):
        return []
    from fmpy.validation import validate_fmu

    try:
        problems = validate_fmu(str(plant_fmu_path(scenario)))
    except Exception as exc:  # the validator itself failed on it: said, not fatal
        problems = [f"the validator could not read it: {exc}"]
    return [f"fmpy validate: {p}" for p in problems]


def plant_parameters(scenario: Scenario) -> dict[str, float | bool]:
    """What the plant is started with: the built-in's parameters and start state from the
    scenario, or the user's [fmu.start] by the FMU's own names."""
    return scenario.plant_parameters() if is_builtin(scenario) else dict(scenario.fmu.start)


def open_plant(scenario: Scenario, fmu_path: Path | None = None, instance_name: str = "plant"):
    """An open instance of the scenario's plant (PlantFMU, or PlantME for `interface = "me"`),
    checked to start where [initial] says; close() it."""
    path = fmu_path or plant_fmu_path(scenario)
    binding = plant_binding(scenario) if fmu_path is None or not is_builtin(scenario) else PlantBinding.of_builtin()
    if scenario.fmu.interface == "me":
        from controller_runtime.runtime.plant_me import PlantME

        plant = PlantME(path, plant_parameters(scenario), instance_name=instance_name, binding=binding,
                        step=1.0 / scenario.plant_rate)
    else:
        plant = PlantFMU(path, plant_parameters(scenario), instance_name=instance_name, binding=binding)
    if not binding.builtin:
        try:
            _check_start(plant, binding, scenario)
        except BaseException:
            plant.close()
            raise
    return plant


def _check_start(plant, binding: PlantBinding, scenario: Scenario) -> None:
    out = plant.read_outputs()
    for k, (role, wanted) in enumerate(zip(STATE_NAMES, scenario.initial, strict=True)):
        if not math.isclose(out[k], wanted, rel_tol=0.0, abs_tol=INITIAL_TOLERANCE):
            raise UserError(f"the FMU starts at {binding.outputs[role]} = {out[k]:g} ({role}), the scenario's "
                            f"initial.{role} is {wanted:g}: give the FMU's start value in [fmu.start]")


def plant_identity(scenario: Scenario) -> dict[str, Any]:
    """What a log says of the plant it flew: the built-in's model version, or the user's FMU's
    name, model name, token and FMI version."""
    if is_builtin(scenario):
        from fmu_plant.variables import read_config

        cfg = read_config()
        return {"fmu_model_version": cfg["MODEL_VERSION"], "fmu_instantiation_token": cfg["INSTANTIATION_TOKEN"],
                "fmi_version": scenario.fmu.fmi}
    md = model_description(plant_fmu_path(scenario))
    return {"fmu_file": Path(scenario.fmu.path).name, "fmu_model_name": md.modelName,
            "fmu_instantiation_token": md.guid, "fmi_version": int(md.fmiVersion[0]),
            "fmu_interface": scenario.fmu.interface, "fmu_generation_tool": md.generationTool or ""}
