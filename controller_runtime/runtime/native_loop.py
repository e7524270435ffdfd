"""The simulated clock's cycles in C (controller_runtime/native/, built by runtime.native_build):
the same task table (controller, logger, plant), the same controller (the sliding-mode family of
control/sliding_mode.py, operation for operation) and the same counters, without the Python
interpreter between the FMU's calls. The executive hands it its cycles in chunks; a cycle the C
code cannot take as Python would (a value that is not finite, an overflow, a command past the
divergence limits) it hands back, and Python runs that one cycle itself, so every message, and
every bit of every row, is what the Python loop gives. Anything else (other controllers and
references, the wall clock, the HIL bridge) runs in Python."""

from __future__ import annotations

import ctypes
from typing import Any

from controller_runtime.control.guidance import Guidance
from controller_runtime.control.references import CircleReference, FigureEightReference, PaperReference
from controller_runtime.control.sliding_mode import BoundaryLayerSMC, FiniteTimeTSMC, FxTSMC
from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.runtime.closed_loop import ClosedLoop, check_state
from controller_runtime.runtime.native_build import ensure_native
from controller_runtime.runtime.plant_fmu import FmuError, PlantFMU

CHUNK = 8192  # cycles per call: Ctrl-C, the writer's health and the stop flag are seen between calls
TASKS = ("controller", "logger", "plant")
# the C enums' names; their values come from the library itself (layout.c), never from here
LAWS = {FxTSMC: "LAW_FIXED_TIME", FiniteTimeTSMC: "LAW_FINITE_TIME", BoundaryLayerSMC: "LAW_BOUNDARY_LAYER"}
ALLOCATIONS = {"paper": "ALLOC_PAPER", "vectored": "ALLOC_VECTORED", "heading": "ALLOC_HEADING"}
REFERENCES = {PaperReference: "REF_PAPER", CircleReference: "REF_CIRCLE", FigureEightReference: "REF_FIGURE_EIGHT"}
RUN_CODES = ("RUN_DONE", "RUN_RING_FULL", "RUN_PYTHON_TICK", "RUN_FMU_ERROR", "RUN_STATE_DIVERGED")
_D, _I32, _I64, _P = ctypes.c_double, ctypes.c_int32, ctypes.c_int64, ctypes.c_void_p


class Smc(ctypes.Structure):
    _fields_ = [*((n, _D) for n in ("m", "b_f", "d_u", "d_v", "d_us", "d_vs", "k_x", "l_x", "k_y", "l_y", "law_a",
                                   "law_b", "law_g1", "law_g2", "k_T", "k_delta", "gamma", "sigma", "heading_gain",
                                   "yaw_damping", "turn_thrust", "T_max", "delta_max", "dt", "i1", "i2")),
                *((n, _I32) for n in ("law", "allocation", "force_reaching", "sigmoid_switching", "limits_enabled",
                                      "_pad"))]


class Ref(ctypes.Structure):
    _fields_ = [("p", _D * 6), ("dist", (_D * 4) * 3), ("type", _I32), ("has_dist", _I32)]


class Loop(ctypes.Structure):
    _fields_ = [("instance", _P), ("set_f64", _P), ("get_f64", _P), ("do_step", _P), ("in_vr", _P), ("out_vr", _P),
                ("inputs", _P), ("outputs", _P), ("plant_time", _D), ("base_dt", _D), ("max_position", _D),
                ("max_speed", _D), ("max_yaw_rate", _D), ("max_thrust", _D), ("rows", _P), ("counts", _P),
                ("capacity", _I64), ("divider", _I64), ("period_ns", _I64), ("budget_ns", _D * 3),
                *((n, _I64 * 3) for n in ("runs", "overruns", "total_ns", "max_ns", "last_ns")),
                ("cycles", _I64), ("cycle_overruns", _I64), ("cycle", _I64), ("fmi_version", _I32), ("_pad", _I32)]


class _LayoutEntry(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("value", _I64)]


STRUCTS = {"acv_smc": Smc, "acv_ref": Ref, "acv_loop": Loop}


