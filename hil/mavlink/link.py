"""One MAVLink link to a vehicle, as `acv hil` uses it: every frame both ways handed to the log
raw (any message id, known to pymavlink or not), what the vehicle reports kept up to date
(position, attitude, heartbeat, status, EKF, status texts), commands with their final
COMMAND_ACK, parameters read and set, message intervals asked for.

A refused or forged frame never ends the process: unknown ids are logged and skipped, bytes that
are no frame are counted, frames from another system are counted and ignored."""

from __future__ import annotations

import contextlib
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from controller_runtime.log import mavlink_frames
from hil.mavlink.dialect import connect, mavlink, next_message
from hil.mavlink.signing import install_signing

ACK_SETTLE_S = 0.4  # PX4 answers a refused mode ACCEPTED first and the real result right after
# PX4 sends and takes integer parameters bytewise: the int32's bytes in PARAM_VALUE's float field
# (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot casts them to float
INT_PARAM_TYPES = {mavlink.MAV_PARAM_TYPE_UINT8: "<B3x", mavlink.MAV_PARAM_TYPE_INT8: "<b3x",
                   mavlink.MAV_PARAM_TYPE_UINT16: "<H2x", mavlink.MAV_PARAM_TYPE_INT16: "<h2x",
                   mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT32: "<i"}


@dataclass
class Telemetry:
    """What the vehicle said last, with monotonic receive times."""

    position: tuple[float, float, float, float] | None = None  # north, east, vn, ve
    position_time: float = -math.inf
    attitude: tuple[float, float] | None = None  # yaw, yawspeed
    attitude_time: float = -math.inf
    custom_mode: int | None = None
    base_mode: int = 0
    system_status: int = 0
    heartbeat_time: float = -math.inf
    sensors: tuple[int, int, int] | None = None  # SYS_STATUS present, enabled, health
    ekf_flags: int | None = None
    servo: tuple[int, ...] | None = None  # SERVO_OUTPUT_RAW's outputs 1..16 [us]
    servo_time: float = -math.inf
    last_text: str = ""  # the vehicle's last STATUSTEXT (its own reason for refusing, usually)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def count(self, kind: str) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1


DROPPED_KINDS = ("bad_data", "unknown_ids", "other_systems", "implausible")  # counted, not used


def _within(values, limit: float) -> bool:
    return all(abs(v) <= limit for v in values)  # False for NaN too


