"""`acv vehicle`: a MAVLink 2 vehicle backed by the hovercraft FMU, in wall-clock time, speaking
the way the autopilot it imitates does, so the HIL bridge (and any ground station) can be tested
against something that behaves like a craft.

ArduPilot Rover (boat frame): HEARTBEAT as MAV_TYPE_SURFACE_BOAT / ARDUPILOTMEGA with the armed
flag and custom mode; RC_CHANNELS_OVERRIDE honoured only from the GCS system id, 0 releases a
channel, 65535 leaves it, and overrides lapse after RC_OVERRIDE_TIME; MANUAL_CONTROL (y steering,
z throttle, -1000..1000). PX4: MANUAL_CONTROL (z 0..1000 is throttle -1..1) and
MAV_CMD_DO_SET_ACTUATOR. Both: arm/disarm, mode changes and message intervals by COMMAND_LONG,
answered with COMMAND_ACK; no thrust while disarmed. Malformed datagrams and frames from another
system id are ignored and counted.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field

from controller_runtime.runtime import Executive, PlantFMU, Task, WallClock
from controller_runtime.scenario import Scenario
from hil.calibration import ActuatorCalibration, calibration_of
from hil.frames import spec_to_ned
from hil.mavlink import ARDUPILOT_MODES, connect, mavlink, px4_custom_mode

EARTH_RADIUS = 6_378_137.0
# message id -> default interval [s]
DEFAULT_INTERVALS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.1,
}


@dataclass
class VehicleCounters:
    received: int = 0
    malformed: int = 0
    wrong_system: int = 0
    overrides: int = 0
    override_timeouts: int = 0
    commands: dict[int, int] = field(default_factory=dict)


class SimulatedVehicle:
    """The vehicle's state machine and telemetry, stepped by `step(now)` from a fixed-rate loop."""

    def __init__(self, url: str, scenario: Scenario, fmu_path, autopilot: str = "ardupilot",
                 calibration: ActuatorCalibration | None = None, system_id: int = 1, gcs_id: int = 255,
                 override_timeout: float = 3.0, origin: tuple[float, float] = (47.397742, 8.545594),
                 physics_rate: float = 100.0, signing_key: bytes | None = None) -> None:
        if autopilot not in ("ardupilot", "px4"):
            raise ValueError(f"autopilot must be ardupilot or px4, got {autopilot!r}")
        self.autopilot = autopilot
        self.scenario = scenario
        self.cal = calibration or calibration_of(scenario)
        self.gcs_id = gcs_id
        self.override_timeout = override_timeout
        self.origin = origin
        self.dt = 1.0 / physics_rate
        self.conn = connect(url, source_system=system_id, source_component=1)
        if signing_key is not None:  # then unsigned or wrongly signed frames are refused by pymavlink
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.system_id = system_id
        self.plant = PlantFMU(fmu_path, scenario.plant_parameters(), instance_name="vehicle")
        self.counters = VehicleCounters()
        self.armed = False
        self.custom_mode = ARDUPILOT_MODES["MANUAL"] if autopilot == "ardupilot" else px4_custom_mode("MANUAL")
        self.steer_pwm = self.cal.steering.pwm_trim
        self.throttle_pwm = self.cal.throttle.pwm_trim
        self.last_override = -math.inf  # when the last command arrived (any kind)
        self.intervals = dict(DEFAULT_INTERVALS)
        self.next_send = dict.fromkeys(self.intervals, 0.0)
        self.t0 = time.monotonic()
        self.k = 0
        self.thrust = self.delta = 0.0

    # -- commands in ------------------------------------------------------------------------
    def poll(self, now: float) -> None:
        """Read everything waiting on the link."""
        while True:
            try:
                msg = self.conn.recv_msg()
            except (OSError, ValueError):  # a datagram pymavlink cannot even frame
                self.counters.malformed += 1
                continue
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.counters.malformed += 1
                continue
            self.counters.received += 1
            self.handle(msg, now)

    def handle(self, msg, now: float) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            return
        targeted = hasattr(msg, "target_system")
        if targeted and msg.target_system not in (0, self.system_id):
            return  # meant for another vehicle
        if kind == "RC_CHANNELS_OVERRIDE":
            if msg.get_srcSystem() != self.gcs_id:  # ArduPilot honours SYSID_MYGCS alone
                self.counters.wrong_system += 1
                return
            self._override(msg, now)
        elif kind == "MANUAL_CONTROL":
            if msg.get_srcSystem() != self.gcs_id:
                self.counters.wrong_system += 1
                return
            self._manual(msg, now)
        elif kind == "COMMAND_LONG":
            self._command(msg, now)
        elif kind == "SET_ACTUATOR_CONTROL_TARGET" and self.autopilot == "px4" and msg.group_mlx == 0:
            if msg.get_srcSystem() != self.gcs_id:
                self.counters.wrong_system += 1
                return
            steer, throttle = (max(-1.0, min(1.0, c)) for c in (msg.controls[2], msg.controls[3]))
            self.steer_pwm = self.cal.steering.to_pwm(steer)
            self.throttle_pwm = self.cal.throttle.to_pwm(throttle)
            self.counters.overrides += 1
            self.last_override = now

    def _override(self, msg, now: float) -> None:
        channels = [getattr(msg, f"chan{i}_raw") for i in range(1, 19)]
        for cal, attr in ((self.cal.steering, "steer_pwm"), (self.cal.throttle, "throttle_pwm")):
            value = channels[cal.channel - 1]
            ignore = (65535,) if cal.channel <= 8 else (0, 65535)
            release = 0 if cal.channel <= 8 else 65534
            if value == release:
                setattr(self, attr, cal.pwm_trim)
            elif value not in ignore:
                setattr(self, attr, value)
        self.counters.overrides += 1
        self.last_override = now

    def _manual(self, msg, now: float) -> None:
        steer = max(-1.0, min(1.0, msg.y / 1000.0))
        throttle = msg.z / 500.0 - 1.0 if self.autopilot == "px4" else msg.z / 1000.0
        throttle = max(-1.0, min(1.0, throttle))
        self.steer_pwm = self.cal.steering.to_pwm(steer)
        self.throttle_pwm = self.cal.throttle.to_pwm(throttle)
        self.counters.overrides += 1
        self.last_override = now

    def _ack(self, msg, result: int) -> None:
        self.conn.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _command(self, msg, now: float) -> None:
        cmd = msg.command
        self.counters.commands[cmd] = self.counters.commands.get(cmd, 0) + 1
        accepted, unsupported = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_UNSUPPORTED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 >= 0.5
            self._ack(msg, accepted)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            self.custom_mode = int(msg.param2)
            self._ack(msg, accepted)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(msg.param1), msg.param2
            if msg_id not in DEFAULT_INTERVALS:
                self._ack(msg, mavlink.MAV_RESULT_DENIED)
                return
            if interval_us < 0:
                self.intervals[msg_id] = math.inf
            elif interval_us == 0:
                self.intervals[msg_id] = DEFAULT_INTERVALS[msg_id]
            else:
                self.intervals[msg_id] = interval_us * 1e-6
            self.next_send[msg_id] = now
            self._ack(msg, accepted)
        elif cmd == mavlink.MAV_CMD_DO_SET_ACTUATOR and self.autopilot == "px4":
            if not math.isnan(msg.param1):
                self.steer_pwm = self.cal.steering.to_pwm(max(-1.0, min(1.0, msg.param1)))
            if not math.isnan(msg.param2):
                self.throttle_pwm = self.cal.throttle.to_pwm(max(-1.0, min(1.0, msg.param2)))
            self.last_override = now
            self._ack(msg, accepted)
        else:
            self._ack(msg, unsupported)

    # -- physics and telemetry ----------------------------------------------------------------
    def step(self, now: float) -> None:
        """One physics period: commands (with their timeout) into the FMU, advance, telemetry."""
        if now - self.last_override > self.override_timeout and self.last_override > -math.inf:
            self.counters.override_timeouts += 1
            self.last_override = -math.inf
            self.steer_pwm, self.throttle_pwm = self.cal.steering.pwm_trim, self.cal.throttle.pwm_trim
        thrust, delta = self.cal.pwm_to_command(self.steer_pwm, self.throttle_pwm)
        self.thrust = thrust if self.armed else 0.0  # no thrust while disarmed
        self.delta = delta
        self.plant.set_inputs(self.thrust, self.delta)
        self.k += 1
        self.plant.advance_to(self.k * self.dt)
        self.send_telemetry(now)

    def send_telemetry(self, now: float) -> None:
        for msg_id, interval in self.intervals.items():
            due = self.next_send[msg_id]
            if now >= due:
                # keep the phase, so the rate is what was asked; start afresh after a long gap
                self.next_send[msg_id] = due + interval if now - due < interval else now + interval
                self._send(msg_id)

    def _send(self, msg_id: int) -> None:
        mav = self.conn.mav
        out = self.plant.read_outputs()
        boot_ms = int(self.k * self.dt * 1000) & 0xFFFFFFFF
        ned = spec_to_ned(*out[0:6])
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if self.armed:
                base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            ap = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self.autopilot == "ardupilot" else mavlink.MAV_AUTOPILOT_PX4
            state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
            mav.heartbeat_send(mavlink.MAV_TYPE_SURFACE_BOAT, ap, base, self.custom_mode, state)
        elif msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            mav.sys_status_send(0, 0, 0, 100, 12600, -1, -1, 0, 0, 0, 0, 0, 0)
        elif msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            mav.attitude_send(boot_ms, 0.0, 0.0, ned.yaw, 0.0, 0.0, ned.yawspeed)
        elif msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            mav.local_position_ned_send(boot_ms, ned.north, ned.east, 0.0, ned.vn, ned.ve, 0.0)
        elif msg_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat0, lon0 = self.origin
            lat = lat0 + math.degrees(ned.north / EARTH_RADIUS)
            lon = lon0 + math.degrees(ned.east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
            hdg = round(math.degrees(ned.yaw) % 360 * 100) % 36000
            mav.global_position_int_send(boot_ms, round(lat * 1e7), round(lon * 1e7), 0, 0, round(ned.vn * 100),
                                         round(ned.ve * 100), 0, hdg)
        elif msg_id == mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            servo = [0] * 16
            servo[self.cal.steering.channel - 1] = self.steer_pwm
            servo[self.cal.throttle.channel - 1] = self.throttle_pwm if self.armed else self.cal.throttle.pwm_trim
            mav.servo_output_raw_send(int(self.k * self.dt * 1e6) & 0xFFFFFFFF, 0, *servo)

    def close(self) -> None:
        self.plant.close()
        self.conn.close()


def run_vehicle(vehicle: SimulatedVehicle, duration: float | None = None, stop=lambda: False) -> VehicleCounters:
    """Wall-clock loop at the physics rate (sleep, then spin to the deadline)."""
    def cycle(k: int) -> None:
        now = time.monotonic()
        vehicle.poll(now)
        vehicle.step(now)
        if stop():
            executive.stop()

    cycles = round(duration / vehicle.dt) if duration else 1 << 62
    executive = Executive(vehicle.dt, [Task("vehicle", cycle, budget_us=vehicle.dt * 1e6)], WallClock())
    with contextlib.suppress(KeyboardInterrupt):
        executive.run(cycles)
    return vehicle.counters
