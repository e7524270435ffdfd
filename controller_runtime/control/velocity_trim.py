"""The measured velocity trimmed to the measured position's own rate (docs/vehicle_controller.md,
the velocity trim). Over a link the velocity and the position come from an estimator that need not keep them
consistent: ArduPilot's EKF3 in SITL reports the speed 9 % low and turned 3.3 deg while its own
positions advance at the true speed. A controller that believes the velocity acts on an error
that is not there. The trim is a second-order complementary observer of the position, driven by the
measured velocity plus a bias b kept in the body frame (in a steady turn a speed that is off by a
factor is a constant there):

    p^' = R(theta) (v_body + b) + k1 (p - p^(t - a)),    b' = k2 R(theta)' (p - p^(t - a)),

with k1 = 2/T, k2 = 1/T^2 (critically damped, T = velocity_trim), `a` the position's age less
the velocity's (the position is compared with the estimate of its own time). Over times longer
than T the velocity the controller gets is the position's rate; over shorter ones, the measured
velocity's own detail. Where the two agree, as in `acv sim`, b stays at zero."""

from __future__ import annotations

import math


class VelocityTrim:
    """Corrects (u, v) of each state; `time_s` is T, `position_age` [s] is a, `dt` the period."""

    def __init__(self, time_s: float, position_age: float, dt: float) -> None:
        self.k1, self.k2, self.dt = 2.0 / time_s, 1.0 / (time_s * time_s), dt
        steps = max(0.0, position_age / dt)
        self.lag = math.ceil(steps - 1e-9)  # periods of p^ kept; p^ of the position's time between the two oldest
        self.frac = self.lag - steps
        self.reset()

    def reset(self) -> None:
        self.bias = [0.0, 0.0]  # body frame: surge, sway [m/s]
        self.estimate: list[float] | None = None  # p^ now
        self.rate = (0.0, 0.0)  # the world velocity of the last period
        self.past: list[tuple[float, float]] = []  # p^ of the last `lag` periods, a ring from `head`
        self.head = 0

    def correct(self, state: list[float]) -> list[float]:
        """The state with its velocity trimmed; the position, heading and yaw rate as measured."""
        x, y, theta, u, v, r = state
        c, s = math.cos(theta), math.sin(theta)
        if self.estimate is None:
            self.estimate = [x, y]
            self.past = [(x, y)] * self.lag
            self.rate = (c * u - s * v, s * u + c * v)
        p = self.estimate
        then = (p[0], p[1])  # p^ as of the position's time
        if self.lag:
            old = self.past[self.head]
            newer = self.past[(self.head + 1) % self.lag] if self.lag > 1 else then
            then = (old[0] + self.frac * (newer[0] - old[0]), old[1] + self.frac * (newer[1] - old[1]))
        ex, ey = x - then[0], y - then[1]
        dt, b = self.dt, self.bias
        b[0] += dt * self.k2 * (c * ex + s * ey)
        b[1] += dt * self.k2 * (-s * ex + c * ey)
        uc, vc = u + b[0], v + b[1]
        if self.lag:
            self.past[self.head] = (p[0], p[1])
            self.head = (self.head + 1) % self.lag
        vx, vy = c * uc - s * vc, s * uc + c * vc
        p[0] += dt * (1.5 * vx - 0.5 * self.rate[0] + self.k1 * ex)  # Adams-Bashforth 2: over the next period,
        p[1] += dt * (1.5 * vy - 0.5 * self.rate[1] + self.k1 * ey)  # with no half-period lag in a turn
        self.rate = (vx, vy)
        return [x, y, theta, uc, vc, r]
