"""The underactuated FxTSMC of vehicle mode (docs/vehicle_controller.md): the guidance's exact
derivatives against finite differences, the allocation within the limits and exact where the
limits allow, the four vehicle scenarios flown with every command within the limits, the
yaw-rate surface settling within its fixed-time bound from scattered starts, and the paper
scenario with the reaching terms applied as forces."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from controller_runtime.control.bounds import underactuated_bounds
from controller_runtime.control.constant_bearing import BearingGains, ConstantBearingGuidance
from controller_runtime.control.underactuated import UnderactuatedFxTSMC, UnderactuatedParams, wrap
from controller_runtime.control.vehicle_model import ActuatorLimits
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario, parse_scenario, with_overrides
from controller_runtime.scenario.loader import _builtin_path as builtin_path
from controller_runtime.scenario.loader import read_toml

# RMS position error over the second half of each 60 s run [m]: the goals
GOALS = {"vehicle": 0.002, "vehicle_figure_eight": 0.01, "vehicle_waypoints": 0.02, "vehicle_gusts": 0.03}


def _path(t: float) -> tuple[list[float], list[float]]:
    """A smooth made-up motion: the state (x, y, theta, u, v, r) at t, and a reference sample."""
    x, y, th = 0.3 * math.sin(0.7 * t) + 0.1 * t, -0.2 * math.cos(0.5 * t), 0.4 * math.sin(0.3 * t) + 0.2
    xd, yd, thd = 0.21 * math.cos(0.7 * t) + 0.1, 0.1 * math.sin(0.5 * t), 0.12 * math.cos(0.3 * t)
    c, s = math.cos(th), math.sin(th)
    state = [x, y, th, c * xd + s * yd, -s * xd + c * yd, thd]
    ref = [math.cos(0.2 * t), math.sin(0.2 * t), -0.2 * math.sin(0.2 * t), 0.2 * math.cos(0.2 * t),
           -0.04 * math.cos(0.2 * t), -0.04 * math.sin(0.2 * t)]
    return state, ref


def test_constant_bearing_derivatives_match_finite_differences():
    g = ConstantBearingGuidance(BearingGains(approach_speed=0.3, approach_distance=0.4))
    h = 1e-6
    for t in (0.0, 1.3, 4.7, 9.1):
        values = []
        for dt in (-h, 0.0, h):
            g.update(*_path(t + dt)[0], _path(t + dt)[1])
            values.append((g.vx_d, g.vy_d, g.u_d, g.v_d, g.chi_d))
        g.update(*_path(t)[0], _path(t)[1])
        fd = [(b - a) / (2 * h) for a, b in zip(values[0], values[2], strict=True)]
        assert g.ax_d == pytest.approx(fd[0], abs=1e-6) and g.ay_d == pytest.approx(fd[1], abs=1e-6)
        assert g.ud_dot == pytest.approx(fd[2], abs=1e-6) and g.vd_dot == pytest.approx(fd[3], abs=1e-6)
        assert g.chi_dot == pytest.approx(fd[4], abs=1e-5)


def test_allocation_stays_within_the_limits_and_is_exact_where_they_allow():
    ctrl = UnderactuatedFxTSMC(UnderactuatedParams(steerage_thrust=0.3), limits=ActuatorLimits(enabled=True))
    rng = random.Random(5)
    for _ in range(2000):
        fx, fy = rng.uniform(-3, 3), rng.uniform(-1, 1)
        thrust, delta = ctrl.allocate(fx, fy)
        assert 0.0 <= thrust <= 2.0 and abs(delta) <= 0.5 + 1e-12
        if 0.0 < fx < 1.5 and abs(fy) < 0.4 * fx:  # reachable: T = |f| < T_max, |delta| < delta_max
            assert thrust * math.cos(delta) == pytest.approx(fx, rel=1e-9)
            assert thrust * math.sin(delta) == pytest.approx(fy, rel=1e-9, abs=1e-12)
        if fx <= 0.0 and fy == 0.0:
            assert thrust == 0.0  # nothing asked along the nose, no turn: the fan stops


@pytest.fixture(scope="module")
def flown(tmp_path_factory, fmu3):
    out = {}
    for name in GOALS:
        result = run_cosim(load_scenario(name), tmp_path_factory.mktemp(name) / "run.mcap", fmu_path=fmu3)
        assert result.status == "completed", result.message
        out[name] = read_run(result.log_path).ticks
    return out


@pytest.mark.parametrize("name", sorted(GOALS))
def test_vehicle_scenarios_fly_within_the_limits_on_every_tick(flown, name):
    ticks = flown[name]
    assert ticks.size == 60_000
    assert ticks["thrust"].min() >= 0.0 and ticks["thrust"].max() <= 2.0
    assert np.abs(ticks["delta"]).max() <= 0.5
    half = ticks["t"] >= 30.0
    rms = math.sqrt(float(np.mean(ticks["x_e"][half] ** 2 + ticks["y_e"][half] ** 2)))
    assert rms <= GOALS[name], f"{name}: RMS {rms:.4f} m over the second half"


def test_the_yaw_rate_surface_settles_within_its_bound_from_scattered_starts(fmu3):
    base, _ = read_toml(builtin_path("vehicle"))
    t_s, _, _ = underactuated_bounds(UnderactuatedParams())
    rng = random.Random(11)
    for _ in range(6):
        data = {**base, "duration": 20.0, "initial": {"x": rng.uniform(-1, 1), "y": -3.0 + rng.uniform(-1, 1),
                                                      "theta": rng.uniform(-math.pi, math.pi)}}
        r = run_cosim(parse_scenario(data), fmu_path=fmu3, log=False).result
        assert r["status"] == "completed"
        assert r["peak_thrust_N"] <= 2.0 and r["peak_rudder_rad"] <= 0.5
        assert r["max_position_error_m"] < 5.0  # it came round, wherever it started
    ticks = read_run(run_cosim(with_overrides(load_scenario("vehicle"), duration=20.0), fmu_path=fmu3).log_path).ticks
    settled = np.flatnonzero(np.abs(ticks["s2"]) >= 1e-3)
    assert ticks["t"][settled[-1] + 1] < t_s  # S2 reaches zero and stays, well within T_S = 36.7 s


def test_force_reaching_reproduces_the_papers_settling(fmu3):
    for reaching in ("actuator", "force"):
        base, _ = read_toml(builtin_path("paper"))
        data = {**base, "duration": 5.0, "controller": {**base.get("controller", {}), "reaching": reaching}}
        r = run_cosim(parse_scenario(data), fmu_path=fmu3, log=False).result
        assert r["settling_surfaces_s"] <= 2.0 and r["settling_velocity_s"] <= 4.0, (reaching, r)


def test_wrap_is_the_angle_in_minus_pi_to_pi():
    for a in np.linspace(-20, 20, 401):
        w = wrap(float(a))
        assert -math.pi <= w < math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
