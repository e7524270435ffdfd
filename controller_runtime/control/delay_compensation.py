"""Delay compensation for a loop closed over a link (a Smith predictor on the state).

Over MAVLink the state a controller gets is old, and not all of it equally (against ArduPilot
SITL: LOCAL_POSITION_NED's position 135 ms, ATTITUDE's yaw rate 50 ms, the EKF's heading and
velocity barely), and the command acts late (the rudder 45 ms after it is sent). A sliding-mode
law with sgm reaching terms that acts on that state limit-cycles. The predictor carries each
state component forward over its own horizon h_i = its age + the command's delay, with the
nominal model of eq. (3) driven by the commands sent in the last h_i seconds (those not yet seen
in it), in Smith's difference form:

    s_i(t + D_a) = s_i,measured + [m_i(H) - m_i(H - h_i)],   H = max h_i,

where m is eq. (3) integrated from the measured state over the commands of the last H seconds.
All horizons 0: the measured state as it is, as in `acv sim`, where nothing is delayed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated

import msgspec

from controller_runtime.control.notation import sign
from controller_runtime.control.vehicle_model import VehicleModel

MAX_DELAY_S = 1.0  # the longest age or command delay the state predictor takes
Delay = Annotated[float, msgspec.Meta(ge=0.0, le=MAX_DELAY_S)]


class StateAge(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How old each part of the state is when it reaches the controller [s] (position x, y;
    heading theta; velocity u, v; yaw rate r)."""

    position: Delay = 0.0  # s, x and y
    heading: Delay = 0.0  # s, theta
    velocity: Delay = 0.0  # s, u and v
    yaw_rate: Delay = 0.0  # s, r

    def horizons(self, command_delay: float) -> tuple[float, ...]:
        """The prediction horizon of each of (x, y, theta, u, v, r)."""
        p, h, v, r = self.position, self.heading, self.velocity, self.yaw_rate
        return tuple(age + command_delay for age in (p, p, h, v, v, r))


SUBSTEP_S = 0.005  # RK2 steps of the prediction: the craft's fastest mode (J / d_r) is 2 s


def eq3(md: VehicleModel, s: list[float], thrust: float, delta: float) -> list[float]:
    """The right-hand side of eq. (3), without disturbances."""
    _, _, th, u, v, r = s
    fx, fy = md.b_f * thrust * math.cos(delta), md.b_f * thrust * math.sin(delta)
    c, sn = math.cos(th), math.sin(th)
    return [c * u - sn * v, sn * u + c * v, r,
            (-md.d_us * sign(u) - md.d_u * u + fx) / md.m + v * r,
            (-md.d_vs * sign(v) - md.d_v * v + fy) / md.m - u * r,
            (-md.d_rs * sign(r) - md.d_r * r - md.a * fy) / md.J]


class StatePredictor:
    """Each state component (x, y, theta, u, v, r) carried forward over its horizon [s], with
    the commands of the last H = max(horizons) seconds (one per control period `dt`, the oldest
    for what of H is left)."""

    def __init__(self, model: VehicleModel, horizons: Sequence[float], dt: float) -> None:
        self.model, self.dt = model, float(dt)
        self.horizons = [float(h) for h in horizons]
        self.delay = max(self.horizons)
        self.n = math.ceil(self.delay / self.dt - 1e-9) if self.delay > 0.0 else 0
        self.history = [(0.0, 0.0)] * self.n  # commands, oldest first from `head`: rotated in place
        self.head = 0
        # the times along [0, H] where a component's window starts, each read once
        self.starts = sorted({self.delay - h for h in self.horizons})

    def reset(self) -> None:
        self.history[:] = [(0.0, 0.0)] * self.n
        self.head = 0

    def push(self, thrust: float, delta: float) -> None:
        """The command just sent (it replaces the oldest)."""
        if self.n:
            self.history[self.head] = (thrust, delta)
            self.head = (self.head + 1) % self.n

    def predict(self, state: list[float]) -> list[float]:
        """The state the command computed now will meet."""
        if not self.n:
            return state
        s, t, at = list(state), 0.0, {}
        first = self.delay - (self.n - 1) * self.dt  # the oldest command acts for the rest of H
        for k in range(self.n):
            thrust, delta = self.history[(self.head + k) % self.n]
            end = t + (first if k == 0 else self.dt)
            for mark in self.starts:  # stop where a component's window starts, and keep the state there
                if t <= mark < end and mark not in at:
                    s = self._advance(s, thrust, delta, mark - t)
                    t = mark
                    at[mark] = s
            s = self._advance(s, thrust, delta, end - t)
            t = end
        return [m + (s[i] - at.get(self.delay - h, s)[i]) for i, (m, h) in enumerate(zip(state, self.horizons,
                                                                                          strict=True))]

    def _advance(self, s: list[float], thrust: float, delta: float, span: float) -> list[float]:
        if span <= 0.0:
            return s
        steps = max(1, math.ceil(span / SUBSTEP_S - 1e-9))
        h = span / steps
        for _ in range(steps):
            k1 = eq3(self.model, s, thrust, delta)
            mid = [a + 0.5 * h * b for a, b in zip(s, k1, strict=True)]
            k2 = eq3(self.model, mid, thrust, delta)
            s = [a + h * b for a, b in zip(s, k2, strict=True)]
        return s
