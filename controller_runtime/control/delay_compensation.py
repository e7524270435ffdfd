"""Delay compensation for a loop closed over a link (a Smith predictor on the state).

Over MAVLink the state a controller gets is old (the autopilot's estimate, then the telemetry's
trip) and the command it sends acts later (the trip back, the autopilot's own loop): together the
loop delay D, ~0.1 s against ArduPilot SITL at 50 Hz. A sliding-mode law with sgm reaching terms
that acts on the old state limit-cycles. The predictor carries the measured state forward over D
with the nominal model of eq. (3), driven by the commands sent in the last D seconds (those not yet
seen in the measurement), so the law acts on the state its command will meet. D = 0: the
measured state as it is, as in `acv sim`, where nothing is delayed.
"""

from __future__ import annotations

import math

from controller_runtime.control.vehicle_model import VehicleModel

SUBSTEP_S = 0.005  # RK2 steps of the prediction: the craft's fastest mode (J / d_r) is 2 s


def _sign(z: float) -> float:
    return 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)


def eq3(md: VehicleModel, s: list[float], thrust: float, delta: float) -> list[float]:
    """The right-hand side of eq. (3), without disturbances."""
    _, _, th, u, v, r = s
    fx, fy = md.b_f * thrust * math.cos(delta), md.b_f * thrust * math.sin(delta)
    c, sn = math.cos(th), math.sin(th)
    return [c * u - sn * v, sn * u + c * v, r,
            (-md.d_us * _sign(u) - md.d_u * u + fx) / md.m + v * r,
            (-md.d_vs * _sign(v) - md.d_v * v + fy) / md.m - u * r,
            (-md.d_rs * _sign(r) - md.d_r * r - md.a * fy) / md.J]


class StatePredictor:
    """The measured state carried forward over `delay` seconds with the commands of the last
    `delay` seconds (one per control period `dt`, the oldest for what of it is left)."""

    def __init__(self, model: VehicleModel, delay: float, dt: float) -> None:
        self.model, self.delay, self.dt = model, float(delay), float(dt)
        self.n = math.ceil(self.delay / self.dt - 1e-9) if self.delay > 0.0 else 0
        self.history = [(0.0, 0.0)] * self.n  # commands, oldest first: preallocated, rotated in place
        self.head = 0  # index of the oldest

    def reset(self) -> None:
        self.history[:] = [(0.0, 0.0)] * self.n
        self.head = 0

    def push(self, thrust: float, delta: float) -> None:
        """The command just sent (it replaces the oldest)."""
        if self.n:
            self.history[self.head] = (thrust, delta)
            self.head = (self.head + 1) % self.n

    def predict(self, state: list[float]) -> list[float]:
        """The state `delay` seconds after the measured one."""
        if not self.n:
            return state
        s = list(state)
        first = self.delay - (self.n - 1) * self.dt  # the oldest command acts for the rest of D
        for k in range(self.n):
            thrust, delta = self.history[(self.head + k) % self.n]
            span = first if k == 0 else self.dt
            steps = max(1, math.ceil(span / SUBSTEP_S - 1e-9))
            h = span / steps
            for _ in range(steps):
                s = self._rk2(s, thrust, delta, h)
        return s

    def _rk2(self, s: list[float], thrust: float, delta: float, h: float) -> list[float]:
        k1 = eq3(self.model, s, thrust, delta)
        mid = [a + 0.5 * h * b for a, b in zip(s, k1, strict=True)]
        k2 = eq3(self.model, mid, thrust, delta)
        return [a + h * b for a, b in zip(s, k2, strict=True)]
