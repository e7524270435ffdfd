"""The autopilot's own stop for a silent bridge (hil/mavlink/failsafe.py), against `acv vehicle` (which
answers and acts on the same parameters as the autopilots; the real ones are in
test_ardupilot_sitl.py and test_px4_sitl.py): a vehicle without one is refused with the parameter
named, `--set-failsafe` writes it, `--no-autopilot-failsafe` flies with a warning, a killed bridge
is disarmed by the vehicle, and a bridge that was itself stalled ends the run as telemetry lost."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from conftest import acv, counters, free_port, wait_until_armed

from controller_runtime.log.reader import read_run
from hil.mavlink.link import VehicleLink

pytestmark = pytest.mark.slow  # real-time runs of tens of seconds


def _hil(port: int, out, *extra: str, duration: str = "2") -> subprocess.Popen:
    return acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", duration,
               "--out", str(out), *extra)


def test_a_vehicle_without_a_failsafe_is_refused_unless_set_or_waived(tmp_path):
    port = free_port()
    vehicle = acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "90")
    try:
        gcs = VehicleLink(f"udpout:127.0.0.1:{port}", sysid=255)
        gcs.wait_for_vehicle(20)
        assert gcs.set_param("FS_GCS_ENABLE", 0) == 0
        gcs.close()
        refused = _hil(port, tmp_path / "refused.mcap")
        out, err = refused.communicate(timeout=60)
        assert refused.returncode == 5, out + err
        assert "FS_GCS_ENABLE is 0, not 1 or 2" in err and "Traceback" not in out + err
        assert "armed" not in out.splitlines()
        assert read_run(tmp_path / "refused.mcap").complete  # the log of a refusal is whole too
        waived = _hil(port, tmp_path / "waived.mcap", "--no-autopilot-failsafe")
        out, err = waived.communicate(timeout=60)
        assert waived.returncode == 0 and "warning: --no-autopilot-failsafe" in out, out + err
        written = _hil(port, tmp_path / "set.mcap", "--set-failsafe")
        out, err = written.communicate(timeout=60)
        assert written.returncode == 0, out + err
        assert "failsafe: if acv hil goes silent the vehicle disarms after 3 s (FS_GCS_ENABLE 1" in out
        again = _hil(port, tmp_path / "again.mcap")  # the value written stays: required, and now found
        assert again.wait(timeout=60) == 0
    finally:
        vehicle.send_signal(signal.SIGINT)
        vehicle.communicate(timeout=30)


def test_a_killed_bridge_is_disarmed_by_the_vehicles_failsafe(tmp_path):
    port = free_port()
    vehicle = acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "25")
    hil = _hil(port, tmp_path / "killed.mcap", duration="30")
    wait_until_armed(hil)
    time.sleep(1.0)
    hil.kill()  # no neutral, no release, no disarm: the vehicle must stop the craft itself
    hil.communicate(timeout=30)
    out, err = vehicle.communicate(timeout=60)
    assert vehicle.returncode == 0, err
    assert counters(out.splitlines()[-1])["failsafe_disarms"] == 1, out


def test_a_stalled_bridge_ends_the_run_as_telemetry_lost(tmp_path):
    """SIGSTOP for 2 s (longer than --telemetry-timeout, shorter than the vehicle's failsafe): the
    bridge finds that it was not running and stops, instead of carrying on as if nothing happened."""
    port = free_port()
    vehicle = acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "40")
    try:
        hil = _hil(port, tmp_path / "stalled.mcap", duration="20")
        wait_until_armed(hil)
        time.sleep(1.0)
        hil.send_signal(signal.SIGSTOP)
        time.sleep(2.0)
        hil.send_signal(signal.SIGCONT)
        out, err = hil.communicate(timeout=60)
        assert hil.returncode == 4, out + err
        assert "acv hil itself was stalled for" in err and "longer than --telemetry-timeout 0.5 s" in err
        assert "disarm confirmed (HEARTBEAT)" in out
        record = read_run(tmp_path / "stalled.mcap")
        assert record.complete and record.result()["status"] == "telemetry_lost"
    finally:
        vehicle.send_signal(signal.SIGINT)
        vehicle.communicate(timeout=30)
