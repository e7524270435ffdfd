"""The closed loop's control tick, one code path for every caller: `acv sim` and `acv sweep`
(the plant FMU gives the state), `acv hil` (the vehicle's telemetry gives it) and
`acv replay --verify` (the log gives it). Each tick: sample the reference, step the
controller, bound the command where a link carries it, check it, fill the log row."""

from __future__ import annotations

import math
from collections.abc import Sequence

from controller_runtime.control import STATE_NAMES, Diagnostics, bound_command
from controller_runtime.errors import DivergenceError
from controller_runtime.scenario import Scenario
from controller_runtime.scenario.schema import DivergenceLimits


def check_state(k: int, t: float, out: Sequence[float], limits: DivergenceLimits) -> None:
    """Divergence of the plant: a non-finite or runaway state stops the run, naming tick and signal.
    (The fast path is one chained comparison, which NaN fails like any runaway value.)"""
    p, s = limits.max_position, limits.max_speed
    if (abs(out[0]) <= p and abs(out[1]) <= p and abs(out[3]) <= s and abs(out[4]) <= s
            and abs(out[5]) <= limits.max_yaw_rate and abs(out[2]) < math.inf):
        return
    bounds = (p, p, math.inf, s, s, limits.max_yaw_rate)
    for name, value, bound in zip(STATE_NAMES, out[:6], bounds, strict=True):
        if not math.isfinite(value) or abs(value) > bound:
            raise DivergenceError(f"tick {k} (t = {t:.3f} s): plant state {name} = {value:.6g} "
                                  f"{'is not finite' if not math.isfinite(value) else f'beyond {bound:g}'}")


def check_command(k: int, t: float, thrust: float, delta: float, limits: DivergenceLimits) -> None:
    if abs(thrust) <= limits.max_thrust and abs(delta) < math.inf:
        return
    for name, value, bound in (("thrust", thrust, limits.max_thrust), ("delta", delta, math.inf)):
        if not math.isfinite(value) or abs(value) > bound:
            raise DivergenceError(f"tick {k} (t = {t:.3f} s): command {name} = {value:.6g} "
                                  f"{'is not finite' if not math.isfinite(value) else f'beyond {bound:g}'}")


class Prbs:
    """The scenario's [excitation]: +-amplitude on thrust and rudder, a seeded draw each `hold`
    seconds (drawn once, for the whole run), the sums clipped to the actuator limits; the thrust
    cut to 0 in the last `coast` seconds of every `coast_every` (a coast-down)."""

    def __init__(self, scenario: Scenario) -> None:
        import random

        e = scenario.config.excitation
        self.hold, self.thrust, self.rudder, self.limits = e.hold, e.thrust, e.rudder, scenario.limits
        self.coast, self.coast_every = e.coast, e.coast_every
        draw = random.Random(e.seed)
        n = int(scenario.duration / e.hold) + 2
        self.signs = [(draw.choice((-1.0, 1.0)), draw.choice((-1.0, 1.0))) for _ in range(n)]

    def add(self, t: float, thrust: float, delta: float) -> tuple[float, float]:
        st, sd = self.signs[min(int(t / self.hold), len(self.signs) - 1)]
        thrust, delta = thrust + st * self.thrust, delta + sd * self.rudder
        if self.coast > 0 and t % self.coast_every >= self.coast_every - self.coast:
            thrust = 0.0
        if self.limits.enabled:
            thrust = min(max(thrust, 0.0), self.limits.T_max)
            delta = min(max(delta, -self.limits.delta_max), self.limits.delta_max)
        return thrust, delta


class ClosedLoop:
    """The controller and reference of a scenario, with preallocated buffers. `bound` is the
    (T_max, delta_max) of a link that carries the commands (HIL), applied after the controller."""

    def __init__(self, scenario: Scenario, bound: tuple[float, float] | None = None) -> None:
        self.controller = scenario.build_controller()
        self.reference = scenario.build_reference()
        self.divergence = scenario.divergence
        self.bound = bound
        self.excitation = Prbs(scenario) if scenario.config.excitation.active() else None
        self.ref = [0.0] * 6
        self.state = [0.0] * 6

    def reset(self) -> None:
        self.controller.reset()

    def command(self, tick: int, t: float, state: Sequence[float]) -> tuple[float, float, Diagnostics]:
        """(T, delta, diagnostics) for the state at time t; DivergenceError if it is not finite
        or runs away (ArithmeticError from a runaway error's powers is reported the same way)."""
        self.state[:] = state
        self.reference.sample(t, self.ref)
        try:
            thrust, delta, d = self.controller.step(t, self.state, self.ref)
        except ArithmeticError as exc:
            raise DivergenceError(f"tick {tick} (t = {t:.3f} s): controller arithmetic failed ({exc})") from None
        check_command(tick, t, thrust, delta, self.divergence)
        if self.excitation is not None:
            thrust, delta = self.excitation.add(t, thrust, delta)
        if self.bound is not None:
            thrust, delta = bound_command(thrust, delta, *self.bound)
        return thrust, delta, d

    def plan(self, tick: int, t: float, state: Sequence[float]) -> None:
        """A planning controller's solve (the NMPC's), run as a task of its own."""
        self.state[:] = state
        try:
            self.controller.plan(t, self.controller.planning_state(t, self.state))
        except ArithmeticError as exc:
            raise DivergenceError(f"tick {tick} (t = {t:.3f} s): the controller's plan failed ({exc})") from None

    def fill_row(self, row: list[float], t: float, d: Diagnostics, thrust: float, delta: float) -> None:
        """The tick's log row (log.messages.TICK_FIELDS) but for lateness and compute time."""
        row[0] = t
        row[1:7] = self.state
        row[7], row[8], row[9], row[10] = d.x_d, d.y_d, d.u_d, d.v_d
        row[11], row[12], row[13], row[14] = d.x_e, d.y_e, d.e_u, d.e_v
        row[15], row[16], row[17], row[18] = d.s1, d.s2, d.heading_d, d.e_heading
        row[19], row[20] = thrust, delta
