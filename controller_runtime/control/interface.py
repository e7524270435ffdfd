"""What every controller of the project is: a step function
``(t, measured state, reference sample) -> (T, delta, diagnostics)`` with preallocated state,
deterministic and resettable, so the runtime, the HIL bridge and ``acv replay --verify`` drive
any of them the same way."""

from __future__ import annotations

import math
from typing import Any, Protocol

from controller_runtime.control.guidance import Guidance
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel


class Diagnostics:
    """Per-step internals a controller exposes (one instance, overwritten by each step)."""

    __slots__ = ("T_raw", "delta_clipped", "delta_raw", "e_heading", "e_u", "e_v", "heading_d", "s1", "s2",
                 "thrust_clipped", "u_d", "v_d", "x_d", "x_e", "y_d", "y_e")

    def __init__(self) -> None:
        self.x_d = self.y_d = self.u_d = self.v_d = self.x_e = self.y_e = 0.0
        self.e_u = self.e_v = self.s1 = self.s2 = 0.0
        self.heading_d = self.e_heading = 0.0  # the heading asked for, and theta's error to it
        self.T_raw = self.delta_raw = 0.0
        self.thrust_clipped = self.delta_clipped = False


class Controller(Protocol):
    name: str
    dt: float

    def reset(self) -> None: ...

    def step(self, t: float, state: list[float], ref: list[float]) -> tuple[float, float, Diagnostics]: ...

    def report(self) -> dict[str, float]: ...


class GuidedController:
    """What the controllers share: the control period, the nominal model of eq. (3), the actuator
    limits, the guidance law (4)-(9) and the diagnostics. Subclasses define reset() and step()."""

    name = "controller"

    def __init__(self, params: Any, dt: float, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        self.params = params
        self.dt = float(dt)
        self.model = model or VehicleModel()
        self.limits = limits or ActuatorLimits()
        self.guidance = self.make_guidance(params)
        self.diag = Diagnostics()

    def report(self) -> dict[str, float]:
        """What the run's result says of the controller besides its ticks (the NMPC: its solves)."""
        return {}

    def make_guidance(self, params: Any) -> Any:
        """The guidance law: eqs. (4)-(9) unless a controller brings its own."""
        return Guidance(params.guidance)

    def record(self, ref: list[float], e_u: float, e_v: float, s1: float, s2: float, t_raw: float, d_raw: float,
               t_clip: int, d_clip: int, theta: float | None = None) -> Diagnostics:
        """Fill the diagnostics of this step (guidance values are read from self.guidance). With
        theta, the heading asked for is the direction of the desired velocity (u_d, v_d): what
        the paper's guidance implies, though its controller does not steer the heading."""
        g, d = self.guidance, self.diag
        if theta is not None:
            bearing = math.atan2(g.v_d, g.u_d)
            d.heading_d, d.e_heading = theta + bearing, -bearing
        d.x_d, d.y_d, d.u_d, d.v_d = ref[0], ref[1], g.u_d, g.v_d
        d.x_e, d.y_e, d.e_u, d.e_v, d.s1, d.s2 = g.x_e, g.y_e, e_u, e_v, s1, s2
        d.T_raw, d.delta_raw = t_raw, d_raw
        d.thrust_clipped, d.delta_clipped = t_clip != 0, d_clip != 0
        return d
