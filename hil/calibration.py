"""Calibration between the controller's T [N], delta [rad] and the autopilot's PWM channels,
the same for `acv hil` (commands out) and `acv sitl-physics` (servo outputs in).

ArduPilot and PX4 treat positive steering as a right (clockwise) turn; a positive delta of SPEC
pushes the stern left and turns the craft clockwise, so positive delta is positive steering.
Throttle is bidirectional around its trim, as on ArduPilot Rover (trim = no thrust)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from controller_runtime.errors import ConfigError


@dataclass(frozen=True)
class ChannelCalibration:
    """One RC / servo channel: PWM min, trim, max [us], optionally reversed."""

    channel: int
    pwm_min: int = 1000
    pwm_trim: int = 1500
    pwm_max: int = 2000
    reversed: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.channel <= 32:
            raise ConfigError(f"channel must be 1..32, got {self.channel}")
        if not self.pwm_min < self.pwm_trim < self.pwm_max:
            raise ConfigError(f"channel {self.channel}: need pwm_min < pwm_trim < pwm_max, got "
                              f"{self.pwm_min}, {self.pwm_trim}, {self.pwm_max}")

    def to_pwm(self, norm: float) -> int:
        """Normalized command in [-1, 1] (clamped) -> PWM."""
        norm = max(-1.0, min(1.0, -norm if self.reversed else norm))
        span = (self.pwm_max - self.pwm_trim) if norm >= 0 else (self.pwm_trim - self.pwm_min)
        return round(self.pwm_trim + norm * span)

    def to_norm(self, pwm: float) -> float:
        """PWM -> normalized command in [-1, 1] (clamped)."""
        if pwm >= self.pwm_trim:
            norm = min(1.0, (pwm - self.pwm_trim) / (self.pwm_max - self.pwm_trim))
        else:
            norm = max(-1.0, (pwm - self.pwm_trim) / (self.pwm_trim - self.pwm_min))
        return -norm if self.reversed else norm


@dataclass(frozen=True)
class ActuatorCalibration:
    """T = T_max * sign(n) * |n|^thrust_exponent for the throttle's normalized n (an optional
    curve; 1 = linear), delta = delta_max * steering's n."""

    T_max: float = 2.0
    delta_max: float = 0.5
    thrust_exponent: float = 1.0
    steering: ChannelCalibration = field(default_factory=lambda: ChannelCalibration(channel=1))
    throttle: ChannelCalibration = field(default_factory=lambda: ChannelCalibration(channel=3))

    def __post_init__(self) -> None:
        for name in ("T_max", "delta_max", "thrust_exponent"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"calibration {name} must be a finite number > 0, got {value}")

    def thrust_to_norm(self, thrust: float) -> float:
        n = max(-1.0, min(1.0, thrust / self.T_max))
        return math.copysign(abs(n) ** (1.0 / self.thrust_exponent), n)

    def norm_to_thrust(self, norm: float) -> float:
        return self.T_max * math.copysign(abs(norm) ** self.thrust_exponent, norm)

    def command_to_pwm(self, thrust: float, delta: float) -> tuple[int, int]:
        """(steering PWM, throttle PWM) for T and delta."""
        return (self.steering.to_pwm(delta / self.delta_max), self.throttle.to_pwm(self.thrust_to_norm(thrust)))

    def pwm_to_command(self, steering_pwm: float, throttle_pwm: float) -> tuple[float, float]:
        """(T, delta) for the servo outputs."""
        return (self.norm_to_thrust(self.throttle.to_norm(throttle_pwm)),
                self.delta_max * self.steering.to_norm(steering_pwm))


CHANNEL_KEYS = ("channel", "pwm_min", "pwm_trim", "pwm_max", "reversed")


def calibration_from_config(config: dict, T_max: float, delta_max: float) -> ActuatorCalibration:
    """A scenario's [calibration] table: thrust_exponent, and [calibration.steering] /
    [calibration.throttle] with channel, pwm_min, pwm_trim, pwm_max, reversed. T_max and
    delta_max come from [limits]."""
    known = {"thrust_exponent", "steering", "throttle"}
    unknown = sorted(set(config) - known)
    if unknown:
        raise ConfigError(f"unknown key calibration.{unknown[0]} (known: {', '.join(sorted(known))})")
    channels = {}
    for name, default in (("steering", 1), ("throttle", 3)):
        table = dict(config.get(name, {}))
        bad = sorted(set(table) - set(CHANNEL_KEYS))
        if bad:
            raise ConfigError(f"unknown key calibration.{name}.{bad[0]} (known: {', '.join(CHANNEL_KEYS)})")
        for key, value in table.items():
            wanted = bool if key == "reversed" else int
            if not isinstance(value, wanted) or (wanted is int and isinstance(value, bool)):
                kind = "true or false" if wanted is bool else "an integer"
                raise ConfigError(f"calibration.{name}.{key} must be {kind}, got {value!r}")
        table.setdefault("channel", default)
        channels[name] = ChannelCalibration(**table)
    return ActuatorCalibration(T_max=T_max, delta_max=delta_max,
                               thrust_exponent=float(config.get("thrust_exponent", 1.0)), **channels)
