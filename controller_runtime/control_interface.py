"""What every controller of the project is: a step function
``(t, measured state, reference sample) -> (T, delta, diagnostics)`` with preallocated state,
deterministic and resettable, so the runtime, the HIL bridge and ``acv replay --verify`` can
drive any of them the same way."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any, Protocol

from controller_runtime.errors import ConfigError
from controller_runtime.guidance import Guidance
from controller_runtime.vehicle_model import ActuatorLimits, VehicleModel


class Diagnostics:
    """Per-step internals a controller exposes (one instance, overwritten by each step)."""

    __slots__ = (
        "T_eq",
        "T_raw",
        "delta_clipped",
        "delta_eq",
        "delta_raw",
        "e_u",
        "e_v",
        "s1",
        "s2",
        "thrust_clipped",
        "u_d",
        "v_d",
        "x_d",
        "x_e",
        "y_d",
        "y_e",
    )

    def __init__(self) -> None:
        self.x_d = self.y_d = self.u_d = self.v_d = self.x_e = self.y_e = 0.0
        self.e_u = self.e_v = self.s1 = self.s2 = 0.0
        self.T_eq = self.delta_eq = self.T_raw = self.delta_raw = 0.0
        self.thrust_clipped = self.delta_clipped = False

    def as_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.__slots__}


class Controller(Protocol):
    name: str
    dt: float

    def reset(self) -> None: ...

    def step(self, t: float, state: list[float], ref: list[float]) -> tuple[float, float, Diagnostics]: ...

    def describe(self) -> dict[str, Any]: ...


class GuidedController:
    """What the controllers share: the control period, the nominal model of eq. (3), the actuator
    limits, the guidance law (4)-(9) and the diagnostics. Subclasses define reset() and step()."""

    name = "controller"

    def __init__(self, params: Any, dt: float, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ConfigError(f"controller period dt must be > 0 s, got {dt!r}")
        self.params = params
        self.dt = float(dt)
        self.model = model or VehicleModel()
        self.limits = limits or ActuatorLimits()
        self.guidance = Guidance(params.guidance)
        self.diag = Diagnostics()

    def record(self, ref: list[float], e_u: float, e_v: float, s1: float, s2: float, t_eq: float, d_eq: float,
               t_raw: float, d_raw: float, t_clip: int, d_clip: int) -> Diagnostics:
        """Fill the diagnostics of this step (guidance values are read from self.guidance)."""
        g, d = self.guidance, self.diag
        d.x_d, d.y_d, d.u_d, d.v_d = ref[0], ref[1], g.u_d, g.v_d
        d.x_e, d.y_e, d.e_u, d.e_v, d.s1, d.s2 = g.x_e, g.y_e, e_u, e_v, s1, s2
        d.T_eq, d.delta_eq, d.T_raw, d.delta_raw = t_eq, d_eq, t_raw, d_raw
        d.thrust_clipped, d.delta_clipped = t_clip != 0, d_clip != 0
        return d

    def describe(self) -> dict[str, Any]:
        return {"type": self.name, "dt": self.dt, **asdict(self.params), "model": asdict(self.model),
                "limits": asdict(self.limits)}


def sig(z: float, power: float) -> float:
    """sig^g(z) = sign(z)*|z|^g, the real odd power of SPEC's notation (never z**g on z < 0)."""
    return math.copysign(abs(z) ** power, z) if z != 0.0 else 0.0


def sign(z: float) -> float:
    return 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)


ALLOCATIONS = ("paper", "vectored", "heading")


def check_allocation(prefix: str, allocation: str) -> None:
    """Refuse an allocation name that `allocate` does not know, naming the key."""
    if allocation not in ALLOCATIONS:
        raise ConfigError(f"{prefix}.allocation must be one of {', '.join(ALLOCATIONS)}, got {allocation!r}")


def allocate(fx: float, fy: float, b_f: float, allocation: str, r: float = 0.0, bearing: float = 0.0,
             heading_gain: float = 1.0, yaw_damping: float = 0.2, turn_thrust: float = 0.5) -> tuple[float, float]:
    """(T, delta) for the body force (fx, fy) of (17)-(18).

    'paper' and 'vectored' (SPEC section 5 [choice]) meet b_f*T*cos(delta) = fx and
    b_f*T*sin(delta) = fy exactly: 'paper' keeps cos(delta) >= 0 and lets T be negative (the
    paper's arcsin branch); 'vectored' keeps T >= 0 with delta = atan2(fy, fx).

    'heading' [choice, vehicle mode] is for a craft whose thrust cannot reverse and whose rudder
    mostly turns it, where sway is not a channel of its own: the thrust is the surge force fx
    (never negative), plus up to `turn_thrust` N while the desired velocity lies behind the beam
    so the rudder has flow to turn with; the rudder turns the nose toward `bearing`, the
    direction of the desired velocity (u_d, v_d) in the body frame (positive delta turns the
    craft clockwise, SPEC section 1), with yaw-rate damping. fy is not used."""
    magnitude = math.hypot(fx, fy) / b_f
    if allocation == "vectored":
        return magnitude, math.atan2(fy, fx)
    if allocation == "heading":
        thrust = max(fx / b_f, 0.0) + turn_thrust * 0.5 * (1.0 - math.cos(bearing))
        return thrust, -heading_gain * bearing + yaw_damping * r
    if fx == 0.0:
        return magnitude, math.copysign(math.pi / 2, fy) if fy != 0.0 else 0.0
    return math.copysign(magnitude, fx), math.atan(fy / fx)
