"""The rudder's centre of percussion (docs/vehicle_controller.md), checked on the plant FMU
(the C model, not the controller's own equations), and the reference of the tracked point against
finite differences."""

from __future__ import annotations

import math

import pytest

from controller_runtime.control.percussion_point import PercussionPoint, percussion_distance
from controller_runtime.runtime.plant_fmu import PlantFMU
from controller_runtime.scenario import load_scenario


def _lateral_accelerations(fmu3, share: float) -> tuple[float, float]:
    """Body-lateral acceleration of the centre of mass and of the point `share` of the way to
    J/(m a) ahead, over 10 us of full thrust with the rudder at 0.4 rad, from the FMU's states, on
    vehicle_gusts' plant (20 % heavier than the controller's model), Coulomb friction off so the
    sway is not held at rest."""
    scenario = load_scenario("vehicle_gusts")
    lead = share * percussion_distance(scenario.vehicle)  # the controller's nominal model
    params = {**scenario.plant_parameters(), "u0": 0.3, "v0": 0.0, "r0": 0.0, "theta0": 0.0, "d_us": 0.0,
              "d_vs": 0.0, "d_rs": 0.0, "h_internal": 1e-7}
    h = 1e-5
    with PlantFMU(fmu3, params) as plant:
        plant.set_inputs(1.0, 0.4)
        plant.advance_to(h)
        u, v, r = (plant.get(name) for name in ("u", "v", "r"))
    centre = v / h + 0.5 * (0.3 + u) * 0.5 * r  # v' + u r, u and r averaged over the step
    return centre, centre + lead * r / h


def test_the_rudder_leaves_its_centre_of_percussion_unmoved_on_the_fmu(fmu3):
    centre, at_point = _lateral_accelerations(fmu3, 1.0)
    assert centre == pytest.approx(1.0 * math.sin(0.4) / (0.585 * 1.2), rel=1e-3)  # T sin(delta) / m
    assert abs(at_point) < 1e-3 * abs(centre)
    _, halfway = _lateral_accelerations(fmu3, 0.5)
    assert halfway == pytest.approx(0.5 * centre, rel=1e-2)  # so it is that point and no other


def _circle(t: float) -> list[float]:
    w, rad = 0.1, 3.0
    return [rad * math.sin(w * t), -rad * math.cos(w * t), rad * w * math.cos(w * t), rad * w * math.sin(w * t),
            -rad * w * w * math.sin(w * t), rad * w * w * math.cos(w * t)]


@pytest.mark.parametrize("sideslip", [lambda t: 0.3, lambda t: 0.3 + 0.2 * math.sin(0.7 * t)])
def test_the_tracked_points_reference_has_the_rates_it_claims(sideslip):
    dt = 1e-4
    point = PercussionPoint(1.0, 2.0, load_scenario("vehicle").vehicle, dt)
    samples = []
    for k in range(30_001):
        t = k * dt
        ref = _circle(t)
        samples.append(list(point.reference(math.atan2(ref[3], ref[2]) + sideslip(t), ref)))
    steady = sideslip(0.0) == sideslip(1.0)
    for k in (5_000, 17_000, 29_000):
        before, now, after = samples[k - 1], samples[k], samples[k + 1]
        for i in range(4):  # position -> velocity, velocity -> acceleration
            rate = (after[i] - before[i]) / (2 * dt)
            if i < 2 or steady:  # the acceleration leaves out the lagged sideslip's own acceleration
                assert rate == pytest.approx(now[i + 2], abs=1e-6), (k, i)
    assert math.hypot(samples[-1][0] - _circle(3.0)[0], samples[-1][1] - _circle(3.0)[1]) == pytest.approx(
        percussion_distance(load_scenario("vehicle").vehicle), rel=1e-9)
