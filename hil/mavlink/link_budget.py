"""What a serial link can carry, and the telemetry and command rates that fit it.

A telemetry radio at B baud moves B / 10 bytes a second each way (8N1: ten bits a byte). The
bridge needs, from the vehicle, LOCAL_POSITION_NED and ATTITUDE at the control rate,
SERVO_OUTPUT_RAW (the shut-down confirms neutral by it), SYS_STATUS and EKF_STATUS_REPORT (the
readiness and failsafe checks) and HEARTBEAT; to the vehicle, one command a tick
(RC_CHANNELS_OVERRIDE or MANUAL_CONTROL) and its own HEARTBEAT. Each frame is counted at its
largest MAVLink 2 size (10 header bytes, the whole payload, 2 checksum bytes, 13 more when signed).
The rate is the largest whole number of hertz, at most the one asked for, at which both directions
stay within MARGIN of the wire; everything else the vehicle streams on that link is switched off
(hil.bridge.preflight), and what is left over covers the replies to commands and the STATUSTEXTs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hil.mavlink.dialect import mavlink

MARGIN = 0.8  # of the wire's bytes a second, each way
HEADER, CHECKSUM, SIGNATURE = 10, 2, 13
STATUS_HZ = 1.0  # SYS_STATUS, EKF_STATUS_REPORT, HEARTBEAT each way
SERVO_HZ_MAX = 10.0  # SERVO_OUTPUT_RAW: a fifth of the control rate, 1 to 10 Hz
KEEP = ("HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "SERVO_OUTPUT_RAW", "SYS_STATUS", "EKF_STATUS_REPORT",
        "STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE", "AUTOPILOT_VERSION", "TIMESYNC")


def frame_bytes(name: str, signed: bool = False) -> int:
    """The largest MAVLink 2 frame of message `name` (e.g. "ATTITUDE")."""
    cls = getattr(mavlink, f"MAVLink_{name.lower()}_message")
    return HEADER + cls.unpacker.size + CHECKSUM + (SIGNATURE if signed else 0)


@dataclass(frozen=True)
class LinkPlan:
    baud: int
    asked_hz: float
    rate_hz: float  # the control and telemetry rate chosen
    servo_hz: float
    rx_bytes_s: float  # what is asked of the vehicle, at those rates
    tx_bytes_s: float  # what the bridge sends
    command: str

    @property
    def wire_bytes_s(self) -> float:
        return self.baud / 10.0

    def describe(self) -> str:
        lowered = "" if self.rate_hz == self.asked_hz else f" (asked {self.asked_hz:g} Hz: it does not fit)"
        return (f"link: {self.baud} baud, {self.wire_bytes_s:.0f} B/s each way; LOCAL_POSITION_NED and ATTITUDE at "
                f"{self.rate_hz:g} Hz{lowered}, SERVO_OUTPUT_RAW at {self.servo_hz:g} Hz, SYS_STATUS, "
                f"EKF_STATUS_REPORT and HEARTBEAT at {STATUS_HZ:g} Hz: {self.rx_bytes_s:.0f} B/s in; {self.command} at "
                f"{self.rate_hz:g} Hz and HEARTBEAT: {self.tx_bytes_s:.0f} B/s out; every other stream off")


def _loads(rate: float, command: str, signed: bool) -> tuple[float, float, float]:
    servo = min(SERVO_HZ_MAX, max(1.0, rate / 5.0))
    rx = (rate * (frame_bytes("LOCAL_POSITION_NED", signed) + frame_bytes("ATTITUDE", signed))
          + servo * frame_bytes("SERVO_OUTPUT_RAW", signed)
          + STATUS_HZ * (frame_bytes("SYS_STATUS", signed) + frame_bytes("EKF_STATUS_REPORT", signed)
                         + frame_bytes("HEARTBEAT", signed)))
    tx = rate * frame_bytes(command, signed) + STATUS_HZ * frame_bytes("HEARTBEAT", signed)
    return servo, rx, tx


def plan_link(baud: int, rate: float, method: str, signed: bool = False) -> LinkPlan:
    """The rates for a link of `baud`, at most `rate` Hz; ValueError when not even 1 Hz fits."""
    command = "RC_CHANNELS_OVERRIDE" if method == "rc_override" else "MANUAL_CONTROL"
    budget = MARGIN * baud / 10.0
    hz = rate
    while hz >= 1.0:
        servo, rx, tx = _loads(hz, command, signed)
        if rx <= budget and tx <= budget:
            return LinkPlan(baud, rate, hz, servo, rx, tx, command)
        hz = float(math.floor(hz - 1e-9)) if hz != math.floor(hz) else hz - 1.0
    raise ValueError(f"{baud} baud cannot carry the bridge's telemetry and commands even at 1 Hz "
                     f"({MARGIN:.0%} of {baud / 10:.0f} B/s each way)")
