"""The HovercraftPlant FMU against fmpy's validation and an independent solution of eq. (3)."""

from __future__ import annotations

import math
import subprocess
import zipfile

import numpy as np
import pytest
from conftest import fly_plant
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from helpers.plant_reference import FRICTIONLESS_COULOMB, PAPER, solve_zoh

from controller_runtime.control import STATE_NAMES
from controller_runtime.runtime.plant_fmu import OUTPUTS, FmuError, PlantFMU
from fmu_plant.build import build_fmu, fingerprint
from fmu_plant.variables import read_config

DT = 1e-3
N = 10_000  # 10 s at 1 ms communication steps
TOL = 1e-6


def _steps(t: float) -> float:
    return 0.3 if t < 3 else (-0.2 if t < 6 else 0.1)


# name -> (plant parameters, initial state, inputs(t) = (T, delta, F_wu, F_wv, M_wr))
CASES = {
    "constant-thrust": (PAPER, (0, 0, 0, 0, 0, 0), lambda t: (0.4, 0.0, 0.0, 0.0, 0.0)),
    "rudder-steps": (PAPER, (0.5, -0.5, 0.3, 0.0, 0.0, 0.0), lambda t: (0.4, _steps(t), 0.0, 0.0, 0.0)),
    "sinusoids-coulomb": (PAPER, (0, 0, 0, 0, 0, 0),
                          lambda t: (0.3 + 0.2 * math.sin(1.3 * t), 0.25 * math.cos(0.7 * t), 0.0, 0.0, 0.0)),
    "sinusoids-viscous-only": (FRICTIONLESS_COULOMB, (0, 0, 0, 0.2, -0.1, 0.05),
                               lambda t: (0.3 + 0.2 * math.sin(1.3 * t), 0.25 * math.sin(0.7 * t), 0.0, 0.0, 0.0)),
    "disturbances": (PAPER, (0, 0, 0, 0, 0, 0),
                     lambda t: (0.4, 0.1, 0.05 * math.sin(t), -0.02, 0.001 * math.cos(2 * t))),
}
START_NAMES = tuple(f"{name}0" for name in STATE_NAMES)


def _parameters(params: dict, s0) -> dict:
    return {**params, **dict(zip(START_NAMES, s0, strict=True))}


def run_cs(fmu_path, params: dict, s0, inputs, n: int = N) -> np.ndarray:
    """States at k*DT through PlantFMU (fmpy low-level co-simulation), inputs held per step."""
    with PlantFMU(fmu_path, _parameters(params, s0)) as plant:
        return fly_plant(plant, inputs, n, DT)


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmpy_validation_finds_no_problem(fmi):
    path = build_fmu(fmi)[0]
    assert validate_fmu(str(path)) == []


def test_only_fmi_functions_are_exported(fmu_any, tmp_path):
    with zipfile.ZipFile(fmu_any) as zf:
        so = next(n for n in zf.namelist() if n.endswith(".so"))
        zf.extract(so, tmp_path)
    out = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / so)], capture_output=True, text=True,
                         check=True).stdout
    names = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert names, "no exported symbols"
    assert [n for n in names if not n.startswith(("fmi2", "fmi3"))] == []


def test_fmu_carries_its_sources_and_one_token(fmu2, fmu3):
    token = read_config()["INSTANTIATION_TOKEN"]
    with zipfile.ZipFile(fmu3) as zf:
        names = set(zf.namelist())
        assert {"sources/model.c", "sources/fmi3_functions.c", "sources/buildDescription.xml"} <= names
        assert f'instantiationToken="{token}"' in zf.read("modelDescription.xml").decode()
        assert token in zf.read("sources/config.h").decode()
    with zipfile.ZipFile(fmu2) as zf:
        assert {"sources/model.c", "sources/fmi2_functions.c"} <= set(zf.namelist())
        assert f'guid="{token}"' in zf.read("modelDescription.xml").decode()


