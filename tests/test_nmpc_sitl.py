"""The NMPC flown by `acv sitl` through the real autopilots, its solves in the planner process
beside the 50 Hz loop (runtime.planner). Both flights are in this one module so that the suite's
workers (one module each) never fly two of them at once: two planners beside two autopilot SITLs
on two CPUs starve the autopilots, and ArduPilot disarms on its GCS failsafe. Skipped, with the
reason, where an autopilot or a network namespace is missing."""

from __future__ import annotations

import pytest
from conftest import acv_run
from helpers.nmpc_flight import SCENARIO, check_nmpc_flight
from helpers.sitl_harness import ardupilot_binary, netns_problem, px4_dir

ARDUPILOT, PX4 = ardupilot_binary(), px4_dir()
DURATION = 20.0
pytestmark = [pytest.mark.sitl, pytest.mark.slow]


@pytest.mark.skipif(ARDUPILOT is None or netns_problem() is not None,
                    reason="no ArduPilot SITL binary or no network namespace")
def test_acv_sitl_flies_the_nmpc_with_its_solves_beside_the_loop(tmp_path):
    log = tmp_path / "nmpc.mcap"
    result = acv_run("sitl", "--ardupilot", str(ARDUPILOT), "--scenario", SCENARIO["ardupilot"], "--duration",
                     str(DURATION), "--out", str(log), timeout=DURATION + 180)
    assert result.returncode == 0, result.stdout + result.stderr
    check_nmpc_flight(log, DURATION)


@pytest.mark.skipif(PX4 is None or netns_problem() is not None, reason="no PX4 SITL or no network namespace")
def test_acv_sitl_flies_the_nmpc_through_px4_with_its_solves_beside_the_loop(tmp_path):
    log = tmp_path / "nmpc.mcap"
    result = acv_run("sitl", "--autopilot", "px4", "--px4", str(PX4), "--scenario", SCENARIO["px4"],
                     "--duration", str(DURATION), "--out", str(log), timeout=DURATION + 180)
    assert result.returncode == 0, result.stdout + result.stderr
    check_nmpc_flight(log, DURATION)
