"""A plant FMU stepped in co-simulation through fmpy's low-level API: the built-in HovercraftPlant,
or a user's FMU bound to the same roles (runtime.plant_binding).

Value references are resolved once and every per-tick call goes through preallocated ctypes
arrays straight to the FMI functions fmpy loaded, so a tick costs three foreign calls and no
allocation. Any FMI error becomes :class:`FmuError` carrying the FMU's own log message; so do a
request to terminate and, from a user's FMU, an output that is not finite. A user's FMU without
the state rates gets x_dot, y_dot from eq. (3)'s kinematics and u_dot, v_dot, r_dot from the
change of u, v, r over the last step (what a simulated IMU reads).
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import itertools
import math
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from controller_runtime.control.vehicle_model import STATE_NAMES
from controller_runtime.runtime import fmu_library
from controller_runtime.runtime.plant_binding import INPUT_ROLES, OUTPUT_ROLES, PlantBinding

INPUTS = ("T", "delta", "F_wu", "F_wv", "M_wr")  # the built-in's names of the input roles, in slot order
OUTPUTS = (*STATE_NAMES, "x_dot", "y_dot", "u_dot", "v_dot", "r_dot")
OUTPUT_ROLES_NAMES = tuple(OUTPUT_ROLES)


STATUS = ("OK", "Warning", "Discard", "Error", "Fatal")


class FmuError(RuntimeError):
    """An FMI call failed; the message is the FMU's own explanation."""


# fmpy's FMI 2 logger proxy (a C library that formats the FMU's printf-style messages) keeps one
# logger for the whole process: the latest registered, which every FMI 2 FMU of the process then
# calls, fmpy's own instances too. So there is one logger, alive as long as the process: each
# instance gets a unique name, and the logger hands each message to the instance it names (a
# logger freed with its instance made the next FMU that logged crash the process).
_FMI2_INSTANCES: weakref.WeakValueDictionary[str, PlantFMU] = weakref.WeakValueDictionary()
_names = itertools.count()
_FMI2_LOGGER: Any = None  # the ctypes thunk of _fmi2_log, never freed (fmi2_callbacks)


def _fmi2_log(env, instance_name, status, category, message) -> None:
    owner = _FMI2_INSTANCES.get((instance_name or b"").decode("utf-8", "replace"))
    if owner is not None:
        owner.messages.append(message.decode("utf-8", "replace"))