class NativeLayoutError(RuntimeError):
    """The C library and its ctypes mirror disagree: a bug in the binding, named field by field."""


def expected_layout() -> dict[str, int]:
    """What the ctypes side takes the C side to be, by layout.c's names (codes excepted)."""
    out = {}
    for cname, struct in STRUCTS.items():
        out[f"sizeof {cname}"] = ctypes.sizeof(struct)
        out |= {f"{cname}.{name}": getattr(struct, name).offset for name, _ in struct._fields_}
    return out


def check_layout(table: dict[str, int], expected: dict[str, int] | None = None) -> dict[str, int]:
    """The codes of the C library's layout table, once its structs agree with `expected` (the
    ctypes side's) and it declares every code Python uses; NativeLayoutError naming each difference."""
    expected = expected_layout() if expected is None else expected
    wrong = [f"{k}: C {table.get(k)}, ctypes {v}" for k, v in expected.items() if table.get(k) != v]
    wrong += [f"{k}: in C, not in ctypes" for k in table if k.startswith(("sizeof ", *(f"{c}." for c in STRUCTS)))
              and k not in expected]
    codes = {k: v for k, v in table.items() if not k.startswith("sizeof ") and "." not in k}
    wanted = ("ACV_ROW", *RUN_CODES, *LAWS.values(), *ALLOCATIONS.values(), *REFERENCES.values())
    wrong += [f"{k}: not declared in C" for k in wanted if k not in codes]
    if codes.get("ACV_ROW", len(TICK_FIELDS)) != len(TICK_FIELDS):
        wrong.append(f"ACV_ROW: C {codes['ACV_ROW']}, log.messages.TICK_FIELDS {len(TICK_FIELDS)}")
    for i, name in enumerate(TICK_FIELDS):  # the row's fields where the log's schema has them
        if codes.get(f"ROW_{name.upper()}") != i:
            wrong.append(f"ROW_{name.upper()}: C {codes.get(f'ROW_{name.upper()}')}, log.messages.TICK_FIELDS {i}")
    if wrong:
        raise NativeLayoutError("the C loop's structs or codes disagree with native_loop.py: " + "; ".join(wrong))
    return codes


def read_layout(lib: ctypes.CDLL) -> dict[str, int]:
    """layout.c's table, as the library reports it."""
    lib.acv_layout.restype = ctypes.POINTER(_LayoutEntry)
    lib.acv_layout.argtypes = [ctypes.POINTER(_I64)]
    count = _I64()
    entries = lib.acv_layout(ctypes.byref(count))
    return {entries[i].name.decode(): entries[i].value for i in range(count.value)}


def unsupported(loop: ClosedLoop, tasks: list[Any], sink: Any) -> str:
    """Why these cycles cannot run in C ('' when they can)."""
    ctrl = loop.controller
    if type(ctrl) not in LAWS:
        return f"controller {ctrl.name} has no C version"
    if type(ctrl.guidance) is not Guidance:
        return "a guidance of its own"
    if type(loop.reference) not in (PaperReference, CircleReference, FigureEightReference):
        return f"reference {loop.reference.name} has no C version"
    if [t.name for t in tasks] != list(TASKS) or loop.bound is not None:
        return "a task table of its own"
    if loop.excitation is not None:
        return "an excitation added to the commands"
    if not hasattr(sink, "native_target"):
        return "a log without a C target"
    return ""