def test_build_is_skipped_when_sources_are_unchanged(tmp_path):
    path, rebuilt = build_fmu(3, tmp_path)
    assert rebuilt
    mtime = path.stat().st_mtime_ns
    assert build_fmu(3, tmp_path) == (path, False)
    assert path.stat().st_mtime_ns == mtime
    assert (tmp_path / (path.name + ".fingerprint")).read_text().strip() == fingerprint(3)


@pytest.mark.parametrize("case", sorted(CASES))
def test_co_simulation_matches_independent_solution(fmu3, case):
    params, s0, inputs = CASES[case]
    ref = solve_zoh(params, s0, inputs, DT, N)
    got = run_cs(fmu3, params, s0, inputs)
    err = np.max(np.abs(got - ref))
    assert err <= TOL, f"{case}: max abs state error {err:.3g}"
    assert np.max(np.abs(ref[-1] - ref[0])) > 0.1  # the case really moves


def test_fmi2_and_fmi3_give_identical_outputs(fmu2, fmu3):
    params, s0, inputs = CASES["disturbances"]
    a = run_cs(fmu2, params, s0, inputs, n=3000)
    b = run_cs(fmu3, params, s0, inputs, n=3000)
    assert np.array_equal(a, b)


def _zoh_input_table(inputs, dt: float, n: int) -> np.ndarray:
    """fmpy input table holding inputs(k*dt) over [k*dt, (k+1)*dt): each change is a repeated time
    point, which fmpy's model-exchange driver treats as an input event (the solver stops there)."""
    names = ["T", "delta", "F_wu", "F_wv", "M_wr"]
    table = np.zeros(2 * n, dtype=[("time", float)] + [(name, float) for name in names])
    values = np.array([inputs(k * dt) for k in range(n)])
    table["time"][0::2] = np.arange(n) * dt
    table["time"][1::2] = np.arange(1, n + 1) * dt
    for i, name in enumerate(names):
        table[name][0::2] = table[name][1::2] = values[:, i]
    return table


@pytest.mark.parametrize("case", ["rudder-steps", "sinusoids-coulomb", "disturbances"])
@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_with_fmpy_cvode_matches_independent_solution(fmi, case):
    params, s0, inputs = CASES[case]
    n = N // 2  # 5 s: every 1 ms input change is an event, which fmpy handles in Python
    ref = solve_zoh(params, s0, inputs, DT, n)
    res = simulate_fmu(str(build_fmu(fmi)[0]), fmi_type="ModelExchange", solver="CVode", stop_time=n * DT,
                       output_interval=DT, relative_tolerance=1e-11, input=_zoh_input_table(inputs, DT, n),
                       record_events=False, start_values=_parameters(params, s0), output=list(OUTPUTS[:6]))
    got = np.column_stack([res[name] for name in OUTPUTS[:6]])
    assert np.allclose(res["time"], np.arange(n + 1) * DT)
    err = np.max(np.abs(got - ref))
    assert err <= TOL, f"max abs state error {err:.3g}"


@pytest.mark.parametrize("fmi", [2, 3])
def test_restored_state_reproduces_the_rest_of_the_run_bit_for_bit(fmi):
    path = build_fmu(fmi)[0]
    params, s0, inputs = CASES["sinusoids-coulomb"]

    def rest(plant: PlantFMU, k0: int) -> np.ndarray:
        out = []
        for k in range(k0, 4000):
            plant.set_inputs(*inputs(k * DT))
            plant.advance_to((k + 1) * DT)
            out.append(list(plant.read_outputs()))
        return np.array(out)

    with PlantFMU(path, _parameters(params, s0)) as plant:
        for k in range(2000):
            plant.set_inputs(*inputs(k * DT))
            plant.advance_to((k + 1) * DT)
        saved, t_saved = plant.save_state(), plant.time
        first = rest(plant, 2000)
        plant.restore_state(saved, t_saved)
        again = rest(plant, 2000)
    with PlantFMU(path, _parameters(params, s0)) as other:  # a fresh instance, from the bytes alone
        other.restore_state(saved, t_saved)
        elsewhere = rest(other, 2000)
    assert np.array_equal(first, again)
    assert np.array_equal(first, elsewhere)


