"""Whatever ends a run, the craft is left safe and the log finished: SIGINT, SIGTERM and SIGHUP
(to the process or its whole group, as a terminal, systemd or `docker stop` send them) against
`acv hil` flying `acv vehicle`, with a second ground station watching the vehicle's own
HEARTBEAT; a relay that loses the DISARM datagram; and every other command on the same signals.
All real processes over UDP on loopback; frames decoded by pymavlink's parser."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import acv, free_port, log_messages, mavlink_frames, wait_for_ticks, wait_until_armed
from helpers.sitl_harness import HELPERS

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from controller_runtime.log.reader import read_run

EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}


class Watcher:
    """A second ground station (system 254) that only listens to the vehicle's HEARTBEAT."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254, source_component=190)

    def armed(self, wait: float = 2.5) -> bool:
        """Whether the newest vehicle HEARTBEAT within `wait` seconds reports armed."""
        end, beat = time.monotonic() + wait, None
        while time.monotonic() < end:
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcSystem() == 1:
                beat = msg
        assert beat is not None, "the vehicle sent no HEARTBEAT"
        return bool(beat.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def _vehicle(port: int, duration: str = "60") -> subprocess.Popen:
    return acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", duration)


def _stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=30)


def _no_ring_left(pid: int) -> None:
    assert not list(Path("/dev/shm").glob(f"acv_ring_{pid}_*")), "a shared-memory ring was left in /dev/shm"


@pytest.mark.parametrize(("signum", "group"), [(signal.SIGINT, False), (signal.SIGTERM, False),
                                               (signal.SIGTERM, True), (signal.SIGHUP, True)],
                         ids=["sigint", "sigterm", "sigterm-group", "sighup-group"])
def test_a_stop_signal_leaves_the_craft_disarmed_and_the_log_finished(tmp_path, signum, group):
    port = free_port()
    vehicle = _vehicle(port)
    watcher = Watcher(port)
    log = tmp_path / "hil.mcap"
    hil = acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "60",
              "--out", str(log), start_new_session=True)
    wait_until_armed(hil)
    assert watcher.armed()  # flying, as the other ground station sees it
    if group:
        os.killpg(hil.pid, signum)  # the control process and its log writer at once
    else:
        hil.send_signal(signum)
    out, err = hil.communicate(timeout=30)
    try:
        assert hil.returncode == EXIT[signum], err
        assert "Traceback" not in err
        assert not watcher.armed()  # the vehicle itself says: disarmed
        assert "disarm confirmed (HEARTBEAT)" in out
        record = read_run(log)
        assert record.complete and record.result()["status"] in ("interrupted", "terminated", "hung_up")
        tx = mavlink_frames(record, "/mavlink/tx")
        overrides = [m for m in tx if m.get_type() == "RC_CHANNELS_OVERRIDE"]
        assert (overrides[-1].chan1_raw, overrides[-1].chan3_raw) == (0, 0)  # released
        assert any("neutral confirmed (SERVO_OUTPUT_RAW)" in m for m in log_messages(record))
        _no_ring_left(hil.pid)
        left = subprocess.run(["pgrep", "-g", str(hil.pid)], capture_output=True, text=True).stdout.split()
        assert not left, f"processes of the run were left: {left}"
    finally:
        _stop(vehicle)