def smc_values(ctrl: Any) -> dict[str, float]:
    """The acv_smc doubles a controller of the sliding-mode family sets, by field (the integrals
    and the fields its law, allocation and reaching mode never read left out)."""
    p, md, g, lim, law = ctrl.params, ctrl.model, ctrl.guidance.gains, ctrl.limits, ctrl.law
    out = {"m": md.m, "b_f": md.b_f, "d_u": md.d_u, "d_v": md.d_v, "d_us": md.d_us, "d_vs": md.d_vs, "k_x": g.k_x,
           "l_x": g.l_x, "k_y": g.k_y, "l_y": g.l_y, "dt": ctrl.dt}
    out |= dict(zip(("law_a", "law_b", "law_g1", "law_g2"), law.native_terms(), strict=True))  # each law names its own
    if type(ctrl) is not BoundaryLayerSMC:  # the boundary layer has no sigmoid switching terms
        out |= {"k_T": p.k_T, "k_delta": p.k_delta, "gamma": p.gamma, "sigma": p.sigma}
    if p.allocation == "heading":  # the heading allocation alone reads these three
        out |= {name: getattr(p, name) for name in ("heading_gain", "yaw_damping", "turn_thrust")}
    if lim.enabled:
        out |= {"T_max": lim.T_max, "delta_max": lim.delta_max}
    return out


def smc_modes(ctrl: Any) -> dict[str, str | int]:
    """The acv_smc integer fields: the C enums' names for law and allocation, flags as 0 / 1."""
    return {"law": LAWS[type(ctrl)], "allocation": ALLOCATIONS[ctrl.params.allocation],
            "force_reaching": int(ctrl.force_reaching), "limits_enabled": int(ctrl.limits.enabled),
            "sigmoid_switching": int(type(ctrl) is not BoundaryLayerSMC)}


def reference_values(reference: Any) -> tuple[str, tuple[float, ...]]:
    """The C enum's name of a reference and its acv_ref.p values."""
    if isinstance(reference, PaperReference):
        return REFERENCES[PaperReference], (reference.amplitude, reference.omega)
    if isinstance(reference, CircleReference):
        return REFERENCES[CircleReference], (reference.radius, reference.omega, reference.phase, *reference.center)
    return REFERENCES[FigureEightReference], (reference.width, reference.height, reference.omega, *reference.center)


def _smc(ctrl: Any, codes: dict[str, int]) -> Smc:
    modes = smc_modes(ctrl)
    return Smc(**smc_values(ctrl), **{k: codes[v] if isinstance(v, str) else v for k, v in modes.items()})


def _ref(reference: Any, signals: Any, has_dist: bool, codes: dict[str, int]) -> Ref:
    kind, values = reference_values(reference)
    r = Ref(has_dist=int(has_dist), type=codes[kind])
    r.p[:len(values)] = values
    for i, s in enumerate(signals):
        r.dist[i][:] = (s.constant, s.amplitude, s.omega, s.phase)
    return r


def _address(fn: Any) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


