"""The NMPC baseline (control/nmpc.py): its plan against eq. (3) solved by another integrator
(scipy's adaptive Dormand-Prince, not the plan's RK4), within the limits; the figure eight flown
in `acv sim` within 0.01 m over the second half, the solve a task of its own whose overruns are
counted; a log of it reproduced bit for bit by `acv replay --verify`; bad configurations
refused by name."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controller_runtime.errors import ConfigError
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario

NMPC = {"controller.type": "nmpc"}


def _eq3(model, smoothing: float, thrust: float, delta: float):
    def f(_t, s):
        _, _, th, u, v, r = s
        sgn = lambda z: math.tanh(z / smoothing)  # noqa: E731
        fx, fy = model.b_f * thrust * math.cos(delta), model.b_f * thrust * math.sin(delta)
        return [math.cos(th) * u - math.sin(th) * v, math.sin(th) * u + math.cos(th) * v, r,
                (-model.d_us * sgn(u) - model.d_u * u + fx) / model.m + v * r,
                (-model.d_vs * sgn(v) - model.d_v * v + fy) / model.m - u * r,
                (-model.d_rs * sgn(r) - model.d_r * r - model.a * fy) / model.J]
    return f


def test_the_plan_is_eq3_as_another_integrator_solves_it_within_the_limits():
    scenario = load_scenario("vehicle_figure_eight", overrides=NMPC)
    ctrl = scenario.build_controller()
    ctrl.plan(3.0, [0.5, 0.2, 0.3, 0.25, -0.02, 0.05])
    p, lim = ctrl.params, scenario.limits
    assert ctrl.U[0].min() >= -1e-7 and ctrl.U[0].max() <= lim.T_max + 1e-7
    assert np.abs(ctrl.U[1]).max() <= lim.delta_max + 1e-7
    assert ctrl.U[0].max() > 0.01 and np.abs(ctrl.U[1]).max() > 0.05  # a plan that does something
    step = ctrl._one  # the plan's own RK4 interval: its nodes satisfy it (the NLP converged)
    defects = [np.abs(np.asarray(step(ctrl.X[:, k], ctrl.U[:, k], np.zeros(3))).ravel() - ctrl.X[:, k + 1]).max()
               for k in range(ctrl.n)]
    assert max(defects) < 1e-8
    local, drift, state = 0.0, 0.0, ctrl.X[:, 0]
    for k in range(ctrl.n):  # by another integrator: each interval from the plan's node, and the whole horizon
        f = _eq3(scenario.vehicle, p.sign_smoothing, *ctrl.U[:, k])
        one = solve_ivp(f, (0.0, p.interval), ctrl.X[:, k], method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        state = solve_ivp(f, (0.0, p.interval), state, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        local = max(local, float(np.hypot(*(one[:2] - ctrl.X[:2, k + 1]))))
        drift = max(drift, float(np.hypot(*(state[:2] - ctrl.X[:2, k + 1]))))
    print(f"plan against DOP853: {local:.3g} m an interval, {drift:.3g} m over {p.horizon:g} s")
    assert local < 1e-4 and drift < 5e-3  # RK4's own error, two steps an interval
    cmd = ctrl.command
    assert 0.0 <= cmd[0] <= lim.T_max and abs(cmd[1]) <= lim.delta_max


def test_the_nmpc_flies_the_figure_eight_within_a_centimetre(tmp_path, fmu3):
    scenario = load_scenario("vehicle_figure_eight", overrides=NMPC)
    run = run_cosim(scenario, tmp_path / "f8.mcap", fmu_path=fmu3)
    assert run.status == "completed", run.message
    ticks = read_run(run.log_path).ticks
    half = ticks["t"] >= 30.0
    rms = math.sqrt(float(np.mean(ticks["x_e"][half] ** 2 + ticks["y_e"][half] ** 2)))
    assert rms <= 0.01, f"NMPC: RMS {rms:.4f} m over the second half of the figure eight"
    assert ticks["thrust"].min() >= 0.0 and ticks["thrust"].max() <= 2.0 and np.abs(ticks["delta"]).max() <= 0.5
    r = run.result
    assert r["nmpc_solves"] >= 300  # one a 0.2 s interval over 60 s, and any solved again
    assert "nmpc" in r["overruns"] and r["cycle_overruns"] >= 300  # each solve is longer than a 1 ms cycle
    assert 0 < r["nmpc_solve_mean_us"] <= r["nmpc_solve_max_us"]


def test_a_heading_reported_in_minus_pi_to_pi_plans_as_the_unwrapped_one():
    """Autopilots report the heading in [-pi, pi]: where it wraps, the next plan starts on the warm
    start's branch, so it equals the plan from the unwrapped heading (a 2 pi jump taken as it comes
    was planned as a whole turn to unwind: the rudder at its stop and the craft spinning in SITL)."""
    commands = []
    for wrap in (0.0, -2 * math.pi):
        ctrl = load_scenario("vehicle", overrides=NMPC).build_controller()
        ctrl.plan(0.0, [0.0, 0.0, 3.1, 0.3, 0.0, 0.1])
        ctrl.plan(0.2, [0.06, 0.0, 3.12 + wrap + 0.06, 0.3, 0.0, 0.1])  # past pi: reported as 3.18 - 2 pi
        commands.append(ctrl.command)
    assert commands[1] == pytest.approx(commands[0], abs=1e-6)


@pytest.mark.parametrize("trim", [0.0, 4.0])
def test_a_log_of_the_nmpc_replays_bit_for_bit(tmp_path, fmu3, trim):
    scenario = load_scenario("vehicle", overrides={**NMPC, "duration": 6.0, "controller.velocity_trim": trim})
    run = run_cosim(scenario, tmp_path / "c.mcap", fmu_path=fmu3)
    assert run.status == "completed", run.message
    out = subprocess.run([sys.executable, "-m", "controller_runtime.cli", "replay", str(run.log_path), "--verify"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "6000 ticks reproduced bit for bit" in out.stdout
    assert "NMPC solves" in out.stdout


@pytest.mark.parametrize(("overrides", "words"), [
    ({"actuator_mode": "paper"}, 'needs actuator_mode = "vehicle"'),
    ({"controller.interval": 0.0015, "controller.horizon": 0.003},
     "controller.interval (0.0015 s) must be a whole number of control periods"),
    ({"controller.horizon": 1.1}, "controller.horizon (1.1 s) must be a whole number of intervals"),
    ({"controller.velocity_weight": -1.0}, "controller.velocity_weight"),
    ({"controller.velocity_trim": 0.002}, "controller.velocity_trim (0.002 s) must be 0 (off) or at least 4 periods"),
])
def test_bad_nmpc_configurations_are_refused_by_name(overrides, words):
    with pytest.raises(ConfigError) as err:
        load_scenario("vehicle", overrides={**NMPC, **overrides})
    assert words in str(err.value)