class VehicleLink:
    def __init__(self, url: str, sysid: int = 255, compid: int = 190, signing_key: bytes | None = None,
                 dry_run: bool = False, on_frame: Callable[[str, bytes], None] | None = None,
                 on_text: Callable[[int, str], None] | None = None) -> None:
        self.url, self.dry_run = url, dry_run
        self.on_frame = on_frame or (lambda topic, data: None)
        self.on_text = on_text or (lambda severity, text: None)
        self.conn = connect(url, sysid, compid)
        # a TCP peer that goes away (SITL killed) is a lost link, not something to retry and print about
        # on every read: pymavlink's handlers are replaced by one that says so, once
        for hook in ("handle_eof", "handle_disconnect", "reconnect"):
            if hasattr(self.conn, hook):
                setattr(self.conn, hook, self._peer_gone)
        if signing_key is not None:
            install_signing(self.conn, signing_key)
        if dry_run:  # nothing leaves this process: every send becomes a no-op
            self.conn.mav.send = lambda *a, **k: None
        else:
            self.conn.mav.set_send_callback(lambda msg: self.on_frame(mavlink_frames.TX_TOPIC, bytes(msg.get_msgbuf())))
        self.mav = self.conn.mav
        self.target_system = 0
        self.target_component = 1
        self.autopilot = mavlink.MAV_AUTOPILOT_INVALID  # from the vehicle's first HEARTBEAT
        self.param_types: dict[str, int] = {}  # MAV_PARAM_TYPE of each parameter read
        self.tel = Telemetry()
        self.lost = False  # the transport failed (e.g. TCP closed by SITL)
        self.keep_alive: Callable[[], None] = lambda: None  # run while waiting (our heartbeat, PX4's stream)
        self.ack_settle = ACK_SETTLE_S  # how long to wait for a second COMMAND_ACK (PX4 sends two)
        self._last_beat = -math.inf
        # a state beyond these (NaN, 3e38 m, a 1e6 m jump) is no state of this craft: dropped, counted
        self.max_position = self.max_speed = self.max_yaw_rate = math.inf

    def _peer_gone(self) -> None:
        self.lost = True

    # -- receiving ---------------------------------------------------------------------------
    def receive(self) -> list:
        """Every message waiting on the link (handled, logged), without blocking."""
        msgs = []
        while not self.lost:
            try:
                msg = next_message(self.conn)
            except (OSError, ValueError, IndexError, TypeError, AttributeError):  # transport gone, or bad bytes
                self.tel.count("bad_data")
                break
            if msg is None:
                break
            if self._handle(msg):
                msgs.append(msg)
        return msgs

    def _handle(self, msg) -> bool:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.tel.count("bad_data")
            return False
        self.on_frame(mavlink_frames.RX_TOPIC, bytes(msg.get_msgbuf()))
        if kind.startswith("UNKNOWN_"):
            self.tel.count("unknown_ids")
            return False
        if self.target_system and msg.get_srcSystem() != self.target_system:
            self.tel.count("other_systems")
            return False
        self.tel.count(kind)
        now, t = time.monotonic(), self.tel
        if kind == "LOCAL_POSITION_NED":
            values = (msg.x, msg.y, msg.vx, msg.vy)
            if _within(values[:2], self.max_position) and _within(values[2:], self.max_speed):
                t.position, t.position_time = values, now
            else:
                t.count("implausible")
        elif kind == "ATTITUDE":
            if _within((msg.yaw,), 2 * math.pi) and _within((msg.yawspeed,), self.max_yaw_rate):
                t.attitude, t.attitude_time = (msg.yaw, msg.yawspeed), now
            else:
                t.count("implausible")
        elif kind == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS and msg.get_srcComponent() == \
                self.target_component:
            t.custom_mode, t.base_mode, t.system_status, t.heartbeat_time = (msg.custom_mode, msg.base_mode,
                                                                             msg.system_status, now)
        elif kind == "SYS_STATUS":
            t.sensors = (msg.onboard_control_sensors_present, msg.onboard_control_sensors_enabled,
                         msg.onboard_control_sensors_health)
        elif kind == "EKF_STATUS_REPORT":
            t.ekf_flags = msg.flags
        elif kind == "SERVO_OUTPUT_RAW" and msg.port == 0:
            t.servo = tuple(getattr(msg, f"servo{i}_raw") for i in range(1, 17))
            t.servo_time = now
        elif kind == "STATUSTEXT":
            t.last_text = msg.text.strip()
            self.on_text(msg.severity, msg.text)
        return True

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)
        self._last_beat = time.monotonic()

    def wait_step(self) -> None:
        """One turn of any wait loop, ours or a ground station's: our heartbeat at 1 Hz, the keep-alive,
        a short sleep."""
        if time.monotonic() - self._last_beat >= 1.0:
            self.heartbeat()
        self.keep_alive()
        time.sleep(0.005)

    def wait_for_vehicle(self, timeout: float) -> None:
        """Heartbeats out at 1 Hz until a vehicle's heartbeat comes; it becomes the target."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if time.monotonic() - self._last_beat >= 1.0:
                self.heartbeat()
            for msg in self.receive():
                if msg.get_type() == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != \
                        mavlink.MAV_AUTOPILOT_INVALID:
                    self.target_system, self.target_component = msg.get_srcSystem(), msg.get_srcComponent()
                    self.autopilot = msg.autopilot
                    t = self.tel
                    t.custom_mode, t.base_mode, t.system_status = msg.custom_mode, msg.base_mode, msg.system_status
                    t.heartbeat_time = time.monotonic()
                    return
            time.sleep(0.01)
        raise TimeoutError(f"no vehicle heartbeat on {self.url} within {timeout:g} s")

    def pump(self, seconds: float, until: Callable[[], bool] = lambda: False) -> bool:
        """Receive (our heartbeat and keep-alive going) for up to `seconds`; True once `until()` holds."""
        deadline = time.monotonic() + seconds
        while True:
            self.receive()
            if until():
                return True
            if time.monotonic() >= deadline:
                return False
            self.wait_step()

    # -- commands and parameters -------------------------------------------------------------
    def send_command(self, command: int, *params: float) -> None:
        """COMMAND_LONG, not waiting for its answer."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.mav.command_long_send(self.target_system, self.target_component, command, 0, *p)

    def command(self, command: int, *params: float, timeout: float = 3.0) -> int | None:
        """COMMAND_LONG; the result of the last COMMAND_ACK for it (None: no answer)."""
        self.send_command(command, *params)
        deadline = time.monotonic() + timeout
        result = None
        while time.monotonic() < deadline:
            for msg in self.receive():
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    result = msg.result
                    if result != mavlink.MAV_RESULT_IN_PROGRESS:
                        deadline = min(deadline, time.monotonic() + self.ack_settle)
            self.wait_step()
        return result

    def read_param(self, name: str, timeout: float = 1.0, tries: int = 3) -> float | None:
        """A parameter's value (None if the vehicle has no such parameter or does not answer)."""
        for _ in range(tries):
            self.mav.param_request_read_send(self.target_system, self.target_component, name.encode(), -1)
            value = self._param_value(name, timeout)
            if value is not None:
                return value
        return None

    def set_param(self, name: str, value: float, timeout: float = 2.0, tries: int = 3) -> float | None:
        """PARAM_SET, in the parameter's own type (PX4: read first, integers sent bytewise); the
        value the vehicle reports back (None: no answer after `tries`, each sent again when a
        lossy link lost it or its PARAM_VALUE)."""
        if self._bytewise() and name not in self.param_types:
            self.read_param(name)
        kind = self.param_types.get(name, mavlink.MAV_PARAM_TYPE_REAL32)
        wire = float(value)
        if self._bytewise() and kind in INT_PARAM_TYPES:
            wire = struct.unpack("<f", struct.pack(INT_PARAM_TYPES[kind], int(value)))[0]
        for _ in range(tries):
            self.mav.param_set_send(self.target_system, self.target_component, name.encode(), wire, kind)
            got = self._param_value(name, timeout / tries)
            if got is not None:
                return got
        return None

    def _bytewise(self) -> bool:
        return self.autopilot == mavlink.MAV_AUTOPILOT_PX4

    def _param_value(self, name: str, timeout: float) -> float | None:
        """The value of the next PARAM_VALUE for `name` within `timeout` (None: none came)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in self.receive():
                if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                    self.param_types[name] = msg.param_type
                    if self._bytewise() and msg.param_type in INT_PARAM_TYPES:
                        return float(struct.unpack(INT_PARAM_TYPES[msg.param_type],
                                                   struct.pack("<f", msg.param_value))[0])
                    return float(msg.param_value)
            self.wait_step()
        return None

    def request_interval(self, msg_id: int, hz: float) -> int | None:
        return self.set_interval(msg_id, 1e6 / hz)

    def set_interval(self, msg_id: int, interval_us: float, tries: int = 5, timeout: float = 1.0) -> int | None:
        """MAV_CMD_SET_MESSAGE_INTERVAL (-1: off), sent again while no COMMAND_ACK comes: on a lossy
        link (a radio, `acv sitl --emulate-link`) a command or its ACK is lost now and then, and
        asking twice for the same interval does no harm. The ACK's result, or None."""
        for _ in range(tries):
            result = self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us, timeout=timeout)
            if result is not None:
                return result
        return None

    def close(self) -> None:
        with contextlib.suppress(Exception):  # pymavlink's TCP link has no port left once the peer is gone
            self.conn.close()
