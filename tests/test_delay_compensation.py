"""The state predictor of control/delay_compensation.py: its prediction against eq. (3) solved
by scipy's odeint (the reference of tests/helpers/plant_reference.py) with the same commands, and the
vehicle controller flown over a delayed link. The link is emulated (runtime.link_emulation: the
plant FMU at 400 Hz, each state component and each command as late as a flight against ArduPilot
SITL measured them), because the delays are the thing to vary and SITL's own cannot be set."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from helpers.plant_reference import PAPER, rhs
from scipy.integrate import odeint

from controller_runtime.control.delay_compensation import StatePredictor
from controller_runtime.control.vehicle_model import VehicleModel
from controller_runtime.runtime.link_emulation import ARDUPILOT_SITL, fly
from controller_runtime.scenario import load_scenario, parse_scenario, with_overrides

RATE = 50


def _odeint(s, commands, spans):
    """(state at each span's end) of eq. (3) by odeint, the commands held over their spans."""
    out, s = [np.array(s)], np.array(s)
    for (thrust, delta), span in zip(commands, spans, strict=True):
        s = odeint(lambda z, _t, u=(thrust, delta): rhs(PAPER, z, (*u, 0.0, 0.0, 0.0)), s, [0.0, span],
                   rtol=1e-12, atol=1e-13)[-1]
        out.append(s)
    return out


@pytest.mark.parametrize("horizons", [(0.095,) * 6, (0.18, 0.18, 0.045, 0.045, 0.045, 0.095),
                                      (0.3, 0.3, 0, 0, 0, 0.02)])
def test_each_component_is_eq3_carried_over_its_horizon_with_the_commands_sent(horizons):
    dt = 0.02
    pred = StatePredictor(VehicleModel(), horizons, dt)
    commands = [(0.3 + 0.05 * k, 0.1 * (-1) ** k) for k in range(pred.n + 3)]  # the oldest fall out
    for c in commands:
        pred.push(*c)
    state = [0.4, -0.2, 0.7, 0.25, -0.05, 0.12]
    got = pred.predict(state)
    big = max(horizons)
    for i, h in enumerate(horizons):  # the reference: the change over the last h of the whole window
        kept = commands[-pred.n:]
        first = big - (pred.n - 1) * dt
        spans = [first] + [dt] * (pred.n - 1)
        start = big - h  # split the window where component i's part begins
        cut_spans, cut_commands, t = [], [], 0.0
        for c, span in zip(kept, spans, strict=True):
            if t < start < t + span:
                cut_spans += [start - t, t + span - start]
                cut_commands += [c, c]
            else:
                cut_spans.append(span)
                cut_commands.append(c)
            t += span
        states = _odeint(state, cut_commands, cut_spans)
        ends = np.cumsum([0.0, *cut_spans])
        at_start = states[int(np.argmin(np.abs(ends - start)))]
        assert got[i] == pytest.approx(state[i] + states[-1][i] - at_start[i], abs=2e-6)
    assert StatePredictor(VehicleModel(), (0.0,) * 6, dt).predict(state) is state  # off: as measured


def _fly_delayed(compensate: bool, duration: float = 40.0, speed_gain: complex = 1.0,
                 trim: float = 0.0) -> tuple[float, float]:
    """(RMS position error over the second half, share of ticks with the rudder at its limit) over
    ArduPilot SITL's link as a 40 s flight measured it (runtime.link_emulation). `speed_gain`: the
    measured body velocity (u + i v) is the true one times this (an estimator that reads the speed
    low and turned); `trim`: the controller's velocity_trim [s]; `compensate`: the controller is
    told the link's delays."""
    scenario = with_overrides(load_scenario("vehicle"), rate=float(RATE))
    link = dataclasses.replace(ARDUPILOT_SITL, speed_gain=speed_gain)
    if compensate:
        table = copy.deepcopy(scenario.table)
        table["controller"].update(command_delay=link.rudder_late, velocity_trim=trim, state_age=dict(link.ages))
        scenario = parse_scenario(table)
    flight = fly(scenario, link, duration)
    return flight.rms, flight.rudder_at_limit


def test_over_a_link_with_sitls_delays_the_predictor_ends_the_rudders_limit_cycle():
    plain_rms, plain_limit = _fly_delayed(False)
    predicted_rms, predicted_limit = _fly_delayed(True)
    assert plain_limit > 0.5  # without it the yaw-rate loop bangs the rudder from stop to stop
    assert predicted_limit < 0.05
    assert predicted_rms < 0.5 * plain_rms and predicted_rms < 0.03


EKF_SPEED = ARDUPILOT_SITL.speed_gain  # EKF3 in SITL: the speed 0.906 of its own positions' rate, turned 3.3 deg


def test_a_velocity_read_low_and_turned_costs_the_track_and_the_trim_takes_it_back():
    """The velocity trim: with the velocity as ArduPilot's EKF reads it (9 % low, 3.3 deg off) the predicted
    flight loses the track; trimmed to the position's rate over 4 s (vehicle_sitl's T) it flies
    as with the true one."""
    true_rms, _ = _fly_delayed(True)
    low_rms, _ = _fly_delayed(True, speed_gain=EKF_SPEED)
    trimmed_rms, trimmed_limit = _fly_delayed(True, speed_gain=EKF_SPEED, trim=4.0)
    assert low_rms > 2 * true_rms and low_rms > 0.03, (true_rms, low_rms)
    assert trimmed_rms < 1.5 * true_rms and trimmed_rms < 0.03 and trimmed_limit < 0.05, (true_rms, trimmed_rms)


@pytest.mark.parametrize("gain", [1.0, EKF_SPEED, 1.1])
def test_the_trim_gives_the_positions_rate_on_a_circle_with_the_position_late(gain):
    """control.velocity_trim alone: a 3 m circle at 0.3 m/s with 14 deg of sideslip, the position
    135 ms late, the velocity as measured times `gain`; after 25 s the trimmed body velocity is the
    true one within 0.5 % of the speed (unchanged, to 1e-5 m/s, when the two agree)."""
    from controller_runtime.control.velocity_trim import VelocityTrim

    dt, w, radius, slip, lag = 0.02, 0.1, 3.0, math.radians(14.0), 0.135
    trim = VelocityTrim(2.0, lag, dt)
    for k in range(round(30.0 / dt)):
        t = k * dt
        course = w * t + math.pi / 2
        theta = course - slip
        body = 0.3 * complex(math.cos(slip), math.sin(slip))  # (u, v): the course turned into the body
        late = t - lag
        x, y = radius * math.cos(w * late), radius * math.sin(w * late)
        measured = body * gain
        _, _, _, u, v, _ = trim.correct([x, y, theta, measured.real, measured.imag, w])
        if t >= 25.0:
            assert abs(complex(u, v) - body) < (1e-5 if gain == 1.0 else 0.005 * 0.3), (t, u, v, body)
