"""Calibration between the controller's T [N], delta [rad] and the autopilot's PWM channels,
the same for `acv hil` (commands out), `acv vehicle` and `acv sitl-physics` (servo outputs in).
Its numbers are the scenario's `[calibration]` table (declared and checked in
controller_runtime.scenario.schema); T_max and delta_max are the scenario's `[limits]`.

ArduPilot and PX4 treat positive steering as a right (clockwise) turn; a positive delta of the paper
pushes the stern left and turns the craft clockwise, so positive delta is positive steering.
Throttle is bidirectional around its trim, as on ArduPilot Rover (trim = no thrust). A PWM of 0
(an output that is off, as SITL sends while booting) or outside [pwm_min, pwm_max] is no
command: neutral."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import msgspec

from controller_runtime.scenario import Scenario, decode
from controller_runtime.scenario.schema import Calibration, SteeringChannel, ThrottleChannel


@dataclass(frozen=True)
class ChannelCalibration:
    """One RC / servo channel: PWM min, trim, max [us], optionally reversed."""

    table: SteeringChannel | ThrottleChannel

    @property
    def channel(self) -> int:
        return self.table.channel

    @property
    def pwm_trim(self) -> int:
        return self.table.pwm_trim

    def to_pwm(self, norm: float) -> int:
        """Normalized command in [-1, 1] (clamped; NaN is neutral) -> PWM."""
        c = self.table
        norm = 0.0 if norm != norm else max(-1.0, min(1.0, -norm if c.reversed else norm))
        span = (c.pwm_max - c.pwm_trim) if norm >= 0 else (c.pwm_trim - c.pwm_min)
        return round(c.pwm_trim + norm * span)

    def valid(self, pwm: float) -> bool:
        return self.table.pwm_min <= pwm <= self.table.pwm_max

    def to_norm(self, pwm: float) -> float:
        """PWM -> normalized command in [-1, 1]; 0 (no command) for a PWM outside the range."""
        c = self.table
        if not self.valid(pwm):
            return 0.0
        if pwm >= c.pwm_trim:
            norm = (pwm - c.pwm_trim) / (c.pwm_max - c.pwm_trim)
        else:
            norm = (pwm - c.pwm_trim) / (c.pwm_trim - c.pwm_min)
        return -norm if c.reversed else norm

    def to_percent(self, pwm: float) -> int:
        """PWM -> a whole percent in [-100, 100], as ArduPilot Rover reads a throttle stick
        (RC_Channel::pwm_to_angle_dz_trim: C's integer division, toward zero); 0 out of range."""
        c = self.table
        if not self.valid(pwm):
            return 0
        offset = int(pwm) - c.pwm_trim
        span = (c.pwm_max - c.pwm_trim) if offset > 0 else (c.pwm_trim - c.pwm_min)
        percent = abs(100 * offset) // span if span else 0
        percent = percent if offset >= 0 else -percent
        return -percent if c.reversed else percent


@dataclass(frozen=True)
class ActuatorCalibration:
    """T = T_max * sign(n) * |n|^thrust_exponent for the throttle's normalized n (an optional
    curve; 1 = linear), delta = delta_max * steering's n."""

    T_max: float = 2.0
    delta_max: float = 0.5
    config: Calibration = field(default_factory=Calibration)

    @cached_property
    def steering(self) -> ChannelCalibration:
        return ChannelCalibration(self.config.steering)

    @cached_property
    def throttle(self) -> ChannelCalibration:
        return ChannelCalibration(self.config.throttle)

    @property
    def thrust_exponent(self) -> float:
        return self.config.thrust_exponent

    def thrust_to_norm(self, thrust: float) -> float:
        n = 0.0 if thrust != thrust else max(-1.0, min(1.0, thrust / self.T_max))
        return math.copysign(abs(n) ** (1.0 / self.thrust_exponent), n)

    def norm_to_thrust(self, norm: float) -> float:
        return self.T_max * math.copysign(abs(norm) ** self.thrust_exponent, norm)

    def steering_norm(self, delta: float) -> float:
        return 0.0 if delta != delta else max(-1.0, min(1.0, delta / self.delta_max))

    def command_to_pwm(self, thrust: float, delta: float) -> tuple[int, int]:
        """(steering PWM, throttle PWM) for T and delta."""
        return self.steering.to_pwm(self.steering_norm(delta)), self.throttle.to_pwm(self.thrust_to_norm(thrust))

    def pwm_to_command(self, steering_pwm: float, throttle_pwm: float) -> tuple[float, float]:
        """(T, delta) for the servo outputs (an output off or out of range is neutral)."""
        return (self.norm_to_thrust(self.throttle.to_norm(throttle_pwm)),
                self.delta_max * self.steering.to_norm(steering_pwm))

    def describe(self) -> dict:
        return {"T_max": self.T_max, "delta_max": self.delta_max, **msgspec.to_builtins(self.config)}


def calibration_of(scenario: Scenario, steering_channel: int | None = None,
                   throttle_channel: int | None = None) -> ActuatorCalibration:
    """The scenario's calibration, with channels overridden (decoded and checked again)."""

    table = msgspec.to_builtins(scenario.calibration)
    if steering_channel is not None:
        table["steering"]["channel"] = steering_channel
    if throttle_channel is not None:
        table["throttle"]["channel"] = throttle_channel
    config = decode(Calibration, table, "calibration")
    return ActuatorCalibration(T_max=scenario.limits.T_max, delta_max=scenario.limits.delta_max, config=config)
