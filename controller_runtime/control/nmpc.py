"""Nonlinear model predictive control on eq. (3): the baseline the field compares a tracking
controller with. Direct multiple shooting (CasADi, IPOPT) over a horizon of `horizon` seconds
in intervals of `interval`, each control held over its interval, eq. (3) of the nominal model
integrated by RK4 (control.eq3_casadi), the limits 0 <= T <= T_max, |delta| <= delta_max as
constraints, the reference previewed over the whole horizon, warm-started from the last plan
shifted by one interval.

Cost, per interval of length h (p the position, v = R(theta) (u, v) the world velocity):

    J = sum_k h [ w_p (|p_k - p_d,k|^2 + w_v |v_k - v_d,k|^2) + w_T T_k^2 ] + w_du sum_k |u_k - u_k-1|^2

The plan is solved at each interval's start and its first control held until the next: as a
task of its own in `acv sim` (runtime.cosim puts `plan` in the task table at the plan's rate,
budget one interval, its solve time counted like any task's), or from `step` when no task runs
it (`acv hil`, `acv replay --verify`), so each caller gets the same commands. docs/nmpc.md says
why the horizon is 8 s and what each weight does.
"""

from __future__ import annotations

import math
import time

import numpy as np

from controller_runtime.control.delay_compensation import StatePredictor
from controller_runtime.control.eq3_casadi import rk4_interval
from controller_runtime.control.interface import Diagnostics
from controller_runtime.control.nmpc_params import NMPCParams
from controller_runtime.control.references import REF_SIZE, Reference
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel
from controller_runtime.control.velocity_trim import VelocityTrim
from controller_runtime.errors import ConfigError


def import_casadi():
    try:
        import casadi
    except ImportError:
        raise ConfigError('controller.type = "nmpc" and the FxTSMC\'s feedforward need CasADi, a dependency of '
                          'acv-cosim: pip install "casadi>=3.6"') from None
    return casadi


class Plan:
    """A solved plan: from the state at `t`, flown from `ready`; X the states at the interval
    boundaries, U the controls of the intervals."""

    __slots__ = ("U", "X", "arrived", "ready", "t")

    def __init__(self, t: float, ready: float, X: np.ndarray, U: np.ndarray) -> None:
        self.t, self.ready, self.X, self.U, self.arrived = t, ready, X, U, ready


