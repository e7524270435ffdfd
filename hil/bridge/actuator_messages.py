"""T and delta as the actuator messages each autopilot takes from a companion computer.

ArduPilot Rover, MANUAL mode: RC_CHANNELS_OVERRIDE on the steering and throttle channels (65535
leaves channels 1-8 alone, 0 releases them; for 9-18, 0 leaves and 65534 releases), honoured only
from the GCS system id (MAV_GCS_SYSID; SYSID_MYGCS before 4.7); or MANUAL_CONTROL (y steering, z throttle, -1000..1000).
PX4, Manual mode: MANUAL_CONTROL (z 0..1000 is throttle -1..1), MAV_CMD_DO_SET_ACTUATOR (outputs
configured as "Peripheral via Actuator Set", -1..1, NaN leaves), or SET_ACTUATOR_CONTROL_TARGET
for releases up to v1.13. PX4 arms in Manual only while MANUAL_CONTROL arrives and fails safe
when it stops, so with the other two methods neutral sticks go out as well, at 10 Hz.

Rover reads the throttle stick as a whole percent (RC_Channel's control_in, -100..100, by integer
division), so in MANUAL it applies thrust in steps of 1 % of T_max: 0.02 N on a 2 N fan, half of
what the craft needs to cruise. The throttle to ArduPilot is therefore rounded to the percent by
error feedback (first-order sigma-delta): each command carries the previous ones' rounding error,
so what the fan gives averages to what the controller asked over a few ticks, and each value is
sent in the middle of its percent so ArduPilot's truncation cannot drop it a step.
"""

from __future__ import annotations

import math
import time

from hil.craft.calibration import ActuatorCalibration
from hil.mavlink.dialect import mavlink

METHODS = {"ardupilot": ("rc_override", "manual_control"),
           "px4": ("manual_control", "set_actuator", "actuator_control_target")}
THROTTLE_STEP = {"ardupilot": 0.01, "px4": 0.0}  # the throttle's resolution in the autopilot, normalized


class ErrorFeedback:
    """Rounds the throttle to `step` and carries the rounding error, in thrust, to the next command;
    neutral (0) is sent exactly and forgets the carry."""

    def __init__(self, step: float, calibration: ActuatorCalibration) -> None:
        self.step, self.cal = step, calibration
        self.carry = 0.0
        self.bound = calibration.norm_to_thrust(1.0) * step * 2.0  # a saturated fan does not wind it up

    def __call__(self, thrust: float) -> float:
        """The normalized throttle to send for `thrust`: a whole number of steps, plus half a step."""
        if not self.step or thrust != thrust or thrust == 0.0:
            self.carry = 0.0
            return self.cal.thrust_to_norm(thrust)
        want = thrust + self.carry
        steps = round(self.cal.thrust_to_norm(want) / self.step)
        self.carry = max(-self.bound, min(self.bound, want - self.cal.norm_to_thrust(steps * self.step)))
        if steps == 0:
            return 0.0
        return max(-1.0, min(1.0, (steps + math.copysign(0.5, steps)) * self.step))


class ActuatorSender:
    """Sends one (T, delta) command, the neutral command, or the release of the channels."""

    def __init__(self, mav, autopilot: str, method: str, calibration: ActuatorCalibration, target_system: int,
                 target_component: int = 1) -> None:
        if method not in METHODS[autopilot]:
            raise ValueError(f"{autopilot} takes {', '.join(METHODS[autopilot])}, not {method!r}")
        self.mav, self.autopilot, self.method, self.cal = mav, autopilot, method, calibration
        self.target = (target_system, target_component)
        self._sticks_needed = autopilot == "px4" and method != "manual_control"
        self._last_sticks = -math.inf
        self.throttle = ErrorFeedback(THROTTLE_STEP[autopilot], calibration)

    def norms(self, thrust: float, delta: float) -> tuple[float, float]:
        """(steering, throttle) in [-1, 1], the throttle in the autopilot's steps (ErrorFeedback)."""
        return self.cal.steering_norm(delta), self.throttle(thrust)

    def send(self, thrust: float, delta: float) -> None:
        steer, throttle = self.norms(thrust, delta)
        self._send(steer, throttle)

    def neutral(self) -> None:
        """No thrust, steering centred."""
        self.throttle.carry = 0.0
        self._send(0.0, 0.0)

    def release(self) -> None:
        """Hand the channels back to the pilot (ArduPilot overrides); a neutral command otherwise."""
        if self.method == "rc_override":
            self._rc({self.cal.steering.channel: None, self.cal.throttle.channel: None})
        else:
            self.neutral()

    def _send(self, steer: float, throttle: float) -> None:
        ts, tc = self.target
        if self._sticks_needed and time.monotonic() - self._last_sticks >= 0.1:
            self.mav.manual_control_send(ts, 0, 0, 500, 0, 0)  # neutral sticks, for PX4's manual-control check
            self._last_sticks = time.monotonic()
        if self.method == "rc_override":
            self._rc({self.cal.steering.channel: self.cal.steering.to_pwm(steer),
                      self.cal.throttle.channel: self.cal.throttle.to_pwm(throttle)})
        elif self.method == "manual_control":
            z = round((throttle + 1.0) * 500) if self.autopilot == "px4" else round(throttle * 1000)
            self.mav.manual_control_send(ts, 0, round(steer * 1000), z, 0, 0)
        elif self.method == "set_actuator":
            nan = math.nan
            self.mav.command_long_send(ts, tc, mavlink.MAV_CMD_DO_SET_ACTUATOR, 0, steer, throttle, nan, nan, nan,
                                       nan, 0)
        else:  # actuator_control_target, group 0: roll, pitch, yaw, throttle, ...
            controls = [0.0, 0.0, steer, throttle, 0.0, 0.0, 0.0, 0.0]
            self.mav.set_actuator_control_target_send(0, 0, ts, tc, controls)

    def _rc(self, values: dict[int, int | None]) -> None:
        """values: channel -> PWM, or None to release it; every other channel is left alone."""
        channels = [65535] * 8 + [0] * 10
        for ch, pwm in values.items():
            channels[ch - 1] = (0 if ch <= 8 else 65534) if pwm is None else pwm
        ts, tc = self.target
        self.mav.rc_channels_override_send(ts, tc, *channels)
