"""A plant FMU through model exchange (`[fmu] interface = "me"`): the importer integrates it. Between
two communication points the inputs are held (as co-simulation holds them; a change of them
restarts the solver there) and fmpy's CVode (BDF,
relative tolerance RTOL, steps at most the runtime's period) integrates the FMU's continuous
states; events are handled as the FMU declares them: state events where CVode finds a root of an
event indicator, time events at its next event time, step events where completedIntegratorStep
asks; each in event mode until its discrete states settle, CVode restarted where the states or
their nominals changed. A terminate request, an error status or a non-finite output is FmuError.
The same interface as runtime.plant_fmu.PlantFMU: set_inputs, advance_to, read_outputs, close."""

from __future__ import annotations

import collections
import contextlib
import ctypes
import math
import shutil
from collections.abc import Mapping
from pathlib import Path

from controller_runtime.runtime.plant_binding import INPUT_ROLES, PlantBinding
from controller_runtime.runtime.plant_fmu import BoundOutputs, FmuError, fmi2_callbacks, unique_name

RTOL = 1e-10
MAX_EVENT_ITERATIONS = 100


class _HeldInputs:
    """CVode's input hook: the inputs are set once per communication step, nothing to apply."""

    def apply(self, time: float, continuous: bool = True, discrete: bool = True, after_event: bool = False) -> None:
        return None


