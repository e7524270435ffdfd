"""The end of every HIL run, whatever ended it, as a person next to the craft needs it: neutral,
overrides released, disarmed, each confirmed by the vehicle's own telemetry where MAVLink
carries it, retried within a bounded time, and a plain verdict when it cannot be confirmed.

- Neutral: streamed until a SERVO_OUTPUT_RAW that left the vehicle after it shows the throttle
  output at its neutral PWM (ArduPilot; a vehicle that sends no SERVO_OUTPUT_RAW leaves it
  unconfirmed, and the disarm is what makes the craft safe).
- Release: RC_CHANNELS_OVERRIDE with 0 on our channels, sent three times; MAVLink has no message
  that reports an override, so nothing can confirm it (the vehicle's RC_OVERRIDE_TIME is the
  fallback).
- Disarm: MAV_CMD_COMPONENT_ARM_DISARM resent every DISARM_RETRY_S without an ACCEPTED
  COMMAND_ACK (HEARTBEAT_WAIT_S with one) until a HEARTBEAT that left the vehicle after the
  first one reports disarmed, for at most DISARM_CONFIRM_S. A lost
  datagram (command or ACK) costs one retry; a vehicle that never confirms makes the run's
  status `unsafe` (exit 10): "the craft may still be armed"."""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

from hil.mavlink.dialect import mavlink

NEUTRAL_CONFIRM_S = 1.0
DISARM_CONFIRM_S = 6.0
DISARM_RETRY_S = 0.5  # no COMMAND_ACK within this: the command or its answer was lost, send again
HEARTBEAT_WAIT_S = 2.5  # an accepted DISARM with no disarmed HEARTBEAT after this: send again
RELEASES = 3
NEUTRAL_TOLERANCE_US = 5


@dataclass
class StopReport:
    """What the shut-down did and what the vehicle confirmed."""

    neutral: str = "not sent"  # confirmed, unconfirmed (why), not sent
    released: bool = False
    disarm: str = "not asked"  # confirmed, not asked, NOT CONFIRMED
    disarm_tries: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def unsafe(self) -> bool:
        return self.disarm.startswith("NOT CONFIRMED")

    def describe(self) -> str:
        return (f"neutral {self.neutral}; overrides {'released' if self.released else 'NOT released'}; disarm "
                f"{self.disarm}" + (f" ({self.disarm_tries} DISARM sent)" if self.disarm_tries else ""))


def _quiet(step) -> bool:
    """Run one step; False when the link failed under it (the next step is still tried)."""
    try:
        step()
        return True
    except Exception:  # the link may be gone: what follows must still be tried
        return False


class SafeStop:
    """`neutral_throttle_pwm`: the PWMs of the throttle output that mean no thrust in the vehicle's
    SERVO_OUTPUT_RAW, or a string saying why none can be told (the neutral is then sent, not
    confirmed)."""

    def __init__(self, link, sender, neutral_throttle_pwm: tuple[int, ...] | str | None,
                 throttle_channel: int) -> None:
        self.link, self.sender = link, sender
        self.neutral_pwm, self.channel = neutral_throttle_pwm, throttle_channel

    def run(self, disarm: bool) -> StopReport:
        report = StopReport()
        report.neutral = self._neutral()
        report.released = all([_quiet(self.sender.release) for _ in range(RELEASES)])
        if disarm:
            report.disarm, report.disarm_tries = self._disarm()
        return report

    def _servo_neutral(self, since: float) -> bool:
        t = self.link.tel
        if t.servo is None or t.servo_time < since or len(t.servo) < self.channel:
            return False
        pwm = t.servo[self.channel - 1]
        return pwm == 0 or any(abs(pwm - n) <= NEUTRAL_TOLERANCE_US for n in self.neutral_pwm)  # 0: output off

    def _neutral(self) -> str:
        since = time.monotonic()
        if not _quiet(self.sender.neutral):
            return "unconfirmed (the link failed)"
        if not isinstance(self.neutral_pwm, tuple):
            _quiet(self.sender.neutral)
            _quiet(self.sender.neutral)
            return f"sent (not confirmable: {self.neutral_pwm or 'no servo telemetry from this autopilot'})"
        deadline = since + NEUTRAL_CONFIRM_S
        while time.monotonic() < deadline and not self.link.lost:
            with contextlib.suppress(Exception):
                self.link.receive()
            if self._servo_neutral(since):
                return "confirmed (SERVO_OUTPUT_RAW)"
            _quiet(self.sender.neutral)
            time.sleep(0.02)
        if self.link.tel.servo is None:
            return "unconfirmed (the vehicle sends no SERVO_OUTPUT_RAW)"
        return f"unconfirmed (SERVO_OUTPUT_RAW throttle {self.link.tel.servo[self.channel - 1]} us)"

    def _disarm(self) -> tuple[str, int]:
        link = self.link
        first = time.monotonic()
        deadline = first + DISARM_CONFIRM_S
        tries, next_try = 0, first
        while time.monotonic() < deadline and not link.lost:
            now = time.monotonic()
            if now >= next_try:
                if _quiet(lambda: link.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)):
                    tries += 1
                next_try = now + DISARM_RETRY_S
            try:
                msgs = link.receive()
            except Exception:
                msgs = []
            if any(m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and
                   m.result == mavlink.MAV_RESULT_ACCEPTED for m in msgs):
                next_try = time.monotonic() + HEARTBEAT_WAIT_S  # accepted: its HEARTBEAT (1 Hz) will say so
            t = link.tel
            if t.heartbeat_time > first and not t.armed:
                return "confirmed (HEARTBEAT)", tries
            with contextlib.suppress(Exception):
                link.wait_step()
        why = "the link is gone" if link.lost else f"no HEARTBEAT reported disarmed within {DISARM_CONFIRM_S:g} s"
        return f"NOT CONFIRMED ({why}): THE CRAFT MAY STILL BE ARMED", tries
