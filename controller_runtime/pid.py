"""PID on the velocity errors: the model-free baseline behind the same interface as the
sliding-mode controllers (same guidance (4)-(9), same allocation of SPEC section 5)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from controller_runtime.control_interface import Diagnostics, GuidedController, allocate, check_allocation
from controller_runtime.errors import ConfigError
from controller_runtime.guidance import GuidanceGains
from controller_runtime.vehicle_model import ActuatorLimits, VehicleModel


@dataclass(frozen=True)
class PIDParams:
    """Force commands F = -(kp*e + ki*int(e) + kd*de/dt) per body axis, in N per m/s."""

    kp: float = 3.0
    ki: float = 1.0
    kd: float = 0.0
    allocation: str = "paper"
    guidance: GuidanceGains = field(default_factory=GuidanceGains)

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"controller.{name} must be a finite number >= 0, got {value!r}")
        if self.kp == 0:
            raise ConfigError("controller.kp must be > 0")
        check_allocation("controller", self.allocation)


class PIDController(GuidedController):
    name = "pid"

    def __init__(self, params: PIDParams | None = None, dt: float = 1e-3, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        super().__init__(params or PIDParams(), dt, model, limits)
        self.reset()

    def reset(self) -> None:
        self.i1 = self.i2 = 0.0
        self.prev = None

    def step(self, t: float, state: list[float], ref: list[float]) -> tuple[float, float, Diagnostics]:
        x, y, theta, u, v, r = state
        g = self.guidance
        g.update(x, y, theta, u, v, r, ref)
        e_u, e_v = u - g.u_d, v - g.v_d
        p, dt = self.params, self.dt
        de_u, de_v = (0.0, 0.0) if self.prev is None else ((e_u - self.prev[0]) / dt, (e_v - self.prev[1]) / dt)
        self.prev = (e_u, e_v)
        fx = -(p.kp * e_u + p.ki * self.i1 + p.kd * de_u)
        fy = -(p.kp * e_v + p.ki * self.i2 + p.kd * de_v)
        t_cmd, d_cmd = allocate(fx, fy, self.model.b_f, p.allocation, r, math.atan2(g.v_d, g.u_d))
        thrust, delta, t_clip, d_clip = self.limits.apply(t_cmd, d_cmd)
        if not t_clip:
            self.i1 += dt * e_u
        if not d_clip:
            self.i2 += dt * e_v
        s1, s2 = e_u + p.ki / p.kp * self.i1, e_v + p.ki / p.kp * self.i2  # the PI "surface"
        return thrust, delta, self.record(ref, e_u, e_v, s1, s2, t_cmd, d_cmd, t_cmd, d_cmd, t_clip, d_clip)
