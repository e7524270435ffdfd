"""The controller's view of the vehicle: nominal eq. (3) parameters and actuator limits."""

from __future__ import annotations

import math

import msgspec

from controller_runtime.control.constraints import NonNegative, Positive

STATE_NAMES = ("x", "y", "theta", "u", "v", "r")  # eq. (3): world position, heading, body velocities


class VehicleModel(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Nominal parameters of eq. (3), used by the equivalent control (17)-(18).

    m, J and a are the paper's; b_f and the friction coefficients are docs/spec.md §2's labelled
    assumptions (the paper takes them from its references without printing them)."""

    m: Positive = 0.585  # kg, mass
    J: Positive = 0.01  # kg m^2, yaw inertia
    a: float = 0.14  # m, the rudder's lever arm behind the centre of mass
    b_f: Positive = 1.0  # thrust per unit command
    d_u: NonNegative = 0.10  # N s/m, surge drag
    d_v: NonNegative = 0.20  # N s/m, sway drag
    d_r: NonNegative = 0.005  # N m s, yaw drag
    d_us: NonNegative = 0.01  # N, surge Coulomb friction
    d_vs: NonNegative = 0.01  # N, sway Coulomb friction
    d_rs: NonNegative = 0.0005  # N m, yaw Coulomb friction

    def scaled(self, mass: float = 1.0, friction: float = 1.0, lever: float = 1.0) -> VehicleModel:
        """The same vehicle with mass/inertia, every friction coefficient and the rudder's lever
        arm scaled (mismatch studies)."""
        return VehicleModel(m=self.m * mass, J=self.J * mass, a=self.a * lever, b_f=self.b_f,
                            d_u=self.d_u * friction, d_v=self.d_v * friction, d_r=self.d_r * friction,
                            d_us=self.d_us * friction, d_vs=self.d_vs * friction, d_rs=self.d_rs * friction)

    def fmu_parameters(self) -> dict[str, float]:
        return msgspec.structs.asdict(self)


class ActuatorLimits(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """`paper` mode: none (as published). `vehicle` mode: 0 <= T <= T_max, |delta| <= delta_max."""

    enabled: bool = False
    T_max: Positive = 2.0
    delta_max: Positive = 0.5

    def __post_init__(self) -> None:
        if self.enabled and self.delta_max > math.pi / 2:
            raise ValueError(f"delta_max must be in (0, pi/2] rad when the limits apply, got {self.delta_max}")

    def apply(self, thrust: float, delta: float) -> tuple[float, float, int, int]:
        """(T, delta) after the limits, and for each the side it was clipped at: +1 above,
        -1 below, 0 not clipped."""
        if not self.enabled:
            return thrust, delta, 0, 0
        t_side = 1 if thrust > self.T_max else (-1 if thrust < 0.0 else 0)
        d_side = 1 if delta > self.delta_max else (-1 if delta < -self.delta_max else 0)
        return (min(max(thrust, 0.0), self.T_max), min(max(delta, -self.delta_max), self.delta_max),
                t_side, d_side)


def bound_command(thrust: float, delta: float, t_max: float, delta_max: float) -> tuple[float, float]:
    """The command as a link carries it: |T| <= t_max, |delta| <= delta_max (NaN maps to 0).

    The one clamp of a HIL run (commands out of `acv hil`) and of its replay (`--verify`)."""
    thrust = max(-t_max, min(t_max, thrust)) if thrust == thrust else 0.0
    delta = max(-delta_max, min(delta_max, delta)) if delta == delta else 0.0
    return thrust, delta