class NMPC:
    """The NMPC (module docstring) behind the Controller interface. `plan(t, state)` solves;
    `step` flies the newest plan that is ready, at the interval its time falls in, and solves
    first when a plan is due and no planner of its own runs (`planner`: where plans come from
    instead, runtime.planner's process on the wall clock). A plan older than the horizon, or
    none yet, gives the safe law: no thrust, rudder centred (the craft coasts to rest)."""

    name = "nmpc"

    def __init__(self, params: NMPCParams | None, dt: float, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None, reference: Reference | None = None) -> None:
        if reference is None:
            raise ValueError("the NMPC previews the reference: it needs one")
        self.params = p = params or NMPCParams()
        self.dt = float(dt)
        self.model = model or VehicleModel()
        self.limits = limits or ActuatorLimits(enabled=True)
        self.reference = reference
        self.n = p.intervals
        self.plan_period = p.interval
        self._ca = import_casadi()
        self._built = False  # the solver, built at the first plan: a follower of a planner process never needs it
        self._sample = [0.0] * REF_SIZE
        self._preview = np.zeros((4, self.n + 1))
        self.diag = Diagnostics()
        self.planner = None  # runtime.planner.PlannerProcess, or None: plans solved here
        self.predictor = StatePredictor(self.model, p.state_age.horizons(p.command_delay), dt)
        self.trim = (VelocityTrim(p.velocity_trim, max(0.0, p.state_age.position - p.state_age.velocity), dt)
                     if p.velocity_trim > 0.0 else None)
        self.reset()

    def _build(self):
        ca, p, n, lim = self._ca, self.params, self.n, self.limits
        interval = rk4_interval(ca, self.model, p.interval, p.substeps, p.sign_smoothing)
        opti = ca.Opti()
        X, U = opti.variable(6, n + 1), opti.variable(2, n)
        x0, ref, u_prev, w = opti.parameter(6), opti.parameter(4, n + 1), opti.parameter(2), opti.parameter(3)
        opti.subject_to(X[:, 1:] == interval.map(n)(X[:, :n], U, ca.repmat(w, 1, n)))
        opti.subject_to(X[:, 0] == x0)
        opti.subject_to(opti.bounded(0.0, U[0, :], lim.T_max))
        opti.subject_to(opti.bounded(-lim.delta_max, U[1, :], lim.delta_max))
        th = X[2, 1:]
        vx = ca.cos(th) * X[3, 1:] - ca.sin(th) * X[4, 1:]
        vy = ca.sin(th) * X[3, 1:] + ca.cos(th) * X[4, 1:]
        e_pos = ca.sumsqr(X[0:2, 1:] - ref[0:2, 1:])
        e_vel = ca.sumsqr(ca.vertcat(vx, vy) - ref[2:4, 1:])
        du = ca.horzcat(U[:, 0] - u_prev, U[:, 1:] - U[:, :-1])
        h = p.interval
        tracking = p.position_weight * (e_pos + p.velocity_weight * e_vel)
        opti.minimize(h * (tracking + p.thrust_weight * ca.sumsqr(U[0, :])) + p.rate_weight * ca.sumsqr(du))
        solvers = []
        for max_iter in (p.max_iter, p.cold_max_iter):  # warm-started, and from the reference
            opti.solver("ipopt", {"print_time": False, "expand": True, "error_on_fail": False},
                        {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-6, "acceptable_tol": 1e-4,
                         "mu_strategy": "adaptive"})
            solvers.append(opti.to_function("nmpc", [x0, ref, u_prev, w, X, U], [X, U, opti.f]))
        return solvers, interval

    def reset(self) -> None:
        self.t_next = -math.inf  # when the next plan is due
        self.t_plan = 0.0
        self.X: np.ndarray | None = None  # the plan: states at the interval boundaries, controls
        self.U: np.ndarray | None = None
        self.command = (0.0, 0.0)
        self.disturbance = np.zeros(3)
        self._start: np.ndarray | None = None  # the state the plan started from
        self.solves = self.failures = self.iterations_max = self.rescues = 0
        self.solve_ns_total = self.solve_ns_max = 0
        self.pending: Plan | None = None  # the newest solved plan
        self.flown: Plan | None = None  # the plan the commands come from
        self.plans_flown = self.late_plans = self.fallback_ticks = 0
        self.age_max = self.age_total = 0.0
        self.age_ticks = 0
        self.predictor.reset()
        if self.trim is not None:
            self.trim.reset()
        self._trim_t, self._trimmed = math.nan, [0.0] * 6

    def _fill_preview(self, t: float) -> None:
        out, h = self._sample, self.params.interval
        for k in range(self.n + 1):
            self.reference.sample(t + k * h, out)
            self._preview[:, k] = out[:4]

    def _cold_guess(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reference itself: its course as the heading, its speed, its turn rate; the thrust
        that holds that speed against the drag."""
        r, md = self._preview, self.model
        heading = np.unwrap(np.arctan2(r[3], r[2]))
        heading += round((state[2] - heading[0]) / (2 * math.pi)) * 2 * math.pi
        speed = np.hypot(r[2], r[3])
        xs = np.vstack([r[0], r[1], heading, speed, np.zeros_like(speed), np.gradient(heading, self.params.interval)])
        xs[:, 0] = state
        thrust = np.clip(md.d_u * speed[:-1] + md.d_us, 0.0, self.limits.T_max)
        return xs, np.vstack([thrust, np.zeros(self.n)])

    def _build_solver(self) -> None:
        """The solver's functions, built at the first plan: a follower of a planner process never plans."""
        p = self.params
        (self._warm, self._cold), self._one = self._build()
        self._lead = (rk4_interval(self._ca, self.model, p.plan_budget, p.substeps, p.sign_smoothing)
                      if p.plan_budget > 0 else None)  # the state at the end of the solve's budget
        self._built = True

    def _observe(self, state: np.ndarray) -> None:
        """The disturbance estimate moved toward what the last interval's prediction missed:
        eq. (3)'s velocity rows solved for (F_wu, F_wv, M_wr)."""
        gain = self.params.observer_gain
        if gain <= 0.0 or self._start is None:
            return
        predicted = np.asarray(self._one(self._start, self.command, self.disturbance)).ravel()
        md = self.model
        miss = (state[3:6] - predicted[3:6]) / self.params.interval * np.array([md.m, md.m, md.J])
        self.disturbance = self.disturbance + gain * miss

    def _solve(self, solver, x0: np.ndarray, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        t0 = time.perf_counter_ns()
        X, U, cost = solver(x0, self._preview, np.array(self.command), self.disturbance, xs, us)
        spent = time.perf_counter_ns() - t0
        stats = solver.stats()
        self.solves += 1
        self.solve_ns_total += spent
        self.solve_ns_max = max(self.solve_ns_max, spent)
        self.iterations_max = max(self.iterations_max, int(stats.get("iter_count", 0)))
        if not stats.get("success", False):
            self.failures += 1
        return np.array(X), np.array(U), float(cost)

    def plan(self, t: float, state) -> None:
        """Solve the plan from the state at t; with a plan_budget, from the state eq. (3) predicts
        at t + plan_budget under the command flown now, the plan starting there (the solve's time
        is not lost from its first interval)."""
        if not self._built:
            self._build_solver()
        measured = np.array(state[:6], dtype=float)
        self._observe(measured)
        budget = self.params.plan_budget
        x0 = np.asarray(self._lead(measured, self.command, self.disturbance)).ravel() if budget > 0 else measured
        self._fill_preview(t + budget)
        if self.X is None:
            xs, us = self._cold_guess(x0)
            X, U, cost = self._solve(self._cold, x0, xs, us)
        else:
            xs, us = np.hstack([self.X[:, 1:], self.X[:, -1:]]), np.hstack([self.U[:, 1:], self.U[:, -1:]])
            # the heading on the warm start's branch: an autopilot reports it in [-pi, pi], and a jump of
            # 2 pi against the shifted plan would be planned as a whole turn to unwind
            x0[2] = xs[2, 0] + math.remainder(x0[2] - xs[2, 0], 2 * math.pi)
            xs[:, 0] = x0
            X, U, cost = self._solve(self._warm, x0, xs, us)
        terminal = math.hypot(X[0, -1] - self._preview[0, -1], X[1, -1] - self._preview[1, -1])
        if not terminal <= self.params.rescue_distance:  # the warm start's basin gave up on the path
            cold = self._cold_guess(x0)
            X2, U2, cost2 = self._solve(self._cold, x0, *cold)
            self.rescues += 1
            if cost2 < cost or not math.isfinite(cost):
                X, U, xs, us = X2, U2, *cold
        if np.isfinite(X).all() and np.isfinite(U).all():
            self.X, self.U = X, U
        elif self.X is not None:  # a failed solve that left nothing usable: the last plan, shifted
            self.X, self.U = xs, us
        else:
            self.X, self.U = xs, np.zeros_like(us)
        thrust, delta, _, _ = self.limits.apply(float(self.U[0, 0]), float(self.U[1, 0]))
        self.command = (thrust, delta)
        self._start = measured
        self.t_plan, self.t_next = t, t + self.params.interval
        self.pending = Plan(t + budget, t + budget, self.X.copy(), self.U.copy())

    def planning_state(self, t: float, measured: list[float]) -> list[float]:
        """The state a plan starts from at t: its velocity trimmed (velocity trim), then carried over
        the link's delays (as measured without either). The trim moves once a tick: a plan task and
        the control task of one tick get the same state."""
        if self.trim is not None:
            if t != self._trim_t:
                self._trimmed, self._trim_t = self.trim.correct(list(measured[:6])), t
            measured = self._trimmed
        return self.predictor.predict(measured)

    def step(self, t: float, measured: list[float], ref: list[float]) -> tuple[float, float, Diagnostics]:
        eps = 1e-9 * max(1.0, abs(t))
        state = self.planning_state(t, measured)
        if self.planner is not None:  # the state and the command flown, for the planner's next solve
            self.planner.publish_state(t, state, self.command)
        elif t >= self.t_next - eps:
            self.plan(t, state)
        newest = self.pending if self.planner is None else self.planner.latest(t)
        if newest is not None and t >= newest.ready - eps and (self.flown is None or newest.t > self.flown.t):
            self.flown = newest
            self.plans_flown += 1
            self.late_plans += self.planner is not None and self.planner.was_late(newest)
        f = self.flown
        if f is None or t - f.t >= self.params.horizon - eps:  # nothing to fly: the safe law
            self.fallback_ticks += 1
            self.command, f = (0.0, 0.0), None
            into, j = 0.0, 0
        else:
            age = t - f.t
            self.age_total += age
            self.age_ticks += 1
            self.age_max = max(self.age_max, age)
            into = age / self.params.interval  # intervals into the plan
            j = min(int(into + 1e-9), self.n - 1)
            thrust, delta, _, _ = self.limits.apply(float(f.U[0, j]), float(f.U[1, j]))
            self.command = (thrust, delta)
        thrust, delta = self.command
        self.predictor.push(thrust, delta)
        return thrust, delta, self._record(measured, ref, f, into, j)

    def _record(self, state: list[float], ref: list[float], f: Plan | None, into: float, j: int) -> Diagnostics:
        """The flown plan's state now (interpolated between the nodes of interval j, `into`
        intervals into the plan) as the desired one: u_d, v_d, heading_d; e_u, e_v, e_heading the errors to it, s1 the
        position's distance from it and s2 the yaw rate's error to it (what the plan expected
        against what came). `f` None: the safe law, nothing planned to compare with."""
        d, lim = self.diag, self.limits
        x, y, theta, u, v, r = state[:6]
        d.x_d, d.y_d, d.x_e, d.y_e = ref[0], ref[1], x - ref[0], y - ref[1]
        if f is None:
            d.u_d = d.v_d = d.heading_d = d.e_u = d.e_v = d.s1 = d.s2 = d.e_heading = d.T_raw = d.delta_raw = 0.0
            d.thrust_clipped = d.delta_clipped = False
            return d
        a = min(max(into - j, 0.0), 1.0)
        want = (1.0 - a) * f.X[:, j] + a * f.X[:, j + 1]
        d.u_d, d.v_d, d.heading_d = float(want[3]), float(want[4]), float(want[2])
        d.e_u, d.e_v = u - d.u_d, v - d.v_d
        d.s1, d.s2 = math.hypot(x - want[0], y - want[1]), r - float(want[5])
        d.e_heading = math.remainder(theta - d.heading_d, 2 * math.pi)
        d.T_raw, d.delta_raw = float(f.U[0, j]), float(f.U[1, j])
        thrust, delta = self.command
        d.thrust_clipped = thrust <= 0.0 or thrust >= lim.T_max
        d.delta_clipped = abs(delta) >= lim.delta_max
        return d

    def report(self) -> dict[str, float]:
        """The solver's counters, for the run's result."""
        counts = self.planner.counts() if self.planner is not None else {
            "solves": self.solves, "failures": self.failures, "iterations_max": self.iterations_max,
            "rescues": self.rescues, "solve_ns_total": self.solve_ns_total, "solve_ns_max": self.solve_ns_max,
            "overruns": 0}
        mean = counts["solve_ns_total"] / counts["solves"] / 1e3 if counts["solves"] else 0.0
        return {"nmpc_solves": counts["solves"], "nmpc_failed_solves": counts["failures"],
                "nmpc_iterations_max": counts["iterations_max"], "nmpc_rescues": counts["rescues"],
                "nmpc_solve_mean_us": mean, "nmpc_solve_max_us": counts["solve_ns_max"] / 1e3,
                "nmpc_plan_budget_s": self.params.plan_budget, "nmpc_plans_flown": self.plans_flown,
                "nmpc_late_plans": self.late_plans, "nmpc_planner_overruns": counts["overruns"],
                "nmpc_fallback_ticks": self.fallback_ticks, "nmpc_plan_age_max_s": self.age_max,
                "nmpc_plan_age_mean_s": self.age_total / self.age_ticks if self.age_ticks else 0.0}
