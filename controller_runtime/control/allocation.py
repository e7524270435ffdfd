"""Allocation of the body forces (F_x, F_y) of (17)-(18) to thrust and rudder (docs/spec.md §5).

- 'paper' [choice]: meets b_f T cos(delta) = F_x and b_f T sin(delta) = F_y exactly with
  cos(delta) >= 0 and T signed (the paper's arcsin branch): delta = atan(F_y/F_x).
- 'vectored': the same two equations with T >= 0 and delta = atan2(F_y, F_x).
- 'heading' [choice, vehicle mode]: for a craft whose thrust cannot reverse and whose rudder
  mostly turns it, where sway is not a channel of its own: the thrust is the surge force
  (never negative), plus up to `turn_thrust` N while the desired velocity lies behind the beam
  so the rudder has flow to turn with; the rudder turns the nose toward `bearing`, the
  direction of the desired velocity in the body frame (positive delta turns the craft
  clockwise, docs/spec.md §1), with yaw-rate damping. F_y is not used."""

from __future__ import annotations

import math

ALLOCATIONS = ("paper", "vectored", "heading")


def allocate_paper(fx: float, fy: float, b_f: float) -> tuple[float, float]:
    magnitude = math.hypot(fx, fy) / b_f
    if fx == 0.0:
        return magnitude, math.copysign(math.pi / 2, fy) if fy != 0.0 else 0.0
    return math.copysign(magnitude, fx), math.atan(fy / fx)


def allocate_vectored(fx: float, fy: float, b_f: float) -> tuple[float, float]:
    return math.hypot(fx, fy) / b_f, math.atan2(fy, fx)


def allocate_heading(fx: float, b_f: float, r: float, bearing: float, heading_gain: float, yaw_damping: float,
                     turn_thrust: float) -> tuple[float, float]:
    thrust = max(fx / b_f, 0.0) + turn_thrust * 0.5 * (1.0 - math.cos(bearing))
    return thrust, -heading_gain * bearing + yaw_damping * r