BAD_PARAMETERS = [
    ({"m": 0.0}, "m must be > 0"),
    ({"m": -1.0}, "m must be > 0"),
    ({"J": 0.0}, "J must be > 0"),
    ({"m": float("nan")}, "m must be finite"),
    ({"a": float("inf")}, "a must be finite"),
    ({"d_u": -0.1}, "d_u must be >= 0"),
    ({"d_rs": -1.0}, "d_rs must be >= 0"),
    ({"h_internal": 0.0}, "h_internal must be > 0"),
    ({"sign_epsilon": -1.0}, "sign_epsilon must be >= 0"),
    ({"actuator_limits": True, "T_min": 1.0, "T_max": 0.5}, "T_max (0.5 N) must be greater than T_min"),
]


@pytest.mark.parametrize(("params", "message"), BAD_PARAMETERS, ids=[m for _, m in BAD_PARAMETERS])
def test_bad_parameters_are_refused_by_name(fmu_any, params, message):
    with pytest.raises(FmuError, match=message.replace("(", r"\(").replace(")", r"\)")):
        PlantFMU(fmu_any, params)


@pytest.mark.parametrize(("index", "value", "name"), [(0, math.nan, "T"), (1, math.inf, "delta"),
                                                       (2, -math.inf, "F_wu"), (4, math.nan, "M_wr")])
def test_non_finite_inputs_are_refused_by_name(fmu_any, index, value, name):
    with PlantFMU(fmu_any) as plant:
        args = [0.0] * 5
        args[index] = value
        with pytest.raises(FmuError, match=f"{name} must be finite"):
            plant.set_inputs(*args)


def test_calls_in_the_wrong_state_are_errors(fmu_any):
    with PlantFMU(fmu_any) as plant, pytest.raises(FmuError, match="parameter m is fixed and cannot be set in state"):
        plant.set("m", 1.0)
    with PlantFMU(fmu_any) as plant, pytest.raises(FmuError, match="variable x is an output and cannot be set"):
        plant.set("x", 1.0)
    with PlantFMU(fmu_any) as plant, pytest.raises(FmuError, match="currentCommunicationPoint"):
        plant._call(plant._fmu.doStep, 5.0, 0.001)
    with PlantFMU(fmu_any) as plant:
        plant._fmu.terminate()
        with pytest.raises(FmuError, match="must not be called in state Terminated"):
            plant.do_step(0.001)


def test_corrupt_serialized_state_is_refused(fmu_any):
    with PlantFMU(fmu_any) as plant, pytest.raises(FmuError, match="not a HovercraftPlant state"):
        plant.restore_state(b"\0" * 40, 0.0)


def test_actuator_limits_clamp_the_applied_commands(fmu3):
    limits = {"actuator_limits": True, "T_min": 0.0, "T_max": 0.5, "delta_max": 0.2}
    with PlantFMU(fmu3, limits) as limited, PlantFMU(fmu3) as free:
        limited.set_inputs(5.0, 1.0)
        free.set_inputs(0.5, 0.2)
        limited.advance_to(0.5)
        free.advance_to(0.5)
        assert list(limited.read_outputs()) == list(free.read_outputs())


def test_any_communication_step_reaches_its_time_exactly(fmu3):
    # 0.4 ms steps with h_internal = 0.1 ms, and 0.35 ms steps (a partial last internal step)
    params, s0, inputs = CASES["rudder-steps"]
    ref = solve_zoh(params, s0, inputs, 3.5e-4, 2000)
    with PlantFMU(fmu3, _parameters(params, s0)) as plant:
        for k in range(2000):
            plant.set_inputs(*inputs(k * 3.5e-4))
            plant.advance_to((k + 1) * 3.5e-4)
        assert plant.get("time") == pytest.approx(0.7, abs=1e-15)
        assert np.max(np.abs(np.array(list(plant.read_outputs())[:6]) - ref[-1])) <= TOL
