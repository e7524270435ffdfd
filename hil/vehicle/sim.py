"""`acv vehicle`: a MAVLink 2 vehicle backed by the hovercraft FMU, in wall-clock time, that
behaves as the autopilot it imitates does (hil.vehicle.flavours: ArduPilot Rover or PX4), so the
HIL bridge and any ground station (MAVProxy, MAVSDK, QGroundControl) can be tested against
something that behaves like a craft.

It answers the parameter protocol (hil.vehicle.params), mode changes by DO_SET_MODE and SET_MODE
with the autopilot's own mode numbers, arming, message intervals (refused above 0.8 x its loop
rate, as Rover does), RC_CHANNELS_OVERRIDE (only from the GCS id; 0 releases, 65535 leaves;
lapsing after RC_OVERRIDE_TIME), MANUAL_CONTROL, and on PX4 DO_SET_ACTUATOR and
SET_ACTUATOR_CONTROL_TARGET. Commands from any other system id are ignored and counted, as are
malformed frames; no value a frame carries (NaN, infinities, out of range) reaches the plant.
It reports as an EKF does: LOCAL_POSITION_NED from where the craft started, GLOBAL_POSITION_INT
from home at --lat/--lon, every sensor present and healthy."""

from __future__ import annotations

import contextlib
import functools
import math
import time
from dataclasses import dataclass, field

from controller_runtime.runtime import Executive, Task, WallClock
from controller_runtime.runtime.plants import open_plant
from controller_runtime.runtime.realtime import realtime_settings
from controller_runtime.scenario import Scenario
from hil.craft.calibration import ActuatorCalibration, calibration_of
from hil.craft.frames import spec_to_ned
from hil.mavlink.dialect import connect, mavlink, next_message
from hil.mavlink.failsafe import FAILSAFE
from hil.mavlink.signing import install_signing
from hil.vehicle.flavours import flavour
from hil.vehicle.params import ParameterTable
from hil.vehicle.telemetry import DEFAULT_INTERVALS, TelemetrySender

MAX_RATE_OF_LOOP = 0.8  # Rover grants message intervals up to 0.8 x SCHED_LOOP_RATE
FTP_NAK, FTP_UNKNOWN_COMMAND = 129, 7  # MAVLink FTP opcode and error code

# the failsafe actions acv vehicle takes (hil.mavlink.failsafe): Rover's Terminate (5), PX4's Terminate (5) and
# Disarm (6) disarm; Rover's RTL (1) and Hold (2), PX4's Hold (1) and Return (2) hold, the one it flies
DISARMING = frozenset({5.0, 6.0})
HOLDING = frozenset({1.0, 2.0})


@dataclass
class VehicleCounters:
    received: int = 0
    malformed: int = 0
    wrong_system: int = 0
    overrides: int = 0
    override_timeouts: int = 0
    refused: int = 0
    failsafe_disarms: int = 0
    commands: dict[int, int] = field(default_factory=dict)


