"""Rover's stick disarm against `acv vehicle`, which acts on ARMING_RUDDER as Rover does (the real
Rover is in test_ardupilot_sitl.py): with 2, three seconds of steering at full left and the motor
idle disarm the craft, which is what a controller coasting into a turn with the rudder at its stop
commands; so acv hil refuses 2 before arming, naming the parameter and the fix."""

from __future__ import annotations

import signal
import time

import pytest
from conftest import acv, free_port

from controller_runtime.log.reader import read_run
from hil.bridge.preflight import Preflight
from hil.mavlink.link import VehicleLink

pytestmark = pytest.mark.slow  # seconds of a vehicle on the wall clock


@pytest.fixture
def vehicle():
    port = free_port()
    process = acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "60")
    gcs = VehicleLink(f"udpout:127.0.0.1:{port}", sysid=255)
    gcs.wait_for_vehicle(20)
    yield port, gcs
    gcs.close()
    process.send_signal(signal.SIGINT)
    process.communicate(timeout=30)


def _hold_full_left(gcs: VehicleLink, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        gcs.mav.rc_channels_override_send(gcs.target_system, gcs.target_component, 1000, 65535, 1500,
                                          *([65535] * 5))
        gcs.pump(0.05)


@pytest.mark.parametrize(("value", "armed"), [(2, False), (0, True)])
def test_full_left_with_the_motor_idle_disarms_only_with_arming_rudder_2(vehicle, value, armed):
    _, gcs = vehicle
    assert gcs.set_param("ARMING_RUDDER", value) == value
    pre = Preflight(gcs, "ardupilot", say=lambda text: None)
    pre.enter_manual()
    pre.arm()
    _hold_full_left(gcs, 2.5)
    assert gcs.tel.armed  # not yet: the gesture takes 3 s
    _hold_full_left(gcs, 1.5)
    gcs.pump(1.5)
    assert gcs.tel.armed is armed


def test_acv_hil_refuses_arming_rudder_2_before_arming(vehicle, tmp_path):
    port, gcs = vehicle
    assert gcs.set_param("ARMING_RUDDER", 2) == 2
    hil = acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "2",
              "--out", str(tmp_path / "refused.mcap"))
    out, err = hil.communicate(timeout=60)
    assert hil.returncode == 5, out + err
    assert "ARMING_RUDDER is 2" in err and "set ARMING_RUDDER 0" in err and "Traceback" not in out + err
    assert "armed" not in out.splitlines()
    assert read_run(tmp_path / "refused.mcap").complete
