"""`acv vehicle` seen from a plain pymavlink ground station (a MAVLink peer the project did not
write), over real UDP on loopback, the vehicle in its own process."""

from __future__ import annotations

import os
import signal
import socket
import time

import pytest
from conftest import acv, counters, free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil


class Vehicle:
    def __init__(self, *extra: str) -> None:
        self.port = free_port()
        self.proc = acv("vehicle", "--listen", f"udpin:127.0.0.1:{self.port}", *extra)

    def gcs(self, sysid: int = 255):
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.port}", source_system=sysid, source_component=190)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # the first datagram tells the vehicle where we are
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None:
                return conn
        raise AssertionError("no heartbeat from acv vehicle")

    def stop(self) -> dict[str, int]:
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
    assert (pos.x, pos.y) == pytest.approx((-3.3, 0.0), abs=1e-5)  # north = y0, east = x0 of vehicle.toml
    assert glob.lat == pytest.approx(473977420 - 3.3 / 6378137 * 57.29578 * 1e7, abs=2)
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


def test_px4_flavour_takes_manual_control():
    v = Vehicle("--autopilot", "px4")
    try:
        gcs = v.gcs()
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4 and hb.custom_mode == 1 << 16  # MANUAL
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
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
    client = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    client.add_any_connection(f"udpin://127.0.0.1:{port}")
    proc = acv("vehicle", "--listen", f"udpout:127.0.0.1:{port}", "--duration", "20")
    try:
        system = client.first_autopilot(15.0)
        assert system is not None and system.get_system_id() == 1
        telemetry = Telemetry(system)
        time.sleep(1.5)
        assert telemetry.attitude_euler().yaw_deg == pytest.approx(90.0, abs=1e-3)
        ned = telemetry.position_velocity_ned().position
        assert (ned.north_m, ned.east_m) == pytest.approx((-3.3, 0.0), abs=1e-5)
        assert telemetry.position().latitude_deg == pytest.approx(47.397742 - 3.3 / 6378137 * 57.29578, abs=1e-6)
        assert not telemetry.armed()
        Action(system).arm()
        deadline = time.monotonic() + 5
        while not telemetry.armed() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert telemetry.armed()
    finally:
        proc.kill()
        proc.communicate(timeout=20)
