"""The simulated clock's cycles in C (controller_runtime/native/, runtime/native_loop.py) against
the Python loop they replace: every field of every tick bit for bit (but the two timing fields),
the same counts, the same end and message when a run diverges, and CPython's own math.hypot
reproduced bit for bit (the allocation takes it). The C loop hands a cycle back to Python when it
cannot take it as Python would; a run made to hand back many still matches."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import native_loop, run_cosim
from controller_runtime.runtime.native_build import ensure_native
from controller_runtime.scenario import load_scenario

LIB, WHY = ensure_native()
pytestmark = pytest.mark.skipif(LIB is None, reason=f"no C loop: {WHY}")
TIMING = ("lateness_us", "compute_us")

CASES = {
    "paper": {},
    "finite-time": {"controller.type": "finite_time_tsmc"},
    "boundary-layer": {"controller.type": "boundary_layer_smc"},
    "vectored": {"controller.allocation": "vectored"},
    "heading": {"controller.allocation": "heading", "actuator_mode": "vehicle"},
    "heading-finite-time": {"controller.type": "finite_time_tsmc", "controller.allocation": "heading",
                            "controller.heading_gain": 0.8, "controller.yaw_damping": 0.3, "actuator_mode": "vehicle"},
    "heading-boundary-layer": {"controller.type": "boundary_layer_smc", "controller.allocation": "heading",
                               "controller.turn_thrust": 0.4, "actuator_mode": "vehicle"},
    "force-reaching": {"controller.reaching": "force", "controller.allocation": "vectored"},
    "circle-limits": {"reference.type": "circle", "actuator_mode": "vehicle", "initial.x": 2.5},
    "figure-eight": {"reference.type": "figure_eight", "controller.type": "finite_time_tsmc"},
    "figure-eight-force": {"reference.type": "figure_eight", "controller.reaching": "force"},
    "gusts-mismatch": {"disturbance.F_wu": {"constant": 0.01, "amplitude": 0.02, "omega": 2.0},
                       "disturbance.M_wr": 0.001, "model_mismatch.mass": 1.2, "model_mismatch.friction": 0.8},
    "divider-fmi2": {"rate": 500.0, "fmu.fmi": 2},
}


def _run(tmp_path, overrides: dict, native: bool, name: str, monkeypatch, duration: float = 1.0):
    monkeypatch.setenv("ACV_NATIVE", "1" if native else "0")
    scenario = load_scenario("paper", overrides={"duration": duration, **overrides})
    result = run_cosim(scenario, tmp_path / f"{name}-{int(native)}.mcap")
    return result, read_run(result.log_path)


def _same_ticks(a, b) -> list[str]:
    return [n for n in a.dtype.names if n not in TIMING and not np.array_equal(a[n], b[n])]


@pytest.mark.parametrize("case", CASES)
def test_the_c_loop_gives_the_python_loops_ticks_bit_for_bit(tmp_path, monkeypatch, case):
    (c_res, c_log), (py_res, py_log) = (_run(tmp_path, CASES[case], n, case, monkeypatch) for n in (True, False))
    assert c_res.result["tick_loop"].startswith("C") and py_res.result["tick_loop"] == "Python: ACV_NATIVE=0"
    assert c_res.status == py_res.status == "completed"
    assert c_log.ticks.size == py_log.ticks.size > 0
    assert _same_ticks(c_log.ticks, py_log.ticks) == []
    assert np.all(c_log.ticks["compute_us"] > 0)
    for key in ("ticks", "cycles", "missed_cycles"):
        assert c_res.result[key] == py_res.result[key], key
    # the writer folds the metrics in batches as it drains the ring: the sums' order, and so their
    # last bit, depend on when it drained, in either loop
    assert c_res.result["rms_position_error_m"] == pytest.approx(py_res.result["rms_position_error_m"], rel=1e-12)


@pytest.mark.parametrize(("overrides", "words"), [
    ({"controller.k_T": 1e6, "divergence.max_thrust": 50.0}, "command thrust"),  # C hands the tick back
    ({"divergence.max_speed": 0.5}, "plant state"),  # the C loop's own check, then check_state's words
])
def test_a_diverging_run_ends_as_the_python_loop_ends_it(tmp_path, monkeypatch, overrides, words):
    (c_res, c_log), (py_res, py_log) = (_run(tmp_path, overrides, n, words[:5], monkeypatch) for n in (True, False))
    assert c_res.status == py_res.status == "diverged"
    assert c_res.message == py_res.message and words in c_res.message
    assert c_log.ticks.size == py_log.ticks.size and _same_ticks(c_log.ticks, py_log.ticks) == []


def test_cycles_handed_back_to_python_resume_in_c_with_the_same_state(tmp_path, monkeypatch):
    """The C loop made stricter than Python (its command limit below half the ticks' thrust), so
    about half the control cycles run in Python, interleaved: the integrators, the plant's time
    and the counters pass between the two and the ticks stay bit for bit."""
    _, py_log = _run(tmp_path, {}, False, "reference", monkeypatch)
    limit = float(np.median(np.abs(py_log.ticks["thrust"])))
    built = native_loop.NativeCycles.__init__

    def stricter(self, *args, **kwargs):
        built(self, *args, **kwargs)
        self.c.max_thrust = limit

    handed = []
    run = native_loop.NativeCycles.run
    monkeypatch.setattr(native_loop.NativeCycles, "__init__", stricter)
    monkeypatch.setattr(native_loop.NativeCycles, "run", lambda self, ex, n: handed.append(self) or run(self, ex, n))
    res, log = _run(tmp_path, {}, True, "mixed", monkeypatch)
    assert res.status == "completed" and handed
    assert _same_ticks(log.ticks, py_log.ticks) == []
    assert res.result["ticks"] == py_log.ticks.size


def test_hypot_is_cpythons_bit_for_bit():
    lib = ctypes.CDLL(str(LIB))
    hypot = lib.acv_py_hypot
    hypot.restype, hypot.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
    rng = np.random.default_rng(7)
    n = 200_000
    x = rng.standard_normal(n) * np.exp(rng.uniform(-40, 40, n))
    wide = rng.standard_normal(n) * np.exp(rng.uniform(-40, 40, n))
    y = np.where(np.arange(n) % 2 == 0, x * rng.uniform(0.3, 3, n), wide)  # near and far in size
    edges = [(0.0, 0.0), (-0.0, 3.0), (1e-310, 3e-310), (5e-324, 5e-324), (1e308, 1e308), (3.0, 4.0), (-1.5, math.inf)]
    pairs = [*zip(x.tolist(), y.tolist(), strict=True), *edges]
    differ = [(a, b) for a, b in pairs if hypot(a, b) != math.hypot(a, b)]
    assert differ == [], differ[:5]
    assert math.isnan(hypot(math.nan, 1.0)) and hypot(math.inf, math.nan) == math.inf


@pytest.mark.parametrize(("env", "why"), [({"CC": "no-such-cc"}, "no C compiler (no-such-cc not found)"),
                                          ({"ACV_FMU_DIR": "{file}/fmu"}, "cannot build in")])
def test_without_a_compiler_or_a_writable_folder_the_loop_runs_in_python(tmp_path, monkeypatch, fmu3, env, why):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for key, value in env.items():
        monkeypatch.setenv(key, value.format(file=blocker))
    monkeypatch.setattr("controller_runtime.runtime.native_build._fingerprints", {})
    result = run_cosim(load_scenario("paper", overrides={"duration": 0.2}), tmp_path / "py.mcap", fmu_path=fmu3)
    assert result.status == "completed" and result.result["tick_loop"].startswith(f"Python: {why}")


def test_the_c_library_declares_the_layout_ctypes_mirrors():
    """layout.c's table, read from the built library, agrees with the ctypes structs field for
    field, and declares every code Python passes or reads (the run codes among them)."""
    table = native_loop.read_layout(ctypes.CDLL(str(LIB)))
    codes = native_loop.check_layout(table)
    assert table["sizeof acv_loop"] == ctypes.sizeof(native_loop.Loop) and table["acv_smc.i2"] > 0
    assert set(native_loop.RUN_CODES) <= set(codes) and len({codes[c] for c in native_loop.RUN_CODES}) == 5
    assert codes["ACV_ROW"] == len(native_loop.TICK_FIELDS)


@pytest.mark.parametrize(("change", "words"), [
    (lambda t: t.__setitem__("acv_smc.i1", t["acv_smc.i1"] + 8), "acv_smc.i1: C"),
    (lambda t: t.__setitem__("sizeof acv_ref", t["sizeof acv_ref"] + 8), "sizeof acv_ref: C"),
    (lambda t: t.__setitem__("acv_loop.new_field", 400), "acv_loop.new_field: in C, not in ctypes"),
    (lambda t: t.pop("RUN_FMU_ERROR"), "RUN_FMU_ERROR: not declared in C"),
    (lambda t: t.__setitem__("ACV_ROW", 24), "ACV_ROW: C 24"),
])
def test_a_binding_that_disagrees_with_its_library_is_a_clear_error(change, words):
    table = native_loop.read_layout(ctypes.CDLL(str(LIB)))
    change(table)
    with pytest.raises(native_loop.NativeLayoutError, match=words):
        native_loop.check_layout(table)