class PlantME(BoundOutputs):
    def __init__(self, fmu_path: str | Path, parameters: Mapping[str, float | bool] | None = None,
                 start_time: float = 0.0, instance_name: str = "plant", binding: PlantBinding | None = None,
                 step: float = 1e-3) -> None:
        from fmpy import extract, read_model_description

        self.path, self.binding, self.time = Path(fmu_path), binding or PlantBinding.of_builtin(), float(start_time)
        self.messages: collections.deque[str] = collections.deque(maxlen=64)
        self._fmu, self.solver = None, None
        self._unzipdir = extract(str(self.path))
        try:
            md = read_model_description(self._unzipdir)
            self.fmi_version = int(md.fmiVersion[0])
            self.variables = {v.name: v for v in md.modelVariables}
            self._open(md, unique_name(instance_name), dict(parameters or {}), step)
        except BaseException:
            self.close()
            raise

    def _open(self, md, instance_name: str, parameters: dict, step: float) -> None:
        common = {"guid": md.guid, "unzipDirectory": self._unzipdir,
                  "modelIdentifier": md.modelExchange.modelIdentifier, "instanceName": instance_name}
        if self.fmi_version == 3:
            from fmpy.fmi3 import FMU3Model

            self._fmu = FMU3Model(**common)
            self._call(self._fmu.instantiate, loggingOn=True, logMessage=lambda env, status, category, message:
                       self.messages.append(message.decode("utf-8", "replace")))
            self._call(self._fmu.enterInitializationMode, startTime=self.time)
        else:
            from fmpy.fmi2 import FMU2Model

            self._fmu = FMU2Model(**common)
            self._callbacks = fmi2_callbacks(self, instance_name)
            self._call(self._fmu.instantiate, callbacks=self._callbacks, loggingOn=not self.binding.builtin)
            self._call(self._fmu.setupExperiment, startTime=self.time)
            self._call(self._fmu.enterInitializationMode)
        for name, value in parameters.items():
            self._set([name], [value])
        self._call(self._fmu.exitInitializationMode)
        self._settle()
        self._init_outputs()
        self._in_names = [self.binding.inputs[r] for r in INPUT_ROLES if self.binding.inputs[r]]
        self._in_slots = [i for i, r in enumerate(INPUT_ROLES) if self.binding.inputs[r]]
        self._in_vrs = [self.variables[n].valueReference for n in self._in_names]
        self._out_vrs = [self.variables[n].valueReference for n in self.out_names]
        self._inputs, self._restart = [], False
        f = self._fmu
        from fmpy.sundials import CVodeSolver

        self.solver = CVodeSolver(
            nx=md.numberOfContinuousStates, nz=md.numberOfEventIndicators, get_x=f.getContinuousStates,
            set_x=f.setContinuousStates, get_dx=f.getContinuousStateDerivatives if self.fmi_version == 3 else
            f.getDerivatives, get_z=f.getEventIndicators, get_nominals=f.getNominalsOfContinuousStates,
            set_time=f.setTime, input=_HeldInputs(), startTime=self.time, maxStep=step, relativeTolerance=RTOL,
            maxNumSteps=100000)
        self._md = md

    # -- FMI calls, each an FmuError with the FMU's own words on failure ----------------------------
    def last_message(self) -> str:
        return self.messages[-1] if self.messages else "no message from the FMU"

    def _call(self, fn, *args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            raise FmuError(f"{getattr(fn, '__name__', 'an FMI call')} failed: {self.last_message()}") from exc

    def _set(self, names: list[str], values: list) -> None:
        for name, value in zip(names, values, strict=True):
            var = self.variables.get(name)
            if var is None:
                raise FmuError(f"the FMU has no variable named {name}")
            if var.type == "Boolean":
                self._call(self._fmu.setBoolean, [var.valueReference], [bool(value)])
            else:
                setter = self._fmu.setFloat64 if self.fmi_version == 3 else self._fmu.setReal
                self._call(setter, [var.valueReference], [float(value)])

    def _settle(self) -> None:
        """Event iteration until the discrete states are stable; then continuous-time mode."""
        update = self._fmu.updateDiscreteStates if self.fmi_version == 3 else self._fmu.newDiscreteStates
        self.changed = False
        for _ in range(MAX_EVENT_ITERATIONS):
            needed, terminate, nominals, values, defined, next_time = self._call(update)
            if terminate:
                raise FmuError(f"the FMU asked to terminate the simulation at t = {self.time:.6g} s: "
                               f"{self.last_message()}")
            self.changed |= nominals or values
            self.next_event = next_time if defined else math.inf
            if not needed:
                break
        else:
            raise FmuError(f"its discrete states did not settle in {MAX_EVENT_ITERATIONS} event iterations at "
                           f"t = {self.time:.6g} s")
        self._call(self._fmu.enterContinuousTimeMode)

    # -- the per-tick path ------------------------------------------------------------------------
    def set_inputs(self, thrust: float, delta: float, f_wu: float = 0.0, f_wv: float = 0.0, m_wr: float = 0.0) -> None:
        values = [(thrust, delta, f_wu, f_wv, m_wr)[i] for i in self._in_slots]
        if values != self._inputs:  # a jump in the right-hand side: CVode starts afresh from here
            setter = self._fmu.setFloat64 if self.fmi_version == 3 else self._fmu.setReal
            self._call(setter, self._in_vrs, values)
            self._inputs, self._restart = values, True

    def advance_to(self, t_end: float) -> None:
        """Integrate to t_end, handling every event on the way (module docstring)."""
        if self._restart:
            self.solver.reset(self.time)
            self._restart = False
        while self.time < t_end and not math.isclose(self.time, t_end, rel_tol=0.0, abs_tol=1e-12):
            target = min(t_end, self.next_event)
            try:
                state_event, _, time = self.solver.step(self.time, target)
            except RuntimeError as exc:
                raise FmuError(f"CVode failed at t = {self.time:.6g} s: {exc}; {self.last_message()}") from None
            self._call(self._fmu.setTime, time)
            step_event, terminate = self._call(self._fmu.completedIntegratorStep)
            if terminate:
                raise FmuError(f"the FMU asked to terminate the simulation at t = {time:.6g} s: {self.last_message()}")
            self.time = time
            if state_event or step_event or math.isclose(time, self.next_event, rel_tol=0.0, abs_tol=1e-12):
                self._call(self._fmu.enterEventMode)
                self._settle()
                if self.changed:
                    self.solver.reset(time)
        self.time = t_end

    def do_step(self, dt: float) -> None:
        self.advance_to(self.time + dt)

    def read_outputs(self) -> ctypes.Array:
        getter = self._fmu.getFloat64 if self.fmi_version == 3 else self._fmu.getReal
        return self._fill(self._call(getter, self._out_vrs))

    def get(self, name: str) -> float:
        getter = self._fmu.getFloat64 if self.fmi_version == 3 else self._fmu.getReal
        return self._call(getter, [self.variables[name].valueReference])[0]

    def close(self) -> None:
        if self._fmu is not None:  # already in error or terminated: freeing is still right
            with contextlib.suppress(Exception):
                self._fmu.terminate()
            with contextlib.suppress(Exception):  # fmpy's freeInstance unloads the library too
                (self._fmu.freeInstance if getattr(self._fmu, "component", None) else self._fmu.freeLibrary)()
            self._fmu = None
        self.solver = None
        shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self) -> PlantME:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