class NativeCycles:
    """The C loop bound to one run's plant, controller, reference and log."""

    def __init__(self, lib: ctypes.CDLL, loop: ClosedLoop, plant: PlantFMU, sink: Any, tasks: list[Any],
                 scenario: Any, period_ns: int) -> None:
        self.lib, self.loop, self.plant, self.sink, self.tasks = lib, loop, plant, sink, tasks
        self.codes = _codes[lib._name]
        self.divider, self.base_dt, self.limits = scenario.divider, 1.0 / scenario.plant_rate, scenario.divergence
        self.smc = _smc(loop.controller, self.codes)
        self.ref = _ref(loop.reference, scenario.disturbance.signals(), scenario.disturbance.active(), self.codes)
        rows, capacity, counts = sink.native_target()
        d = scenario.divergence
        self.c = Loop(instance=plant._set_args[0].value, set_f64=_address(plant._set), get_f64=_address(plant._get),
                      do_step=_address(plant._step), in_vr=ctypes.addressof(plant._in_vr),
                      out_vr=ctypes.addressof(plant._out_vr), inputs=ctypes.addressof(plant.inputs),
                      outputs=ctypes.addressof(plant.outputs), base_dt=self.base_dt, max_position=d.max_position,
                      max_speed=d.max_speed, max_yaw_rate=d.max_yaw_rate, max_thrust=d.max_thrust, rows=rows,
                      counts=counts, capacity=capacity, divider=self.divider, period_ns=period_ns,
                      fmi_version=plant.fmi_version)
        self.c.budget_ns[:] = [t.budget_us * 1e3 for t in tasks]

    def run(self, executive: Any, cycles: int) -> int:
        """Cycles 0 .. cycles-1 as Executive.run does them; the counters end up in its tasks."""
        run, c, code = self.lib.acv_run, self.c, self.codes
        k = 0
        while k < cycles and not executive._stop:
            self._load(executive)
            try:
                status = run(ctypes.byref(c), ctypes.byref(self.smc), ctypes.byref(self.ref), k, min(cycles, k + CHUNK))
            finally:
                self._store(executive)
            k = c.cycle
            if status == code["RUN_DONE"]:
                self.sink.check()
            elif status == code["RUN_RING_FULL"]:
                self.sink.native_full()
            elif status == code["RUN_PYTHON_TICK"]:  # this one cycle as Python takes it: it raises, or goes on
                executive._loop(k + 1, k)
                k += 1
            elif status == code["RUN_FMU_ERROR"]:
                raise FmuError(self.plant.last_message())
            elif status == code["RUN_STATE_DIVERGED"]:
                check_state(k // self.divider, (k + 1) * self.base_dt, self.plant.outputs, self.limits)
                raise AssertionError("the C loop's divergence check disagrees with check_state")
            else:
                raise NativeLayoutError(f"acv_run returned {status}, which is none of layout.c's RUN_ codes")
        return executive.stats.cycles

    def _load(self, executive: Any) -> None:
        """Python's counters and state into the C loop (Python may have run a cycle)."""
        c, ctrl = self.c, self.loop.controller
        for i, t in enumerate(self.tasks):
            c.runs[i], c.overruns[i], c.total_ns[i] = t.runs, t.overruns, t.compute_ns_total
            c.max_ns[i], c.last_ns[i] = t.compute_ns_max, t.last_compute_ns
        c.cycles, c.cycle_overruns = executive.stats.cycles, executive.stats.cycle_overruns
        c.plant_time = self.plant.time
        self.smc.i1, self.smc.i2 = ctrl.i1, ctrl.i2

    def _store(self, executive: Any) -> None:
        c, ctrl = self.c, self.loop.controller
        for i, t in enumerate(self.tasks):
            t.runs, t.overruns, t.compute_ns_total = c.runs[i], c.overruns[i], c.total_ns[i]
            t.compute_ns_max, t.last_compute_ns = c.max_ns[i], c.last_ns[i]
        executive.stats.cycles, executive.stats.cycle_overruns = c.cycles, c.cycle_overruns
        executive.cycle, self.plant.time = c.cycle, c.plant_time
        ctrl.i1, ctrl.i2 = self.smc.i1, self.smc.i2


def native_cycles(loop: ClosedLoop, plant: PlantFMU, sink: Any, tasks: list[Any], scenario: Any,
                  period_ns: int) -> tuple[NativeCycles | None, str]:
    """(the C loop for this run, '') or (None, why the loop runs in Python)."""
    why = unsupported(loop, tasks, sink) or ("" if isinstance(plant, PlantFMU) and plant.binding.builtin else
                                             "a plant FMU of the user's own, or through model exchange")
    if why:
        return None, why
    lib, why = _library()
    if lib is None:
        return None, why
    return NativeCycles(lib, loop, plant, sink, tasks, scenario, period_ns), ""


_loaded: dict[str, ctypes.CDLL] = {}  # one load a process: a sweep worker's runs share it
_codes: dict[str, dict[str, int]] = {}  # each loaded library's codes, checked at load


def _library() -> tuple[ctypes.CDLL | None, str]:
    path, why = ensure_native()
    if path is None:
        return None, why
    if str(path) not in _loaded:
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as exc:
            return None, f"cannot load {path}: {exc}"
        lib.acv_run.restype = ctypes.c_int
        lib.acv_run.argtypes = [ctypes.POINTER(Loop), ctypes.POINTER(Smc), ctypes.POINTER(Ref), ctypes.c_int64,
                                ctypes.c_int64]
        _codes[lib._name] = check_layout(read_layout(lib))  # NativeLayoutError: a bug, never a wrong number
        _loaded[str(path)] = lib
    return _loaded[str(path)], ""
