"""`acv identify` on a real ArduPilot SITL flight of a plant it does not know (mass x1.3, friction
x0.7, vehicle_sitl's link delays: bench/identify_sitl.toml), ArduPilot's EKF3 as the measurement.

What held on every flight measured: m and J within 5 % of the plant's (seven flights: m -3.3 to
+1.0 %, J -1.2 to +0.2 %), the fitted plant predicting the held-out windows open loop to
0.024-0.043 m, and the plant's d_u within its printed 95 % interval (five flights: EKF3's velocity
wanders, so d_u itself comes out 2 to 12 % low, and the interval, each 5 s window one draw, says
so). d_u within 5 % does not hold on every flight, so this test does not claim it."""

from __future__ import annotations

import importlib.util

import pytest
from conftest import acv_run
from helpers.sitl_harness import ROOT, ardupilot_binary, netns_problem

from controller_runtime.scenario import load_scenario

SPEC = importlib.util.spec_from_file_location("identify_sitl", ROOT / "bench" / "identify_sitl.py")
bench = importlib.util.module_from_spec(SPEC)  # the bench's scenario, plant and reading of the report
SPEC.loader.exec_module(bench)

ARDUPILOT = ardupilot_binary()
REASON = ("no ArduPilot SITL binary (set ACV_ARDUPILOT or provide ../shared/ardupilot-sitl/ardurover)"
          if ARDUPILOT is None else netns_problem())
pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.skipif(REASON is not None, reason=REASON or "")]
DURATION = 60.0


def test_a_sitl_flight_gives_m_and_j_within_5_percent_and_d_u_within_its_interval(tmp_path):
    log, craft = tmp_path / "flight.mcap", tmp_path / "craft.toml"
    fly = acv_run("sitl", "--ardupilot", str(ARDUPILOT), "--config", str(bench.SCENARIO_FILE), "--duration",
                  str(DURATION), "--out", str(log), timeout=DURATION + 200)
    assert fly.returncode == 0, fly.stdout[-2000:] + fly.stderr[-2000:]
    fit = acv_run("identify", str(log), "--out", str(craft), timeout=600)
    assert fit.returncode == 0, fit.stdout + fit.stderr
    fitted, half = load_scenario(config=craft).vehicle, bench.intervals(fit.stdout)
    for name in ("m", "J"):
        assert getattr(fitted, name) == pytest.approx(bench.TRUTH[name], rel=0.05), (name, fit.stdout)
    assert abs(fitted.d_u - bench.TRUTH["d_u"]) <= half["d_u"], fit.stdout
    rms = float(fit.stdout.split("RMS position ")[1].split(" m")[0])
    assert rms < 0.1, fit.stdout
