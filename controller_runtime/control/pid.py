"""PID on the velocity errors: the model-free baseline behind the same interface as the
sliding-mode controllers (same guidance (4)-(9), same allocations of docs/spec.md §5)."""

from __future__ import annotations

from typing import Literal

import msgspec

from controller_runtime.control.allocation import allocate_paper, allocate_vectored
from controller_runtime.control.constraints import NonNegative, Positive
from controller_runtime.control.guidance import GuidanceGains
from controller_runtime.control.interface import Diagnostics, GuidedController
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel


class PIDParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag="pid", tag_field="type"):
    """Force commands F = -(kp*e + ki*int(e) + kd*de/dt) per body axis, in N per m/s."""

    kp: Positive = 3.0  # N per m/s
    ki: NonNegative = 1.0  # N per m
    kd: NonNegative = 0.0  # N per m/s^2
    allocation: Literal["paper", "vectored"] = "paper"  # how (F_x, F_y) become T and delta
    guidance: GuidanceGains = msgspec.field(default_factory=GuidanceGains)


class PIDController(GuidedController):
    name = "pid"

    def __init__(self, params: PIDParams | None = None, dt: float = 1e-3, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        super().__init__(params or PIDParams(), dt, model, limits)
        self._allocate = allocate_paper if self.params.allocation == "paper" else allocate_vectored
        self.reset()

    def reset(self) -> None:
        self.i1 = self.i2 = 0.0
        self.prev: tuple[float, float] | None = None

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
        t_cmd, d_cmd = self._allocate(fx, fy, self.model.b_f)
        thrust, delta, t_clip, d_clip = self.limits.apply(t_cmd, d_cmd)
        if not t_clip:
            self.i1 += dt * e_u
        if not d_clip:
            self.i2 += dt * e_v
        s1, s2 = e_u + p.ki / p.kp * self.i1, e_v + p.ki / p.kp * self.i2  # the PI "surface"
        return thrust, delta, self.record(ref, e_u, e_v, s1, s2, t_cmd, d_cmd, t_clip, d_clip, theta)
