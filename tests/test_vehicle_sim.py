"""`acv vehicle` seen from a plain pymavlink ground station (a MAVLink peer the project did not
write), over real UDP on loopback, the vehicle in its own process."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import threading
import time
from pathlib import Path

import pytest
from conftest import acv, counters, free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil


class Vehicle:
    def __init__(self, *extra: str) -> None:
        self.port = free_port()
        self.proc = acv("vehicle", "--listen", f"udpin:127.0.0.1:{self.port}", *extra)
        self.stopped = threading.Event()

    def gcs(self, sysid: int = 255):
        """A ground station: its HEARTBEAT at 2 Hz from a thread of its own, as a real one sends it
        (the vehicle's failsafe for a silent ground station, hil/mavlink/failsafe.py, is on)."""
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.port}", source_system=sysid, source_component=190)
        beat = lambda: conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,  # noqa: E731
                                               mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # the first datagram tells the vehicle where we are
            beat()
            if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None:
                threading.Thread(target=self._beat, args=(beat,), daemon=True).start()
                return conn
        raise AssertionError("no heartbeat from acv vehicle")

    def _beat(self, beat) -> None:
        while not self.stopped.wait(0.5):
            beat()

    def stop(self) -> dict[str, int]:
        self.stopped.set()
        self.proc.send_signal(signal.SIGINT)
        out, err = self.proc.communicate(timeout=20)
        assert self.proc.returncode == 0, err
        return counters(out.splitlines()[-1])


def latest(conn, kind: str, wait: float = 0.5):
    """The newest message of a kind after draining what is queued."""
    end = time.monotonic() + wait
    msg = None
    while time.monotonic() < end:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.05)
        msg = m or msg
    return msg


@pytest.fixture
def ardupilot():
    v = Vehicle("--override-timeout", "1.0")
    yield v
    if v.proc.poll() is None:
        v.proc.kill()


def test_ground_station_sees_heartbeat_attitude_position_and_arms_it(ardupilot):
    gcs = ardupilot.gcs()
    hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb.type == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 0  # MANUAL
    att = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=3)
    pos = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=3)
    glob = gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=3)
    assert att.yaw == pytest.approx(1.5707963, abs=1e-5)  # vehicle.toml starts heading east: NED yaw 90 deg
    assert (pos.x, pos.y) == (0.0, 0.0)  # as an EKF reports it: from its origin, where the craft started
    assert (glob.lat, glob.lon) == (473977420, 85455940)  # home, where the craft started
    gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    assert ack.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED and ack.target_system == 255
    hb = latest(gcs, "HEARTBEAT", 1.5)
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    ardupilot.stop()


def test_overrides_drive_the_craft_and_lapse_after_the_timeout(ardupilot):
    gcs = ardupilot.gcs()
    stranger = ardupilot.gcs(sysid=42)
    for _ in range(50):  # disarmed, and from a stranger: no thrust either way
        stranger.mav.rc_channels_override_send(1, 1, 1500, 65535, 1900, *[65535] * 5)
        gcs.mav.rc_channels_override_send(1, 1, 1500, 65535, 1900, *[65535] * 5)  # udpin answers the last sender
        time.sleep(0.01)
    pos = latest(gcs, "LOCAL_POSITION_NED")
    assert abs(pos.vy) < 1e-6 and abs(pos.vx) < 1e-6
    gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    seen: dict[str, object] = {}
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.5:  # keep the override alive while watching the telemetry
        gcs.mav.rc_channels_override_send(1, 1, 1500, 65535, 1900, *[65535] * 5)
        while (m := gcs.recv_match(blocking=False)) is not None:
            seen[m.get_type()] = m
        time.sleep(0.01)
    assert seen["LOCAL_POSITION_NED"].vy > 0.1  # heading east, throttle up: moving east
    assert seen["SERVO_OUTPUT_RAW"].servo3_raw == 1900
    time.sleep(1.5)  # no override for longer than RC_OVERRIDE_TIME = 1 s
    servo = latest(gcs, "SERVO_OUTPUT_RAW")
    assert servo.servo3_raw == 1500 and servo.servo1_raw == 1500
    stats = ardupilot.stop()
    assert stats["wrong_system_id"] >= 50 and stats["override_timeouts"] >= 1


def test_malformed_datagrams_are_ignored_and_counted(ardupilot):
    gcs = ardupilot.gcs()
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i in range(50):
        junk.sendto(bytes([0xFD, 9, 0, 0, i, 255, 190, 0, 0, 0]) + os.urandom(i % 7), ("127.0.0.1", ardupilot.port))
        junk.sendto(os.urandom(40), ("127.0.0.1", ardupilot.port))
    junk.close()
    time.sleep(0.5)
    assert latest(gcs, "HEARTBEAT", 1.5) is not None  # still alive
    stats = ardupilot.stop()
    assert stats["malformed"] > 0