def fmi2_callbacks(owner: Any, instance_name: str) -> Any:
    """FMI 2 callbacks whose logger appends the FMU's messages to `owner.messages` (keep them alive)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    global _FMI2_LOGGER
    if _FMI2_LOGGER is None:  # one for the process: the proxy calls the last one registered, long after its owner
        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(_fmi2_log)
    cb = fmi2CallbackFunctions()
    _FMI2_INSTANCES[instance_name] = owner
    cb.logger = _FMI2_LOGGER
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(cb))
    return cb


def unique_name(instance_name: str) -> str:
    """An instance name no other instance of this process has (module comment above)."""
    return f"{instance_name}#{next(_names)}"


def fmi_functions(fmu: Any) -> dict[str, Any]:
    """The FMI functions fmpy loaded from the FMU's binary, by name, as ctypes function pointers.

    fmpy keeps them in the private attribute `_functions`; its public methods wrap every call in
    Python that checks and logs, which costs more than the plant's own step at 1 kHz. This is the
    one place the project reaches into fmpy (pinned below its next major version)."""
    return fmu._functions


def _bare(fn: Any) -> Any:
    """The C function behind a ctypes function pointer, as a pointer that returns int and takes
    its arguments as given (the caller passes ctypes objects of the right C types)."""
    return ctypes.CFUNCTYPE(ctypes.c_int)(ctypes.cast(fn, ctypes.c_void_p).value)


class BoundOutputs:
    """The outputs of a user's FMU put in the runtime's slots (`outputs`, ordered as OUTPUTS), each
    checked finite, and the state rates it does not give derived (module docstring)."""

    outputs: ctypes.Array
    out_names: list[str]
    binding: PlantBinding
    time: float

    def _init_outputs(self) -> None:
        self._out_slots = [i for i, role in enumerate(OUTPUT_ROLES) if self.binding.outputs[role]]
        self.out_names = [self.binding.outputs[role] for role in OUTPUT_ROLES if self.binding.outputs[role]]
        self.outputs = (ctypes.c_double * len(OUTPUTS))()
        self._rates_at, self._last_uvr = None, (0.0, 0.0, 0.0)

    def last_message(self) -> str:
        raise NotImplementedError

    def _fill(self, raw) -> ctypes.Array:
        out = self.outputs
        for i, slot in enumerate(self._out_slots):
            value = raw[i]
            if value != value or value in (math.inf, -math.inf):
                raise FmuError(f"its output {self.out_names[i]} ({OUTPUT_ROLES_NAMES[slot]}) is {value} at "
                               f"t = {self.time:.6g} s: {self.last_message()}")
            out[slot] = value
        b = self.binding.outputs
        if not b["x_dot"] or not b["y_dot"]:
            c, s = math.cos(out[2]), math.sin(out[2])
            out[6], out[7] = c * out[3] - s * out[4], s * out[3] + c * out[4]
        if not (b["u_dot"] and b["v_dot"] and b["r_dot"]) and self._rates_at != self.time:
            if self._rates_at is not None and self.time > self._rates_at:
                h = self.time - self._rates_at
                for k, role in enumerate(("u_dot", "v_dot", "r_dot")):
                    if not b[role]:
                        out[8 + k] = (out[3 + k] - self._last_uvr[k]) / h
            self._rates_at, self._last_uvr = self.time, (out[3], out[4], out[5])
        return out


class PlantFMU(BoundOutputs):
    """One co-simulation instance of the plant FMU (FMI 2 or 3, from its model description)."""

    def __init__(self, fmu_path: str | Path, parameters: Mapping[str, float | bool] | None = None,
                 start_time: float = 0.0, instance_name: str = "plant", binding: PlantBinding | None = None) -> None:
        self.path = Path(fmu_path)
        self.binding = binding or PlantBinding.of_builtin()
        instance_name = unique_name(instance_name)
        self.messages: collections.deque[str] = collections.deque(maxlen=64)  # the FMU's newest log lines
        self._fmu = None
        self._loaded: fmu_library.LoadedFMU | None = fmu_library.acquire(self.path, instance_name)
        try:
            self._open(instance_name, dict(parameters or {}), start_time)
        except BaseException:
            self.close()
            raise

    # -- set-up ---------------------------------------------------------------------------
    def _open(self, instance_name: str, parameters: dict[str, float | bool], start_time: float) -> None:
        loaded = self._loaded
        md = loaded.model_description
        self.fmi_version = loaded.fmi_version
        self.model_description = md
        self.variables = {v.name: v for v in md.modelVariables}
        unknown = sorted(set(parameters) - set(self.variables))
        if unknown:
            raise FmuError(f"the FMU has no parameter named {', '.join(unknown)}")
        slave = loaded.slave
        if self.fmi_version == 3:
            slave.instantiate(logMessage=self._on_log3, loggingOn=not self.binding.builtin)
            self._fmu = slave
        else:
            self._callbacks = fmi2_callbacks(self, instance_name)
            slave.instantiate(callbacks=self._callbacks, loggingOn=not self.binding.builtin)
            self._fmu = slave
        self._call(self._enter_initialization, start_time)
        for name, value in parameters.items():
            self.set(name, value)
        self._call(self._fmu.exitInitializationMode)
        self.time = float(start_time)
        self._bind_fast_path()

    def _enter_initialization(self, start_time: float) -> None:
        if self.fmi_version == 3:
            self._fmu.enterInitializationMode(startTime=start_time)
        else:
            self._fmu.setupExperiment(startTime=start_time)
            self._fmu.enterInitializationMode()

    def _bind_fast_path(self) -> None:
        vr_t = ctypes.c_uint32 if self.fmi_version == 3 else ctypes.c_uint
        b = self.binding
        self._in_slots = [i for i, role in enumerate(INPUT_ROLES) if b.inputs[role]]
        in_names = [b.inputs[role] for role in INPUT_ROLES if b.inputs[role]]
        self._init_outputs()
        self._in_vr = (vr_t * len(in_names))(*(self.variables[n].valueReference for n in in_names))
        self._out_vr = (vr_t * len(self.out_names))(*(self.variables[n].valueReference for n in self.out_names))
        self.inputs = (ctypes.c_double * len(in_names))()
        self._raw = self.outputs if b.builtin else (ctypes.c_double * len(self.out_names))()
        if not b.builtin:  # a user's FMU: every output checked finite, missing roles filled in
            self.set_inputs, self.read_outputs = self._set_some, self._read_some
        f = fmi_functions(self._fmu)
        v3 = self.fmi_version == 3
        # The same C functions through pointers without argtypes, called with ctypes objects made
        # here once: ctypes then converts nothing per call (a third of the per-tick FMU cost).
        self._set = _bare(f["fmi3SetFloat64" if v3 else "fmi2SetReal"])
        self._get = _bare(f["fmi3GetFloat64" if v3 else "fmi2GetReal"])
        self._step = _bare(f["fmi3DoStep" if v3 else "fmi2DoStep"])
        self._step_time, self._step_size = ctypes.c_double(), ctypes.c_double()
        comp = self._fmu.component
        comp = comp if isinstance(comp, ctypes.c_void_p) else ctypes.c_void_p(comp)
        n_in, n_out = ctypes.c_size_t(len(in_names)), ctypes.c_size_t(len(self.out_names))  # size_t in FMI 2 and 3
        self._set_args = (comp, self._in_vr, n_in, self.inputs, *((n_in,) if v3 else ()))
        self._get_args = (comp, self._out_vr, n_out, self._raw, *((n_out,) if v3 else ()))
        if v3:
            self._flags = [ctypes.c_bool() for _ in range(3)]
            self._last_time = ctypes.c_double()
            self._step_args = (comp, self._step_time, self._step_size, ctypes.c_bool(True),
                               *(ctypes.byref(b) for b in self._flags), ctypes.byref(self._last_time))
        else:
            self._step_args = (comp, self._step_time, self._step_size, ctypes.c_int(1))

    # -- logging ----------------------------------------------------------------------------
    def _on_log3(self, env, status, category, message) -> None:
        self.messages.append(message.decode("utf-8", "replace"))

    def last_message(self) -> str:
        return self.messages[-1] if self.messages else "no message from the FMU"

    def _call(self, fn, *args):
        try:
            return fn(*args)
        except Exception as exc:
            raise FmuError(self.last_message()) from exc

    # -- variables --------------------------------------------------------------------------
    def _vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise FmuError(f"the FMU has no variable named {name}") from None

    def set(self, name: str, value: float | bool) -> None:
        """Set a parameter (before initialization ends) or an input by name."""
        vr = self._vr(name)
        if self.variables[name].type == "Boolean":
            setter = self._fmu.setBoolean
        else:
            setter = self._fmu.setFloat64 if self.fmi_version == 3 else self._fmu.setReal
            value = float(value)
        self._call(setter, [vr], [value])

    def get(self, name: str) -> float:
        vr = self._vr(name)
        if self.variables[name].type == "Boolean":
            return float(self._call(self._fmu.getBoolean, [vr])[0])
        getter = self._fmu.getFloat64 if self.fmi_version == 3 else self._fmu.getReal
        return self._call(getter, [vr])[0]

    # -- the per-tick path ------------------------------------------------------------------
    def set_inputs(self, thrust: float, delta: float, f_wu: float = 0.0, f_wv: float = 0.0,
                   m_wr: float = 0.0) -> None:
        """Write T, delta and the disturbances (eq. 3 inputs) in one FMI call."""
        buf = self.inputs
        buf[0] = thrust
        buf[1] = delta
        buf[2] = f_wu
        buf[3] = f_wv
        buf[4] = m_wr
        if self._set(*self._set_args) > 1:
            raise FmuError(self.last_message())

    def _set_some(self, thrust: float, delta: float, f_wu: float = 0.0, f_wv: float = 0.0, m_wr: float = 0.0) -> None:
        """set_inputs for a user's FMU that has only some of the inputs."""
        values, buf = (thrust, delta, f_wu, f_wv, m_wr), self.inputs
        for i, slot in enumerate(self._in_slots):
            buf[i] = values[slot]
        status = self._set(*self._set_args)
        if status > 1:
            raise FmuError(f"setting its inputs returned {STATUS[min(status, 4)]}: {self.last_message()}")

    def do_step(self, dt: float) -> None:
        """Advance the plant by dt from its current time."""
        self._step_time.value = self.time
        self._step_size.value = dt
        status = self._step(*self._step_args)
        if status > 1:
            raise FmuError(f"doStep at t = {self.time:.6g} s returned {STATUS[min(status, 4)]}: {self.last_message()}")
        if self.fmi_version == 3 and self._flags[1].value:
            raise FmuError(f"the FMU asked to terminate the simulation at t = {self.time:.6g} s: {self.last_message()}")

    def advance_to(self, t_end: float) -> None:
        """doStep from the current time to t_end (time is given, never accumulated)."""
        self.do_step(t_end - self.time)
        self.time = t_end

    def read_outputs(self) -> ctypes.Array:
        """Fill and return the preallocated output buffer, ordered as :data:`OUTPUTS`."""
        if self._get(*self._get_args) > 1:
            raise FmuError(self.last_message())
        return self.outputs

    def _read_some(self) -> ctypes.Array:
        """read_outputs for a user's FMU (BoundOutputs)."""
        status = self._get(*self._get_args)
        if status > 1:
            raise FmuError(f"getting its outputs returned {STATUS[min(status, 4)]}: {self.last_message()}")
        return self._fill(self._raw)

    # -- FMU state ----------------------------------------------------------------------------
    def save_state(self) -> bytes:
        """The serialized FMU state plus the importer's time, to restore later or elsewhere."""
        state = self._call(self._fmu.getFMUState if self.fmi_version == 3 else self._fmu.getFMUstate)
        try:
            serialize = self._fmu.serializeFMUState if self.fmi_version == 3 else self._fmu.serializeFMUstate
            data = bytes(self._call(serialize, state))
        finally:
            (self._fmu.freeFMUState if self.fmi_version == 3 else self._fmu.freeFMUstate)(state)
        return data

    def restore_state(self, data: bytes, time: float) -> None:
        if self.fmi_version == 3:
            state = self._call(self._fmu.deserializeFMUState, data)
            try:
                self._call(self._fmu.setFMUState, state)
            finally:
                self._fmu.freeFMUState(state)
        else:
            state = self._call(self._fmu.deSerializeFMUstate, data)
            try:
                self._call(self._fmu.setFMUstate, state)
            finally:
                self._fmu.freeFMUstate(state)
        self.time = time

    def close(self) -> None:
        """Terminate and free the instance; the loaded binary is kept for the next one."""
        if self._fmu is not None:
            with contextlib.suppress(Exception):  # already in error or terminated: freeing is still right
                self._fmu.terminate()
        if self._loaded is not None:
            fmu_library.release(self._loaded, instantiated=self._fmu is not None)
            self._loaded = None
        self._fmu = None

    def __enter__(self) -> PlantFMU:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
