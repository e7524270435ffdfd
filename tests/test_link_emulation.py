"""runtime.link_emulation, an autopilot's link on the simulated clock: with no delays it flies as
`acv sim` does; over ArduPilot SITL's link (the state's ages, the commands' lateness, EKF3's
velocity read low and turned, the heading in [-pi, pi] as ATTITUDE gives it) the NMPC of
vehicle_sitl_nmpc flies within 2 cm of the true track, and without its velocity trim it does not."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.link_emulation import ARDUPILOT_SITL, Link, fly
from controller_runtime.scenario import load_scenario, parse_scenario, with_overrides

RATE = 50.0


def test_without_a_link_it_flies_as_acv_sim(tmp_path, fmu3):
    scenario = with_overrides(load_scenario("vehicle"), rate=RATE, duration=20.0)
    ticks = read_run(run_cosim(scenario, tmp_path / "sim.mcap", fmu_path=fmu3).log_path).ticks
    half = ticks["t"] >= 10.0
    sim = math.sqrt(float(np.mean(ticks["x_e"][half] ** 2 + ticks["y_e"][half] ** 2)))
    flight = fly(scenario, Link(physics_hz=RATE))
    assert flight.rms == pytest.approx(sim, rel=1e-9, abs=1e-12)
    assert flight.rms_as_measured == pytest.approx(flight.rms, rel=1e-12)


def test_a_physics_rate_that_is_no_multiple_of_the_control_rate_is_refused():
    with pytest.raises(ValueError, match="must be a whole multiple of the control rate"):
        fly(with_overrides(load_scenario("vehicle"), rate=RATE), Link(physics_hz=120.0))


@pytest.mark.slow  # two 60 s flights of the NMPC, its solves inline: about 25 s
def test_the_nmpc_over_ardupilots_link_keeps_the_track_with_its_velocity_trim():
    scenario = with_overrides(load_scenario("vehicle_sitl_nmpc"), rate=RATE, duration=60.0)
    trimmed = fly(scenario, ARDUPILOT_SITL)
    table = copy.deepcopy(scenario.table)
    table["controller"]["velocity_trim"] = 0.0
    believed = fly(parse_scenario(table), ARDUPILOT_SITL)
    assert trimmed.rms < 0.02 and trimmed.rudder_at_limit < 0.05, trimmed
    assert believed.rms > 2 * trimmed.rms, (believed, trimmed)
    # what the vehicle's own position says lags the true one by its age: 0.135 s at 0.3 m/s
    assert trimmed.rms_as_measured > trimmed.rms + 0.02
    r = trimmed.report
    assert r["nmpc_late_plans"] == 0 and r["nmpc_fallback_ticks"] <= 0.15 * RATE + 1, r  # the first plan's budget