class SimulatedVehicle:
    """The vehicle's state machine and telemetry, stepped by `step(now)` from a fixed-rate loop."""

    def __init__(self, url: str, scenario: Scenario, fmu_path, autopilot: str = "ardupilot",
                 calibration: ActuatorCalibration | None = None, system_id: int = 1, gcs_id: int = 255,
                 override_timeout: float = 3.0, origin: tuple[float, float] = (47.397742, 8.545594),
                 physics_rate: float = 100.0, signing_key: bytes | None = None) -> None:
        if autopilot not in ("ardupilot", "px4"):
            raise ValueError(f"autopilot must be ardupilot or px4, got {autopilot!r}")
        self.autopilot, self.flavour = autopilot, flavour(autopilot)
        self.scenario = scenario
        self.cal = calibration or calibration_of(scenario)
        self.gcs_id, self.system_id = gcs_id, system_id
        self.override_timeout = override_timeout
        self.rate = physics_rate
        self.dt = 1.0 / physics_rate
        self.conn = connect(url, source_system=system_id, source_component=1)
        if signing_key is not None:  # then unsigned or wrongly signed frames are refused
            install_signing(self.conn, signing_key)
        self.plant = open_plant(scenario, fmu_path, instance_name="vehicle")
        self.counters = VehicleCounters()
        self.armed = False
        self.custom_mode = self.flavour.boot_mode()
        self.steer_pwm, self.throttle_pwm = self.cal.steering.pwm_trim, self.cal.throttle.pwm_trim
        self.last_override = -math.inf  # when the last command arrived (any kind)
        self.last_manual_control = -math.inf
        self.last_gcs_heartbeat = -math.inf
        self.failsafe_active = False  # the loss now going on was acted on (hil.mavlink.failsafe)
        self.arming_rudder, self.rudder_since = 0, math.inf  # Rover's stick disarm (hil.bridge.preflight)
        self.failsafe = {p.name: p.safe for p in FAILSAFE[self.autopilot]}  # hil.mavlink.failsafe's names and values
        self.k = 0
        self.thrust = self.delta = 0.0
        self.telemetry = TelemetrySender(self, origin)
        self.params = self._parameters()

    # -- parameters -----------------------------------------------------------------------------
    def _parameters(self) -> ParameterTable:
        table = ParameterTable()
        steer, thr = self.cal.config.steering, self.cal.config.throttle

        def set_gcs(value: float) -> None:
            self.gcs_id = int(value)

        def set_timeout(value: float) -> None:
            self.override_timeout = value if value > 0 else math.inf

        if self.autopilot == "ardupilot":
            table.add("SYSID_THISMAV", self.system_id)
            table.add("MAV_GCS_SYSID", self.gcs_id, set_gcs, limits=(1, 255), integer=True)  # Rover's own ranges
            table.add("RC_OVERRIDE_TIME", self.override_timeout, set_timeout, limits=(-1, 120))
            table.add("SCHED_LOOP_RATE", self.rate)
            table.add("FRAME_CLASS", 2)
            for prefix, ch in (("RC", steer), ("RC", thr), ("SERVO", steer), ("SERVO", thr)):
                for key, value in (("MIN", ch.pwm_min), ("TRIM", ch.pwm_trim), ("MAX", ch.pwm_max)):
                    table.add(f"{prefix}{ch.channel}_{key}", value)
            table.add(f"RC{steer.channel}_DZ", 0)
            table.add(f"RC{thr.channel}_DZ", 0)
            table.add(f"SERVO{steer.channel}_FUNCTION", 26)
            table.add(f"SERVO{thr.channel}_FUNCTION", 70)
            table.add("MOT_SLEWRATE", 0)
            table.add("ARMING_RUDDER", 0, lambda v: setattr(self, "arming_rudder", int(v)), limits=(0, 2), integer=True)
        else:
            table.add("MAV_SYS_ID", self.system_id)
            table.add("COM_RC_LOSS_T", self.override_timeout, set_timeout, limits=(0, 35))  # PX4's range
        ranges = {"FS_GCS_ENABLE": (0, 2), "FS_ACTION": (0, 5), "FS_GCS_TIMEOUT": (2, 120), "FS_TIMEOUT": (0, 100),
                  "NAV_RCL_ACT": (0, 6), "NAV_DLL_ACT": (0, 6), "COM_DL_LOSS_T": (5, 300)}  # the autopilots' own
        for name, value in self.failsafe.items():
            if name in ranges:
                table.add(name, value, functools.partial(self.failsafe.__setitem__, name), limits=ranges[name],
                          integer=name.endswith(("_ENABLE", "_ACT", "_ACTION")))
        for name, value in self.scenario.plant.fmu_parameters().items():  # the plant, fixed at instantiation
            table.add(f"SIM_ACV_{name.upper()}", value)
        return table

    def text(self, severity: int, message: str) -> None:
        self.conn.mav.statustext_send(severity, message.encode()[:50])

    # -- commands in ------------------------------------------------------------------------
    def poll(self, now: float) -> None:
        """Read everything waiting on the link (each UDP datagram on its own). Like an autopilot
        on a shared link it streams to every peer that has sent it a datagram; only its ground
        station commands it (handle)."""
        while True:
            try:
                msg = next_message(self.conn)
            except (OSError, ValueError, IndexError, TypeError, AttributeError):  # bytes pymavlink cannot frame
                self.counters.malformed += 1
                continue
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
                self.counters.malformed += 1
                continue
            self.counters.received += 1
            self.handle(msg, now)

    def handle(self, msg, now: float) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcSystem() == self.gcs_id:
                self.last_gcs_heartbeat = now
            return
        if hasattr(msg, "target_system") and msg.target_system not in (0, self.system_id):
            return  # meant for another vehicle
        if msg.get_srcSystem() != self.gcs_id:  # only its ground station commands it
            self.counters.wrong_system += 1
            return
        if kind.startswith("PARAM_"):
            self.params.handle(self.conn.mav, msg, self.text)
        elif kind == "RC_CHANNELS_OVERRIDE":
            self._override(msg, now)
        elif kind == "MANUAL_CONTROL":
            self._manual(msg, now)
        elif kind == "COMMAND_LONG":
            self._command(msg, now)
        elif kind == "SET_MODE":  # PX4 unpacks SET_MODE's custom mode into DO_SET_MODE's main and sub mode
            main, sub = self.flavour.unpack_custom_mode(msg.custom_mode)
            self._set_mode(msg, float(msg.base_mode), main, sub, mavlink.MAVLINK_MSG_ID_SET_MODE)
        elif kind == "SET_ACTUATOR_CONTROL_TARGET" and self.autopilot == "px4" and msg.group_mlx == 0:
            self._actuators(msg.controls[2], msg.controls[3], now)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._ftp_refused(msg)

    def _ftp_refused(self, msg) -> None:
        """MAVLink FTP is not served: NAK UnknownCommand, so a ground station falls back to the
        parameter protocol at once instead of timing out."""
        request = bytes(msg.payload)
        seq = int.from_bytes(request[0:2], "little")
        reply = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([request[2], FTP_NAK, 1, request[3], 0, 0])
        reply += bytes(4) + bytes([FTP_UNKNOWN_COMMAND])
        self.conn.mav.file_transfer_protocol_send(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                  list(reply.ljust(251, b"\0")))

    def _override(self, msg, now: float) -> None:
        channels = [getattr(msg, f"chan{i}_raw") for i in range(1, 19)]
        for cal, attr in ((self.cal.steering, "steer_pwm"), (self.cal.throttle, "throttle_pwm")):
            value = channels[cal.channel - 1]
            ignore = (65535,) if cal.channel <= 8 else (0, 65535)
            release = 0 if cal.channel <= 8 else 65534
            if value == release:
                setattr(self, attr, cal.pwm_trim)
            elif value not in ignore:
                setattr(self, attr, value if cal.valid(value) else cal.pwm_trim)  # out of range: no command
        self.counters.overrides += 1
        self.last_override = now

    def _manual(self, msg, now: float) -> None:
        steer = msg.y / 1000.0
        throttle = msg.z / 500.0 - 1.0 if self.autopilot == "px4" else msg.z / 1000.0
        self._actuators(steer, throttle, now)
        self.last_manual_control = now

    def _actuators(self, steer: float, throttle: float, now: float) -> None:
        """Normalized steering and throttle; a non-finite value leaves its channel neutral."""
        self.steer_pwm = self.cal.steering.to_pwm(steer if math.isfinite(steer) else 0.0)
        self.throttle_pwm = self.cal.throttle.to_pwm(throttle if math.isfinite(throttle) else 0.0)
        self.counters.overrides += 1
        self.last_override = now

    def _ack(self, msg, command: int, result: int) -> None:
        self.conn.mav.command_ack_send(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _set_mode(self, msg, p1: float, p2: float, p3: float, command: int) -> None:
        mode, why = self.flavour.requested_mode(p1, p2, p3)
        if mode is None:
            self.counters.refused += 1
            self.text(mavlink.MAV_SEVERITY_WARNING, why)
            self.flavour.answer_refusal(lambda result: self._ack(msg, command, result))
            return
        self.custom_mode = mode
        self._ack(msg, command, mavlink.MAV_RESULT_ACCEPTED)

    def _command(self, msg, now: float) -> None:
        cmd = msg.command
        self.counters.commands[cmd] = self.counters.commands.get(cmd, 0) + 1
        ok = mavlink.MAV_RESULT_ACCEPTED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = msg.param1 == 1.0
            why = self.flavour.arming_refusal(self.custom_mode, now - self.last_manual_control) if arm else ""
            if why or msg.param1 not in (0.0, 1.0):
                self.text(mavlink.MAV_SEVERITY_CRITICAL, why or "Arm: bad param1")
                self._ack(msg, cmd, mavlink.MAV_RESULT_DENIED)
                return
            self.armed = arm
            self._ack(msg, cmd, ok)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            self._set_mode(msg, msg.param1, msg.param2, msg.param3, cmd)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(msg, cmd, self.telemetry.set_interval(msg.param1, msg.param2, now, MAX_RATE_OF_LOOP * self.rate))
        elif cmd == mavlink.MAV_CMD_DO_SET_ACTUATOR and self.autopilot == "px4":
            steer = msg.param1 if math.isfinite(msg.param1) else (self.cal.steering_norm(self.delta))
            throttle = msg.param2 if math.isfinite(msg.param2) else self.cal.thrust_to_norm(self.thrust)
            self._actuators(steer, throttle, now)
            self._ack(msg, cmd, ok)
        else:
            self._ack(msg, cmd, mavlink.MAV_RESULT_UNSUPPORTED)

    # -- the failsafe for a silent ground station (hil.mavlink.failsafe) ------------------------------
    def _failsafe_action(self, now: float) -> float | None:
        """The action due now (the autopilot's parameter value), or None."""
        fs, silent = self.failsafe, now - self.last_gcs_heartbeat
        if self.autopilot == "ardupilot":
            due = fs["FS_GCS_ENABLE"] and silent > fs["FS_GCS_TIMEOUT"] + fs["FS_TIMEOUT"]
            return fs["FS_ACTION"] if due else None
        if now - self.last_manual_control > self.override_timeout and self.last_manual_control > -math.inf:
            return fs["NAV_RCL_ACT"]
        return fs["NAV_DLL_ACT"] if silent > fs["COM_DL_LOSS_T"] else None

    def check_failsafe(self, now: float) -> None:
        """As the autopilots do: once each time the ground station goes silent (latched until it
        is heard again, Rover's failsafe.triggered), disarm (FS_ACTION 5, NAV_*_ACT 6) or hold
        (2, 1) if armed; a craft armed during a loss already acted on is left alone."""
        action = self._failsafe_action(now) if self.last_gcs_heartbeat > -math.inf else None
        if action is None or self.failsafe_active:
            self.failsafe_active = action is not None
            return
        self.failsafe_active = True
        if not self.armed:
            return
        if action in DISARMING:
            self.armed = False
            self.counters.failsafe_disarms += 1
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe: disarmed")
        elif action in HOLDING and self.custom_mode != self.flavour.hold_mode:
            self.custom_mode = self.flavour.hold_mode
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe: hold")

    def check_rudder_disarm(self, now: float) -> None:
        """Rover's ARMING_RUDDER 2: steering input below -8/9 of its travel for 3 s, then a disarm
        that the motor's being idle lets through (RC_Channels::rudder_arm_disarm_check)."""
        ch = self.cal.steering.table
        left = self.steer_pwm - ch.pwm_trim < -8 / 9 * (ch.pwm_trim - ch.pwm_min)
        if not (self.arming_rudder == 2 and self.armed and left):
            self.rudder_since = math.inf
        elif now - min(self.rudder_since, now) >= 3.0:
            self.rudder_since = math.inf
            if self.thrust == 0.0:
                self.armed = False
                self.text(mavlink.MAV_SEVERITY_INFO, "Throttle disarmed")
        else:
            self.rudder_since = min(self.rudder_since, now)

    # -- physics and telemetry ----------------------------------------------------------------
    def step(self, now: float) -> None:
        """One physics period: commands (with their timeout) into the FMU, advance, telemetry."""
        self.check_failsafe(now)
        self.check_rudder_disarm(now)
        if now - self.last_override > self.override_timeout and self.last_override > -math.inf:
            self.counters.override_timeouts += 1
            self.last_override = -math.inf
            self.steer_pwm, self.throttle_pwm = self.cal.steering.pwm_trim, self.cal.throttle.pwm_trim
        delta = self.cal.delta_max * self.cal.steering.to_norm(self.steer_pwm)
        thrust = self.cal.norm_to_thrust(self.flavour.throttle_norm(self.cal.throttle, self.throttle_pwm))
        if not self.flavour.manual(self.custom_mode):  # the hold: no thrust, steering centred
            thrust, delta = 0.0, 0.0
        self.thrust = thrust if self.armed else 0.0  # no thrust while disarmed
        self.delta = delta
        self.plant.set_inputs(self.thrust, self.delta)
        self.k += 1
        self.plant.advance_to(self.k * self.dt)
        self.telemetry.send_due(now)

    def state_ned(self):
        return spec_to_ned(*self.plant.read_outputs()[0:6])

    def close(self) -> None:
        self.plant.close()
        with contextlib.suppress(Exception):
            self.conn.close()


def run_vehicle(vehicle: SimulatedVehicle, duration: float | None = None, stop=lambda: False) -> VehicleCounters:
    """Wall-clock loop at the physics rate (sleep, then spin to the deadline), under the same
    real-time priority as a control loop (SCHED_FIFO where allowed), as a flight controller's
    main loop runs: a busy machine delays neither the physics nor the telemetry. It is not pinned:
    the kernel keeps it off the CPU of a pinned control loop (acv hil) when it can."""

    def cycle(k: int) -> None:
        now = time.monotonic()
        vehicle.poll(now)
        vehicle.step(now)
        if stop():
            executive.stop()

    cycles = round(duration / vehicle.dt) if duration else 1 << 62
    executive = Executive(vehicle.dt, [Task("vehicle", cycle, budget_us=vehicle.dt * 1e6)], WallClock())
    with contextlib.suppress(KeyboardInterrupt), realtime_settings(True, pin=False):
        executive.run(cycles)
    return vehicle.counters


__all__ = ["DEFAULT_INTERVALS", "SimulatedVehicle", "VehicleCounters", "run_vehicle"]
