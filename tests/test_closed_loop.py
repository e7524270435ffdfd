"""The FxTSMC in closed loop with the hovercraft FMU: the paper scenario, robustness, the vehicle
mode, and divergence (the Monte Carlo of the fixed-time property is tests/test_sweep.py)."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest
from conftest import log_messages

from controller_runtime.control.bounds import lemma1_bound, theorem3_bound
from controller_runtime.log.metrics import run_metrics
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import BUILTIN_DIR, load_scenario, parse_scenario


def _scenario_data(name: str) -> dict:
    return tomllib.loads((BUILTIN_DIR / f"{name}.toml").read_text())


def test_paper_scenario_settles_before_the_theorem_3_bound(tmp_path, fmu3):
    scenario = load_scenario("paper")
    result = run_cosim(scenario, tmp_path / "paper.mcap", fmu_path=fmu3)
    assert result.status == "completed"
    ticks = read_run(result.log_path).ticks
    m = run_metrics(ticks)
    bound = theorem3_bound(scenario.config.controller)
    assert bound == pytest.approx(4.0)
    assert m["settling_surfaces_s"] < lemma1_bound(scenario.config.controller)
    assert m["settling_velocity_s"] < bound
    assert m["settling_position_s"] < bound
    late = ticks["t"] >= bound
    for field in ("x_e", "y_e", "e_u", "e_v", "s1", "s2"):
        assert np.abs(ticks[field][late]).max() < 1e-3, field
    # the paper's claims: velocity errors start at tens of m/s and converge before 1 s... within 2 s here
    assert np.hypot(ticks["e_u"][0], ticks["e_v"][0]) > 10


@pytest.mark.parametrize(("mass", "friction"), [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)])
def test_errors_stay_bounded_with_disturbances_and_20_percent_mismatch(tmp_path, fmu3, mass, friction):
    """Bound checked: after 2 T_max = 4 s, position error < 1 mm, velocity error < 1 cm/s and
    |S| < 0.05 m/s, with F_wu = 0.05 + 0.05 sin 2t N, F_wv = -0.03 + 0.03 sin 1.5t N,
    M_wr = 0.002 sin t N m and the plant's mass, inertia and friction off by +-20 %."""
    data = _scenario_data("paper")
    data["model_mismatch"] = {"mass": mass, "friction": friction}
    data["disturbance"] = {"F_wu": {"constant": 0.05, "amplitude": 0.05, "omega": 2.0},
                           "F_wv": {"constant": -0.03, "amplitude": 0.03, "omega": 1.5},
                           "M_wr": {"amplitude": 0.002, "omega": 1.0}}
    result = run_cosim(parse_scenario(data), tmp_path / "robust.mcap", fmu_path=fmu3)
    assert result.status == "completed"
    ticks = read_run(result.log_path).ticks
    late = ticks["t"] >= 4.0
    assert np.hypot(ticks["x_e"], ticks["y_e"])[late].max() < 1e-3
    assert np.hypot(ticks["e_u"], ticks["e_v"])[late].max() < 1e-2
    assert max(np.abs(ticks["s1"][late]).max(), np.abs(ticks["s2"][late]).max()) < 0.05


def test_vehicle_scenario_tracks_within_its_limits(tmp_path, fmu3):
    scenario = load_scenario("vehicle")
    result = run_cosim(scenario, tmp_path / "vehicle.mcap", fmu_path=fmu3)
    assert result.status == "completed"
    ticks = read_run(result.log_path).ticks
    assert ticks["thrust"].min() >= 0.0 and ticks["thrust"].max() <= scenario.limits.T_max
    assert np.abs(ticks["delta"]).max() <= scenario.limits.delta_max
    late = ticks["t"] >= 30.0
    rms = math.sqrt(np.mean((ticks["x_e"] ** 2 + ticks["y_e"] ** 2)[late]))
    assert rms < 0.5, f"RMS position error after 30 s: {rms:.3f} m on a 3 m circle"


def test_a_start_the_control_rate_cannot_hold_is_reported_as_divergence(tmp_path, fmu3):
    data = copy.deepcopy(_scenario_data("paper"))
    data["initial"]["y"] = -1.0  # docs/spec.md §8: unstable at 1 kHz
    result = run_cosim(parse_scenario(data), tmp_path / "diverged.mcap", fmu_path=fmu3)
    assert result.status == "diverged" and result.exit_code == 3
    assert "tick" in result.message
    record = read_run(result.log_path)
    assert record.complete
    assert 0 < record.ticks.size < 10_000
    assert all(np.isfinite(record.ticks[f]).all() for f in record.ticks.dtype.names)  # no NaN written
    assert any("diverged" in m for m in log_messages(record))
