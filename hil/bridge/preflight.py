"""What `acv hil` does before the loop starts, as a person next to the craft would: ask for
telemetry fast enough and take what the autopilot grants (refusing to fly when it is too slow),
read the parameters that decide whether our commands will be obeyed and say where they
contradict the bridge, wait until the vehicle is ready (booted, EKF with a position, prearm
checks passing) with the autopilot's own reasons shown, then enter MANUAL and arm, each
confirmed by the vehicle's ACK and by its HEARTBEAT."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from controller_runtime.errors import UserError
from hil.mavlink.dialect import ARDUPILOT_MODES, PX4_MODES, mavlink
from hil.mavlink.failsafe import FAILSAFE, FailsafeMissing, describe, refusal
from hil.mavlink.link import VehicleLink
from hil.mavlink.link_budget import KEEP, STATUS_HZ

EKF_NEEDED = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_ABS)
EKF_BAD = mavlink.EKF_CONST_POS_MODE | mavlink.EKF_UNINITIALIZED
TELEMETRY = (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE)
RATE_WINDOW_S = 1.0
COMMAND_TRIES = 3  # a mode change or arming is resent when no COMMAND_ACK came (a datagram lost)
COMMAND_TIMEOUT_S = 2.0
CONFIRM_S = 3.0  # for the HEARTBEAT to show what was acknowledged
SERVO_TELEMETRY_HZ = 10.0  # SERVO_OUTPUT_RAW, by which the shut-down confirms neutral (hil.bridge.safe_stop)
STEERING_FUNCTIONS = {26: "GroundSteering"}
THROTTLE_FUNCTIONS = {70: "Throttle", 73: "ThrottleLeft", 74: "ThrottleRight"}
# ARMING_RUDDER's "arm and disarm": RC_Channels::rudder_arm_disarm_check disarms after 3 s of the arming
# (steering) channel's input below -4000 of 4500, which AP_Arming_Rover::disarm takes while the motors are idle
RUDDER_ARM_DISARM = 2
PX4_MOTOR1, PX4_MOTORS = 101, 12  # PX4's output functions Motor 1..12 (PWM_MAIN_FUNCn)


class Refused(UserError):
    """The vehicle refused, or would not obey: the run does not start (exit 5)."""


class Preflight:
    def __init__(self, link: VehicleLink, autopilot: str, say: Callable[[str], None]) -> None:
        self.link, self.autopilot, self.say = link, autopilot, say
        self.params: dict[str, float | None] = {}

    # -- telemetry ---------------------------------------------------------------------------
    def quiet_other_streams(self, listen_s: float = 1.5) -> list[str]:
        """On a link with a budget (hil.mavlink.link_budget): every message the vehicle streams that the
        bridge does not use is switched off on this link (SET_MESSAGE_INTERVAL -1). Returns their
        names."""
        self.link.pump(listen_s)
        off = []
        for kind in sorted(self.link.tel.counts):
            cls = getattr(mavlink, f"MAVLink_{kind.lower()}_message", None)
            if cls is None or kind in KEEP:
                continue
            if self.link.set_interval(cls.id, -1) == mavlink.MAV_RESULT_ACCEPTED:
                off.append(kind)
        return off

    def request_telemetry(self, rate: float, servo_hz: float = 0.0) -> float:
        """Ask for LOCAL_POSITION_NED and ATTITUDE at `rate` Hz; when refused, at the fastest the
        autopilot allows. Returns the rate granted. SERVO_OUTPUT_RAW at `servo_hz` (default
        SERVO_TELEMETRY_HZ); on a budgeted link SYS_STATUS and EKF_STATUS_REPORT at 1 Hz too."""
        granted = rate
        for msg_id in TELEMETRY:
            result = self.link.request_interval(msg_id, rate)
            if result is None:
                raise Refused("the vehicle does not answer commands (no COMMAND_ACK to SET_MESSAGE_INTERVAL): "
                              "is the link signed (--signing-key), or is --sysid not its ground station?")
            if result != mavlink.MAV_RESULT_ACCEPTED:
                granted = min(granted, self._fallback(msg_id, rate, result))
        servo = servo_hz or SERVO_TELEMETRY_HZ
        self.link.request_interval(mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, servo)  # best effort
        if servo_hz:
            for msg_id in (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT):
                self.link.request_interval(msg_id, STATUS_HZ)
        self.granted = (rate, granted)
        return granted

    def check_telemetry(self, min_rate: float) -> float:
        """The rate position and attitude arrive at (measured once the vehicle is ready); Refused
        below `min_rate`."""
        rate, granted = getattr(self, "granted", (0.0, 0.0))
        got = self.measure_rate()
        note = "" if granted == rate else f" (asked {rate:g} Hz, refused; the autopilot allows {granted:g} Hz)"
        self.say(f"telemetry: LOCAL_POSITION_NED and ATTITUDE at {got:.1f} Hz{note}")
        if got < min_rate:
            raise Refused(f"telemetry comes at {got:.1f} Hz, below --min-telemetry-rate {min_rate:g} Hz"
                          + (" (raise SCHED_LOOP_RATE: ArduPilot grants intervals up to 0.8 x its loop rate)"
                             if self.autopilot == "ardupilot" else ""))
        return got

    def _fallback(self, msg_id: int, rate: float, result: int | None) -> float:
        """The fastest rate the autopilot grants below `rate` (0 if none)."""
        if self.autopilot == "ardupilot":
            loop = self.param("SCHED_LOOP_RATE")
            candidates = [math.floor(0.8 * loop)] if loop else []
        else:
            candidates = []
        candidates += [rate / 2, rate / 4, rate / 8]
        for hz in candidates:
            if 0 < hz < rate and self.link.request_interval(msg_id, hz) == mavlink.MAV_RESULT_ACCEPTED:
                return float(hz)
        return 0.0

    def measure_rate(self, window: float = RATE_WINDOW_S) -> float:
        counts = self.link.tel.counts
        before = [counts.get(k, 0) for k in ("LOCAL_POSITION_NED", "ATTITUDE")]
        self.link.pump(window)
        return min((counts.get(k, 0) - b) / window for k, b in zip(("LOCAL_POSITION_NED", "ATTITUDE"), before,
                                                                  strict=True))

    # -- parameters --------------------------------------------------------------------------
    def param(self, name: str) -> float | None:
        if name not in self.params:
            self.params[name] = self.link.read_param(name)
        return self.params[name]

    def check_parameters(self, sysid: int, steering: int, throttle: int, rate: float, uses_overrides: bool,
                         telemetry_timeout: float) -> list[str]:
        """ArduPilot's parameters against the bridge's configuration: Refused where our commands
        would be ignored; the list of warnings otherwise (printed and logged by the caller)."""
        if self.autopilot != "ardupilot":
            return self._px4_warnings()
        warnings = []
        gcs = self.param("MAV_GCS_SYSID")
        gcs = gcs if gcs is not None else self.param("SYSID_MYGCS")
        if gcs is None:
            return ["the vehicle answers no parameter request (MAV_GCS_SYSID, SYSID_MYGCS): its parameters are not "
                    "checked"]
        if uses_overrides and gcs is not None and int(gcs) != sysid:
            raise Refused(f"the vehicle takes overrides only from MAV_GCS_SYSID {int(gcs)}, and acv hil sends as "
                          f"system {sysid}: every command would be ignored (use --sysid {int(gcs)})")
        rudder = self.param("ARMING_RUDDER")
        if rudder is not None and int(rudder) == RUDDER_ARM_DISARM:
            raise Refused("ARMING_RUDDER is 2: Rover disarms when the steering input stays beyond 8/9 of its travel "
                          "to the left for 3 s with the motor stopped, and a controller holds the rudder at its stop "
                          "with no thrust (the NMPC coasting into a turn does), so the craft would disarm mid-run "
                          "(set ARMING_RUDDER 0, or 1 to keep arming by the stick)")
        timeout = self.param("RC_OVERRIDE_TIME")
        if timeout is not None and timeout <= 0:
            warnings.append(f"RC_OVERRIDE_TIME is {timeout:g}: overrides never lapse, so if this process dies "
                            "the vehicle keeps its last command")
        loop = self.param("SCHED_LOOP_RATE")
        if loop is not None and 0.8 * loop < rate:
            warnings.append(f"SCHED_LOOP_RATE {loop:g} Hz grants telemetry up to {0.8 * loop:g} Hz, slower than the "
                            f"{rate:g} Hz control rate")
        for channel, functions, what in ((steering, STEERING_FUNCTIONS, "steering"),
                                         (throttle, THROTTLE_FUNCTIONS, "throttle")):
            function = self.param(f"SERVO{channel}_FUNCTION")
            if function is not None and int(function) not in functions:
                warnings.append(f"SERVO{channel}_FUNCTION is {int(function)}, not {' or '.join(map(str, functions))} "
                                f"({'/'.join(functions.values())}): output {channel} will not carry the {what}")
            dead = self.param(f"RC{channel}_DZ")
            if dead:
                warnings.append(f"RC{channel}_DZ is {dead:g} us: {what} commands that small are swallowed")
        slew = self.param("MOT_SLEWRATE")
        if slew:
            warnings.append(f"MOT_SLEWRATE limits throttle to {slew:g} %/s: the craft will not see the controller's "
                            "thrust steps (0 turns the limit off)")
        return warnings

    def check_failsafe(self, configure: bool) -> str:
        """The autopilot's own stop for a silent bridge (hil.mavlink.failsafe): set to its safe values and
        read back when `configure`, else read back; FailsafeMissing (exit 5, the parameter named)
        where the vehicle would keep its last command. Returns what the vehicle will do, in words."""
        values: dict[str, float] = {}
        for param in FAILSAFE[self.autopilot]:
            value = self.link.set_param(param.name, param.safe) if configure else self.param(param.name)
            why = refusal(param, value)
            if why:
                raise FailsafeMissing(why + (" (writing it was not taken)" if configure and value is not None
                                             else ""))
            values[param.name] = float(value)
        return describe(self.autopilot, values)

    def px4_neutral_pwm(self, throttle: int) -> tuple[int, ...] | str:
        """The PWMs PX4's SERVO_OUTPUT_RAW shows on output `throttle` for no thrust: a motor's
        minimum (its centre when CA_R_REV makes it reversible) and its disarmed value, from
        PWM_MAIN_MIN/MAX/DIS where this PX4 has them, else PX4's defaults (1000, 2000, 900 us, as
        its simulated outputs use); the reason when the output carries no motor."""
        function = self.link.read_param(f"PWM_MAIN_FUNC{throttle}", timeout=0.5, tries=2)
        if function is None:
            return f"PX4 does not answer PWM_MAIN_FUNC{throttle}: what output {throttle} carries is unknown"
        motor = int(function) - PX4_MOTOR1
        if not 0 <= motor < PX4_MOTORS:
            return f"output {throttle} is no motor on this PX4 (PWM_MAIN_FUNC{throttle} = {int(function)})"
        low, high, off = (self.link.read_param(f"PWM_MAIN_{name}{throttle}", timeout=0.3, tries=1) or default
                          for name, default in (("MIN", 1000), ("MAX", 2000), ("DIS", 900)))
        reversible = int(self.param("CA_R_REV") or 0) >> motor & 1
        return round((low + high) / 2) if reversible else round(low), round(off)

    def _px4_warnings(self) -> list[str]:
        """PX4's parameters that stop a ground craft from flying (seen with its SIH rover)."""
        threshold = self.param("FD_IMB_PROP_THR")
        if threshold:
            return [f"FD_IMB_PROP_THR is {threshold:g}: PX4's imbalanced-propeller detector reads a ground craft's "
                    "vibration as a bad propeller and then refuses to arm again until it reboots (0 turns it off)"]
        return []

    # -- readiness, mode, arming -------------------------------------------------------------
    def not_ready(self, telemetry_timeout: float) -> str:
        """Why the vehicle cannot fly yet, in words ('' once it can)."""
        t, now = self.link.tel, time.monotonic()
        if t.system_status == mavlink.MAV_STATE_BOOT:
            return "booting"
        if t.system_status == mavlink.MAV_STATE_CALIBRATING:
            return "calibrating"
        if t.system_status == mavlink.MAV_STATE_UNINIT:  # PX4: while booting and whenever arming checks fail
            return "not initialised (system status UNINIT: still booting, or its arming checks fail)"
        if t.ekf_flags is not None and ((t.ekf_flags & EKF_NEEDED) != EKF_NEEDED or t.ekf_flags & EKF_BAD):
            return f"waiting for the EKF to have a position (EKF_STATUS_REPORT flags {t.ekf_flags:#x})"
        if now - t.position_time > telemetry_timeout or now - t.attitude_time > telemetry_timeout:
            return "waiting for position and attitude telemetry"
        if t.sensors is not None:
            present, _enabled, health = t.sensors
            if present & mavlink.MAV_SYS_STATUS_PREARM_CHECK and not health & mavlink.MAV_SYS_STATUS_PREARM_CHECK:
                return "prearm checks failing"
        return ""

    def wait_ready(self, timeout: float, telemetry_timeout: float) -> None:
        deadline = time.monotonic() + timeout
        shown = None
        while time.monotonic() < deadline:
            why = self.not_ready(telemetry_timeout)
            if not why:
                self.say("vehicle ready")
                return
            if why != shown:
                self.say(f"vehicle: {why}")
                shown = why
            self.link.pump(0.25)
        said = f"; it last said: {self.link.tel.last_text}" if self.link.tel.last_text else ""
        raise Refused(f"the vehicle was not ready within --ready-timeout {timeout:g} s: {shown}{said}")

    def enter_manual(self) -> None:
        if self.autopilot == "ardupilot":
            self.enter_mode("MANUAL", ARDUPILOT_MODES["MANUAL"])
        else:
            _, main, sub = PX4_MODES["MANUAL"]
            self.enter_mode("MANUAL", main, sub)

    def enter_mode(self, name: str, main: int, sub: int = 0) -> None:
        """DO_SET_MODE as each autopilot reads it (ArduPilot: p2 = custom mode; PX4: p2 = main mode,
        p3 = sub mode), confirmed by HEARTBEAT.custom_mode; resent when no answer came (a lost
        command or ACK), refused at once when the vehicle says no (PX4 acknowledges a mode it then
        refuses ACCEPTED first: the final COMMAND_ACK counts)."""
        wanted = main if self.autopilot == "ardupilot" else main << 16 | sub << 24
        in_mode = lambda: self.link.tel.custom_mode == wanted  # noqa: E731
        result = None
        for _ in range(COMMAND_TRIES):
            result = self.link.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main,
                                       sub, timeout=COMMAND_TIMEOUT_S)
            if result not in (None, mavlink.MAV_RESULT_ACCEPTED):
                raise Refused(f"the vehicle refused to enter {name} mode ({_ack(result)})")
            if self.link.pump(CONFIRM_S if result is not None else 1.0, until=in_mode):
                self.say(f"mode: {name}")
                return
        if result is None:
            raise Refused(f"the vehicle did not answer {COMMAND_TRIES} requests to enter {name} mode (no COMMAND_ACK, "
                          f"HEARTBEAT still custom mode {self.link.tel.custom_mode})")
        raise Refused(f"the vehicle acknowledged {name} but its HEARTBEAT still reports custom mode "
                      f"{self.link.tel.custom_mode} after {CONFIRM_S:g} s")

    def arm(self) -> None:
        """Arm, confirmed by HEARTBEAT (the link's keep-alive streams the neutral command
        meanwhile: PX4 wants MANUAL_CONTROL arriving before it arms in Manual); resent when no
        answer came or the vehicle said not yet."""
        armed = lambda: self.link.tel.armed  # noqa: E731
        result = None
        for _ in range(COMMAND_TRIES):
            result = self.link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=COMMAND_TIMEOUT_S)
            if self.link.pump(CONFIRM_S if result == mavlink.MAV_RESULT_ACCEPTED else 1.0, until=armed):
                self.say("armed")
                return
        if result == mavlink.MAV_RESULT_ACCEPTED:
            raise Refused(f"the vehicle acknowledged arming but its HEARTBEAT does not report armed after "
                          f"{CONFIRM_S:g} s")
        raise Refused(f"the vehicle refused to arm ({_ack(result)})")


def _ack(result: int | None) -> str:
    if result is None:
        return "no COMMAND_ACK"
    name = mavlink.enums["MAV_RESULT"].get(result)
    return f"COMMAND_ACK result {result} {name.name if name else ''}".rstrip()
