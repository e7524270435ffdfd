"""The controller's view of the vehicle: nominal eq. (3) parameters and actuator limits."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from controller_runtime.errors import ConfigError


@dataclass(frozen=True)
class VehicleModel:
    """Nominal parameters of eq. (3) used by the equivalent control (17)-(18).

    m, J and a are the paper's; b_f and the friction coefficients are SPEC section 2's labelled
    assumptions (the paper takes them from its references without printing them)."""

    m: float = 0.585
    J: float = 0.01
    a: float = 0.14
    b_f: float = 1.0
    d_u: float = 0.10
    d_v: float = 0.20
    d_r: float = 0.005
    d_us: float = 0.01
    d_vs: float = 0.01
    d_rs: float = 0.0005

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"vehicle parameter {f.name} must be a finite number, got {value!r}")
        for name in ("m", "J", "b_f"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"vehicle parameter {name} must be > 0, got {getattr(self, name)}")
        for name in ("d_u", "d_v", "d_r", "d_us", "d_vs", "d_rs"):
            if getattr(self, name) < 0:
                raise ConfigError(f"vehicle parameter {name} must be >= 0, got {getattr(self, name)}")

    def scaled(self, mass: float = 1.0, friction: float = 1.0) -> VehicleModel:
        """The same vehicle with mass/inertia and every friction coefficient scaled (mismatch studies)."""
        return VehicleModel(m=self.m * mass, J=self.J * mass, a=self.a, b_f=self.b_f,
                            d_u=self.d_u * friction, d_v=self.d_v * friction, d_r=self.d_r * friction,
                            d_us=self.d_us * friction, d_vs=self.d_vs * friction, d_rs=self.d_rs * friction)

    def fmu_parameters(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class ActuatorLimits:
    """`paper` mode: none (as published). `vehicle` mode: 0 <= T <= T_max, |delta| <= delta_max."""

    enabled: bool = False
    T_max: float = 2.0
    delta_max: float = 0.5

    def __post_init__(self) -> None:
        if not self.enabled:
            return
        if not (math.isfinite(self.T_max) and self.T_max > 0):
            raise ConfigError(f"actuator limit T_max must be a finite number > 0 N, got {self.T_max}")
        if not (math.isfinite(self.delta_max) and 0 < self.delta_max <= math.pi / 2):
            raise ConfigError(f"actuator limit delta_max must be in (0, pi/2] rad, got {self.delta_max}")

    def apply(self, thrust: float, delta: float) -> tuple[float, float, int, int]:
        """(T, delta) after the limits, and for each the side it was clipped at: +1 above,
        -1 below, 0 not clipped."""
        if not self.enabled:
            return thrust, delta, 0, 0
        t_side = 1 if thrust > self.T_max else (-1 if thrust < 0.0 else 0)
        d_side = 1 if delta > self.delta_max else (-1 if delta < -self.delta_max else 0)
        return (min(max(thrust, 0.0), self.T_max), min(max(delta, -self.delta_max), self.delta_max),
                t_side, d_side)