@pytest.mark.parametrize("drop", [1, 1000], ids=["one-lost", "all-lost"])
def test_a_lost_disarm_is_sent_again_or_reported(tmp_path, drop):
    port, relay_port = free_port(), free_port()
    vehicle = _vehicle(port)
    relay = subprocess.Popen([sys.executable, str(HELPERS / "mavlink_proxy.py"), "udp", str(relay_port), str(port),
                              "--drop-disarms", str(drop)], stdout=subprocess.PIPE, text=True)
    assert relay.stdout.readline().strip() == "ready"
    watcher = Watcher(port)
    log = tmp_path / "lost.mcap"
    hil = acv("hil", "--connect", f"udpout:127.0.0.1:{relay_port}", "--autopilot", "ardupilot", "--duration", "3",
              "--out", str(log))
    out, err = hil.communicate(timeout=90)
    relay.terminate()
    relay_out, _ = relay.communicate(timeout=10)
    try:
        disarms = [m for m in mavlink_frames(read_run(log), "/mavlink/tx")
                   if m.get_type() == "COMMAND_LONG" and m.command == 400 and m.param1 == 0.0]
        if drop == 1:
            assert hil.returncode == 0, err
            assert "dropped 1" in relay_out and len(disarms) >= 2  # the lost one, and the one sent again
            assert "disarm confirmed (HEARTBEAT)" in out
            assert not watcher.armed()
        else:  # the vehicle never hears it: the run must say so, not end quietly
            assert hil.returncode == 10, err
            assert "THE CRAFT MAY STILL BE ARMED" in err
            assert watcher.armed()
            assert len(disarms) >= 5
    finally:
        _stop(vehicle)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["sigterm", "sighup"])
def test_sim_realtime_ends_on_a_group_signal_with_a_finished_log(tmp_path, signum):
    log = tmp_path / "rt.mcap"
    proc = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "30", "--out", str(log),
               start_new_session=True)
    wait_for_ticks(log)
    time.sleep(1.0)
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT[signum], err
    assert "Traceback" not in err
    record = read_run(log)
    assert record.complete and record.result()["status"] in ("terminated", "hung_up")
    assert 500 < record.ticks.size < 30_000
    _no_ring_left(proc.pid)


def test_servers_end_cleanly_on_sigterm(tmp_path):
    port = free_port()
    vehicle = _vehicle(port)
    time.sleep(2.0)
    os.kill(vehicle.pid, signal.SIGTERM)
    out, err = vehicle.communicate(timeout=30)
    assert vehicle.returncode == 0 and "received" in out and "Traceback" not in err, err
    physics_log = tmp_path / "physics.mcap"
    physics = acv("sitl-physics", "--listen", f"127.0.0.1:{free_port()}", "--out", str(physics_log),
                  start_new_session=True)
    time.sleep(2.0)
    os.killpg(physics.pid, signal.SIGHUP)
    out, err = physics.communicate(timeout=30)
    assert physics.returncode == 0 and "frames 0" in out and "Traceback" not in err, err
    assert read_run(physics_log).complete
    _no_ring_left(physics.pid)


def test_replay_streams_end_on_sigterm(tmp_path):
    log = tmp_path / "short.mcap"
    made = acv("sim", "--duration", "2", "--out", str(log))
    made.communicate(timeout=60)
    port = free_port(kind=1)  # TCP
    proc = acv("replay", str(log), "--foxglove", "--port", str(port), start_new_session=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if "serving on" in line or not line:
            break
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and "Traceback" not in err, err


def test_an_interrupted_mavlink_replay_disarms_what_it_armed(tmp_path):
    """The replayed frames arm `acv vehicle` and override its channels; SIGTERM before the log's own
    DISARM: the replay releases the channels and confirms the disarm by the vehicle's HEARTBEAT."""
    port = free_port()
    vehicle = _vehicle(port, "120")
    log = tmp_path / "flown.mcap"
    try:
        flown = acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "8",
                    "--out", str(log))
        flown.communicate(timeout=90)
        assert flown.returncode == 0
        watcher = Watcher(port)
        assert not watcher.armed()
        replay = acv("replay", str(log), "--mavlink", f"udpout:127.0.0.1:{port}", "--confirm-send",
                     start_new_session=True)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and not watcher.armed(wait=1.0):
            pass
        assert watcher.armed(), "the replayed ARM did not arm the vehicle"
        os.killpg(replay.pid, signal.SIGTERM)
        out, err = replay.communicate(timeout=30)
        assert replay.returncode == 143, err
        assert "Traceback" not in err
        assert "disarm confirmed (HEARTBEAT)" in out and "neutral released to the RC input" in out, out
        assert not watcher.armed()
    finally:
        _stop(vehicle)
