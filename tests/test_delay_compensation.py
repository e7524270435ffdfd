"""The state predictor of control/delay_compensation.py: its prediction against eq. (3) solved
by scipy's odeint (the reference of tests/plant_reference.py) with the same commands, and the
vehicle controller flown over a delayed link. The link is emulated here (the plant FMU at 400 Hz,
the state seen 55 ms late and each command applied 40 ms late: what a flight against ArduPilot
SITL measured), because the delay is the one thing to vary and SITL's own delay cannot be set."""

from __future__ import annotations

import collections
import copy
import math

import numpy as np
import pytest
from plant_reference import PAPER, rhs
from scipy.integrate import odeint

from controller_runtime.control.delay_compensation import StatePredictor
from controller_runtime.control.vehicle_model import VehicleModel
from controller_runtime.runtime.closed_loop import ClosedLoop
from controller_runtime.runtime.plant_fmu import PlantFMU
from controller_runtime.scenario import load_scenario, parse_scenario, with_overrides
from fmu_plant.build import ensure_fmu

PHYSICS_HZ, RATE = 400, 50
STATE_LATE_S, COMMAND_LATE_S = 0.055, 0.040


@pytest.mark.parametrize("delay", [0.02, 0.095, 0.3])
def test_the_prediction_is_eq3_carried_forward_with_the_commands_sent(delay):
    dt = 0.02
    pred = StatePredictor(VehicleModel(), delay, dt)
    commands = [(0.3 + 0.05 * k, 0.1 * (-1) ** k) for k in range(pred.n + 3)]  # the oldest fall out
    for c in commands:
        pred.push(*c)
    state = [0.4, -0.2, 0.7, 0.25, -0.05, 0.12]
    got = pred.predict(state)
    s = np.array(state)
    first = delay - (pred.n - 1) * dt
    for k, (thrust, delta) in enumerate(commands[-pred.n:]):
        span = first if k == 0 else dt
        s = odeint(lambda z, _t, u=(thrust, delta): rhs(PAPER, z, (*u, 0.0, 0.0, 0.0)), s, [0.0, span],
                   rtol=1e-12, atol=1e-13)[-1]
    assert np.abs(np.array(got) - s).max() < 2e-6
    assert StatePredictor(VehicleModel(), 0.0, dt).predict(state) is state  # off: the state as measured


def _fly_delayed(loop_delay: float, duration: float = 40.0) -> tuple[float, float]:
    """(RMS position error over the second half, share of ticks with the rudder at its limit)."""
    scenario = with_overrides(load_scenario("vehicle"), rate=float(RATE))
    table = copy.deepcopy(scenario.table)
    table.setdefault("controller", {})["loop_delay"] = loop_delay
    scenario = parse_scenario(table)
    loop = ClosedLoop(scenario)
    loop.reset()
    h, sub = 1.0 / PHYSICS_HZ, PHYSICS_HZ // RATE
    late = round(STATE_LATE_S * PHYSICS_HZ)
    seen: collections.deque = collections.deque(maxlen=late + 1)  # the state as the link delivers it
    queued: collections.deque = collections.deque()
    applied, errors, at_limit = (0.0, 0.0), [], 0
    with PlantFMU(ensure_fmu(scenario.fmu.fmi), scenario.plant_parameters()) as plant:
        for k in range(round(duration * PHYSICS_HZ)):
            t = k * h
            out = list(plant.read_outputs())[:6]
            seen.append(out)
            if k % sub == 0:
                thrust, delta, _ = loop.command(k // sub, t, seen[0])
                queued.append((t + COMMAND_LATE_S, thrust, delta))
                if t >= duration / 2:
                    errors.append(math.hypot(out[0] - loop.ref[0], out[1] - loop.ref[1]))
                    at_limit += abs(delta) >= scenario.limits.delta_max - 1e-9
            while queued and queued[0][0] <= t + 1e-9:
                applied = queued.popleft()[1:]
            plant.set_inputs(*applied)
            plant.advance_to((k + 1) * h)
    return math.sqrt(np.mean(np.square(errors))), at_limit / len(errors)


def test_over_a_delayed_link_the_predictor_ends_the_rudders_limit_cycle():
    plain_rms, plain_limit = _fly_delayed(0.0)
    predicted_rms, predicted_limit = _fly_delayed(STATE_LATE_S + COMMAND_LATE_S)
    assert plain_limit > 0.3  # without it the yaw-rate loop bangs the rudder from stop to stop
    assert predicted_limit < 0.05
    assert predicted_rms < 0.5 * plain_rms and predicted_rms < 0.03