def test_message_intervals_follow_set_message_interval(ardupilot):
    gcs = ardupilot.gcs()
    gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                              mavutil.mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000, 0, 0, 0, 0, 0)  # 50 Hz
    ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    latest(gcs, "ATTITUDE", 0.3)
    t0, n = time.monotonic(), 0
    while time.monotonic() - t0 < 1.0:
        if gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.1) is not None:
            n += 1
    assert 40 <= n <= 55
    ardupilot.stop()


def _acks(gcs, command: int, wait: float = 1.0) -> list[int]:
    """Every COMMAND_ACK result for `command` within `wait` seconds."""
    results, end = [], time.monotonic() + wait
    while time.monotonic() < end:
        m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if m is not None and m.command == command:
            results.append(m.result)
    return results


def test_px4_flavour_boots_in_loiter_and_speaks_px4s_modes():
    v = Vehicle("--autopilot", "px4")
    px4 = mavutil.px4_map
    try:
        gcs = v.gcs()
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        assert hb.custom_mode == px4["LOITER"][1] << 16 | px4["LOITER"][2] << 24  # AUTO.LOITER, as PX4 boots
        assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "LOITER"
        # a mode it does not fly: PX4's two answers, ACCEPTED from the receiver, then the commander's refusal
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, px4["POSCTL"][1], 0, 0, 0, 0, 0)
        assert _acks(gcs, mavutil.mavlink.MAV_CMD_DO_SET_MODE) == [mavutil.mavlink.MAV_RESULT_ACCEPTED,
                                                                  mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED]
        # MANUAL as PX4 reads DO_SET_MODE: param2 = main mode 1, param3 = sub mode 0
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 1, 0, 0, 0, 0, 0)
        assert _acks(gcs, mavutil.mavlink.MAV_CMD_DO_SET_MODE) == [mavutil.mavlink.MAV_RESULT_ACCEPTED]
        assert latest(gcs, "HEARTBEAT", 1.5).custom_mode == 1 << 16
        # arming in Manual is refused until MANUAL_CONTROL arrives, as PX4 refuses it
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert _acks(gcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == [mavutil.mavlink.MAV_RESULT_DENIED]
        gcs.mav.manual_control_send(1, 0, 0, 500, 0, 0)
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert _acks(gcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == [mavutil.mavlink.MAV_RESULT_ACCEPTED]
        for _ in range(100):
            gcs.mav.manual_control_send(1, 0, 0, 1000, 0, 0)  # z = 1000: full throttle on PX4's 0..1000
            time.sleep(0.01)
        pos = latest(gcs, "LOCAL_POSITION_NED")
        assert pos.vy > 0.1
        v.stop()
    finally:
        if v.proc.poll() is None:
            v.proc.kill()


def test_mavsdk_discovers_reads_and_arms_the_vehicle():
    """MAVSDK (its own C++ MAVLink stack, from PyPI) as the client."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    port = free_port()
    # as the vehicle's ground station: system 255, its MAV_GCS_SYSID (MAVSDK's own default is 245)
    client = mavsdk.Mavsdk(mavsdk.Configuration.create_manual(255, 190, True))
    client.add_any_connection(f"udpin://127.0.0.1:{port}")
    proc = acv("vehicle", "--listen", f"udpout:127.0.0.1:{port}", "--duration", "20")
    try:
        system = client.first_autopilot(15.0)
        assert system is not None and system.get_system_id() == 1
        telemetry = Telemetry(system)
        time.sleep(1.5)
        assert telemetry.attitude_euler().yaw_deg == pytest.approx(90.0, abs=1e-3)
        ned = telemetry.position_velocity_ned().position
        assert (ned.north_m, ned.east_m) == pytest.approx((0.0, 0.0), abs=1e-5)
        assert telemetry.position().latitude_deg == pytest.approx(47.397742, abs=1e-6)
        assert not telemetry.armed()
        Action(system).arm()
        deadline = time.monotonic() + 5
        while not telemetry.armed() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert telemetry.armed()
    finally:
        proc.kill()
        proc.communicate(timeout=20)


def _param(gcs, name: str, wait: float = 2.0):
    gcs.mav.param_request_read_send(1, 1, name.encode(), -1)
    end = time.monotonic() + wait
    while time.monotonic() < end:
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
        if m is not None and m.param_id == name:
            return m
    return None


def test_parameters_answer_the_parameter_protocol_and_take_effect(ardupilot):
    gcs = ardupilot.gcs()
    gcs.mav.param_request_list_send(1, 1)
    seen, end = {}, time.monotonic() + 3
    while time.monotonic() < end:
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if m is not None:
            seen[m.param_id] = m
    count = next(iter(seen.values())).param_count
    assert len(seen) == count and {m.param_index for m in seen.values()} == set(range(count))
    assert seen["MAV_GCS_SYSID"].param_value == 255 and seen["SERVO1_FUNCTION"].param_value == 26
    assert seen["SIM_ACV_M"].param_value == pytest.approx(0.585)
    gcs.mav.param_set_send(1, 1, b"SIM_ACV_M", 2.0, 9)  # the plant is fixed: refused, value unchanged
    assert _param(gcs, "SIM_ACV_M").param_value == pytest.approx(0.585)
    gcs.mav.param_set_send(1, 1, b"MAV_GCS_SYSID", 42, 9)  # settable, and it takes effect
    assert _param(gcs, "MAV_GCS_SYSID").param_value == 42
    gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert _acks(gcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []  # 255 is no longer its GCS
    stats = ardupilot.stop()
    assert stats["wrong_system_id"] >= 1


def test_modes_are_rovers_own_and_hold_gives_no_thrust(ardupilot):
    gcs, stranger = ardupilot.gcs(), ardupilot.gcs(sysid=42)
    stranger.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert _acks(stranger, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.5) == []  # a stranger is ignored
    assert not latest(gcs, "HEARTBEAT", 1.2).base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    for bad in (99, math.nan, math.inf, -1, 1e20):  # none of these is a Rover mode: refused, never a crash
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, bad, 0, 0, 0, 0, 0)
        assert _acks(gcs, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0.5) == [mavutil.mavlink.MAV_RESULT_DENIED]
    hold = {name: number for number, name in mavutil.mode_mapping_rover.items()}["HOLD"]
    gcs.mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, hold)
    assert latest(gcs, "HEARTBEAT", 1.5).custom_mode == 4  # HOLD by SET_MODE
    gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.5:  # full throttle asked, in HOLD: the craft stays put
        gcs.mav.rc_channels_override_send(1, 1, 1500, 65535, 2000, *[65535] * 5)
        time.sleep(0.02)
    pos = latest(gcs, "LOCAL_POSITION_NED")
    assert math.hypot(pos.vx, pos.vy) < 1e-6
    sys_status = latest(gcs, "SYS_STATUS", 1.2)
    needed = (mavutil.mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavutil.mavlink.MAV_SYS_STATUS_SENSOR_GPS
              | mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    assert sys_status.onboard_control_sensors_present & needed == needed
    assert sys_status.onboard_control_sensors_health & needed == needed
    ardupilot.stop()


def test_message_intervals_faster_than_rover_allows_are_refused(ardupilot):
    gcs = ardupilot.gcs()
    for interval_us, result in ((1e6 / 200, mavutil.mavlink.MAV_RESULT_DENIED),  # 100 Hz loop: 80 Hz at most
                                (math.nan, mavutil.mavlink.MAV_RESULT_DENIED),
                                (1e6 / 50, mavutil.mavlink.MAV_RESULT_ACCEPTED)):
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                  mavutil.mavlink.MAVLINK_MSG_ID_ATTITUDE, interval_us, 0, 0, 0, 0, 0)
        assert _acks(gcs, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0.5) == [result]
    ardupilot.stop()


class MavProxy:
    """MAVProxy (from PyPI, a ground station the project did not write) driven on its stdin."""

    def __init__(self, port: int, state_dir) -> None:
        import queue
        import shutil
        import subprocess
        import sys
        import threading

        exe = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
        if exe is None:
            pytest.skip("MAVProxy is not installed")
        self.proc = subprocess.Popen([sys.executable, exe, f"--master=udpout:127.0.0.1:{port}", "--source-system=255",
                                      f"--state-basedir={state_dir}"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=lambda: [self.lines.put(line) for line in self.proc.stdout], daemon=True).start()

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float = 20.0) -> str:
        import queue
        import re

        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if re.search(pattern, line):
                return line
        raise AssertionError(f"MAVProxy never printed {pattern!r}; it printed:\n{''.join(self.seen[-30:])}")

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.send("exit")
        try:
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()


def test_mavproxy_fetches_and_sets_parameters_changes_mode_and_arms(ardupilot, tmp_path):
    mp = MavProxy(ardupilot.port, tmp_path)
    try:
        mp.expect("online system 1")
        mp.expect(r"Received (\d+) parameters", timeout=40)  # its own parameter fetch, finished
        mp.send("param set RC_OVERRIDE_TIME 2")
        shown, end = None, time.monotonic() + 10
        while shown != 2.0 and time.monotonic() < end:  # MAVProxy shows its cache, updated by the vehicle's answer
            time.sleep(0.3)
            mp.send("param show RC_OVERRIDE_TIME")
            shown = float(mp.expect(r"RC_OVERRIDE_TIME\s+[\d.]+").split()[-1])
        assert shown == 2.0
        mp.send("mode HOLD")
        mp.expect("Mode HOLD")
        mp.send("arm throttle")
        mp.expect("ARMED")
        assert not any("fence breach" in line for line in mp.seen)
    finally:
        mp.close()
    ardupilot.stop()
