"""A fixed-time terminal sliding mode controller for the craft as it is: one fan whose thrust
cannot reverse (0 <= T <= T_max), one rudder (|delta| <= delta_max), the heading controlled.
The paper's structure (guidance -> velocity errors -> surfaces (12) -> reaching law (13) ->
equivalent control from eq. (3) -> sgm reaching terms (19)-(21)) on what the craft has: a
hovercraft moves by pointing its thrust, so, as in Aguiar, Cremean & Hespanha ("Position
tracking for a nonlinear underactuated hovercraft", IEEE CDC 2003), the force the translation
needs is made by turning the nose toward it. docs/vehicle_controller.md writes it all out.

- guidance: constant bearing (control.constant_bearing): v_d, its derivative, and from
  them the paper's u_d, v_d (eqs. 6-7) and their derivatives.
- translation surface: the velocity error e = (u - u_d, v - v_d) and S = e + int g(e), eq. (12)
  with g applied to the vector's length (radial, so it does not depend on the frame), the
  integral kept in the body frame (what it learns, a steady side force, is body-fixed); the
  force that makes dS/dt = -g(S) (13) on eq. (3)'s nominal model, in the world frame:
      F = m a_d - m R(theta) (g(e) + g(S) + (k_T/m) sgm(|S|) S/|S|) + R(theta) (drag - d^)
  with d^ the disturbance observer's estimate of (F_wu, F_wv).
- heading law: psi_d, the direction of F_h = F_ff + w (F - F_ff), F_ff the force holding v_d
  takes (m a_d plus the drag at v_d, less d^) and w = heading_feedback, with its along-course
  part at least forward_force (the nose never turns back to brake: the fan cannot); through a
  second-order command filter (Farrell et al., IEEE TAC 2009); a fixed-time kinematic law
  r_d = psi_f_dot - g_psi(e_psi), e_psi = wrap(theta - psi_f), bounded by max_yaw_rate; and a
  sliding surface on the yaw rate, S2 = e_r + int g(e_r), e_r = r - r_d, whose equivalent control
  from eq. (3) with (13) and the reaching term is
      M_z = d_rs sign r + d_r r - M^ + J r_d_dot - J (g(e_r) + g(S2)) - k_M sgm(S2),
  made by the rudder: -a b_f T sin(delta) = M_z.
- allocation: thrust and rudder within the limits by construction: T cos(delta) = F . (cos theta,
  sin theta) / b_f, delta = asin(-M_z / (a b_f T)) clipped to delta_max; the rudder turns the
  craft only while the fan blows, so T may rise to what a turn needs, up to steerage_thrust.
- Anti-windup: an integral is held while its actuator is at a limit and integrating would push
  it further.
- centre of percussion (control_point): the guidance and the translation surface on the point
  J/(m a) ahead of the centre of mass, where the rudder's side force and its torque cancel (control.percussion_point).
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec

from controller_runtime.control.constant_bearing import BearingGains, ConstantBearingGuidance
from controller_runtime.control.constraints import NonNegative, Positive, PositiveInt, check_exponents
from controller_runtime.control.delay_compensation import Delay, StateAge, StatePredictor
from controller_runtime.control.interface import Diagnostics, GuidedController
from controller_runtime.control.notation import sgm, sign
from controller_runtime.control.percussion_point import PercussionPoint
from controller_runtime.control.references import Reference
from controller_runtime.control.surfaces import FixedTimeLaw
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel
from controller_runtime.control.velocity_trim import VelocityTrim
from controller_runtime.control.virtual_craft import virtual_craft

TWO_PI = 2.0 * math.pi


class UnderactuatedParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="type",
                          tag="underactuated_fxtsmc"):
    """Exponents m/n > 1, 1/2 < p/q < 1 as in Table 2, shared by every fixed-time law; alpha,
    beta of the surfaces (12)-(13) (translation and yaw rate); alpha_psi, beta_psi of the heading
    law; k_T [N], k_M [N m] the reaching gains (19)-(20) as force and torque; gamma, sigma of sgm
    (21); max_yaw_rate [rad/s]; steerage_thrust [N]; heading_eps [rad]: below it the heading
    law's slope (infinite at 0 for the p/q power) stops growing; forward_force [N];
    heading_bandwidth [rad/s] of the command filter; heading_feedback, the share w of the
    translation's feedback the nose turns for; observer_time [s] (0: no disturbance observer);
    command_delay [s], from a command sent to the actuator, and state_age [s] of each part of the
    state, over a link: each is predicted over its age plus the command's delay
    (delay_compensation: the delay predictor; all 0: acted on as measured); feedforward: the virtual craft's
    path, heading, yaw rate and yaw acceleration fed forward (control.virtual_craft);
    coulomb_smoothing [m/s, rad/s]: the Coulomb terms' sign taken as tanh(z / this) (0: the
    sign itself); velocity_trim [s]: the measured velocity trimmed to the measured position's
    rate over this time (control.velocity_trim; 0: as measured); control_point: how far
    ahead of the centre of mass the point the translation tracks is, in units of J/(m a) (1: the
    rudder's centre of percussion, 0: the centre of mass; control.percussion_point), and
    sideslip_time [s], the lag of the sideslip that point's reference turns with."""

    p: PositiveInt = 2  # p/q in (1/2, 1)
    q: PositiveInt = 3
    m: PositiveInt = 3  # m/n > 1
    n: PositiveInt = 2
    alpha: Positive = 0.3  # of the surfaces (12)-(13)
    beta: Positive = 0.1  # of the surfaces (12)-(13)
    alpha_psi: Positive = 0.5  # of the heading law
    beta_psi: Positive = 1.5  # of the heading law
    k_T: NonNegative = 0.05  # N, reaching force (19)
    k_M: NonNegative = 0.002  # N m, reaching torque (20)
    gamma: Positive = 10.0  # of sgm (21)
    sigma: Positive = 1.0  # of sgm (21)
    max_yaw_rate: Positive = 1.5  # rad/s
    steerage_thrust: NonNegative = 0.05  # N, kept for the rudder to bite
    heading_eps: Positive = 0.01  # rad
    forward_force: Positive = 0.02  # N
    heading_bandwidth: Annotated[float, msgspec.Meta(gt=0.0, le=1e3)] = 2.0  # rad/s; per period: Scenario
    observer_time: NonNegative = 0.3  # s, the disturbance observer's (0: none)
    heading_feedback: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.3  # the share of the feedback turned for
    feedforward: bool = False  # the virtual craft's path fed forward (control.virtual_craft)
    coulomb_smoothing: NonNegative = 0.0  # m/s, rad/s: tanh(z / this) for the sign (0: sign)
    command_delay: Delay = 0.0  # s, from a command sent to the actuator
    velocity_trim: Annotated[float, msgspec.Meta(ge=0.0, le=1e3)] = 0.0  # s; 0 or >= 4 periods: Scenario
    control_point: Annotated[float, msgspec.Meta(ge=0.0, le=2.0)] = 0.0  # in J/(m a) ahead of the centre of mass
    sideslip_time: Positive = 40.0  # s
    state_age: StateAge = msgspec.field(default_factory=StateAge)
    guidance: BearingGains = msgspec.field(default_factory=BearingGains)

    def __post_init__(self) -> None:
        check_exponents(self.p, self.q, self.m, self.n)


def wrap(angle: float) -> float:
    """The angle in [-pi, pi)."""
    return angle - TWO_PI * math.floor((angle + math.pi) / TWO_PI)


class UnderactuatedFxTSMC(GuidedController):
    """The controller of vehicle mode (module docstring: guidance, translation surface, heading law,
    allocation). Logged as the paper's controller is, but s2 is the yaw-rate surface and heading_d,
    e_heading the heading loop's."""

    name = "underactuated_fxtsmc"

    def __init__(self, params: UnderactuatedParams | None = None, dt: float = 1e-3, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None, reference: Reference | None = None,
                 duration: float | None = None) -> None:
        p = params or UnderactuatedParams()
        super().__init__(p, dt, model, limits or ActuatorLimits(enabled=True))
        eps = p.coulomb_smoothing
        self._sign = sign if eps == 0.0 else (lambda z: math.tanh(z / eps))
        self.virtual = None
        if p.feedforward:
            if reference is None or duration is None:
                raise ValueError("feedforward flies a virtual craft along the reference: it needs the reference "
                                 "and the run's duration")
            self.virtual = virtual_craft(reference, self.model, self.limits, dt, duration)
        self._vref = [0.0] * 6
        self.law = FixedTimeLaw(p.alpha, p.beta, p.m, p.n, p.p, p.q)
        self.heading_law = FixedTimeLaw(p.alpha_psi, p.beta_psi, p.m, p.n, p.p, p.q)
        self._g1, self._g2 = p.m / p.n, p.p / p.q
        self.predictor = StatePredictor(self.model, p.state_age.horizons(p.command_delay), dt)
        self.trim = (VelocityTrim(p.velocity_trim, max(0.0, p.state_age.position - p.state_age.velocity), dt)
                     if p.velocity_trim > 0.0 else None)
        self.point = PercussionPoint(p.control_point, p.sideslip_time, self.model, dt) if p.control_point > 0 else None
        self.reset()

    def make_guidance(self, params: UnderactuatedParams) -> ConstantBearingGuidance:
        return ConstantBearingGuidance(params.guidance)

    def reset(self) -> None:
        self.i1 = self.iv = 0.0  # integral of the surface S (body frame: surge, sway)
        self.i2 = 0.0  # integral of the yaw-rate surface S2
        self.psi_f, self.psi_f_dot = math.nan, 0.0  # the command filter of the heading target
        self.last: tuple[float, float, float, float, float] | None = None  # u, v, r and the force made
        self.dist = (0.0, 0.0, 0.0)  # the disturbance observer's estimate
        self._e = self._s = self._gu = self._gv = 0.0  # |e|, |S|, g(e) of this step (translation surface)
        self.predictor.reset()
        if self.trim is not None:
            self.trim.reset()
        if self.point is not None:
            self.point.reset()

    def yaw_rate_reference(self, e_psi: float, r: float, psi_dot: float) -> tuple[float, float]:
        """(r_d, r_d_dot) of the heading law: r_d_dot from the slope of g_psi, taken at |e_psi| >= heading_eps
        (the feed-forward's own derivative, from the reference's curvature, is left out)."""
        p = self.params
        r_d = psi_dot - self.heading_law.integrand(e_psi)
        if abs(r_d) >= p.max_yaw_rate:
            return math.copysign(p.max_yaw_rate, r_d), 0.0
        z = max(abs(e_psi), p.heading_eps)
        slope = p.alpha_psi * self._g1 * z ** (self._g1 - 1.0) + p.beta_psi * self._g2 * z ** (self._g2 - 1.0)
        return r_d, -slope * (r - psi_dot)

    def step(self, t: float, state: list[float], ref: list[float]) -> tuple[float, float, Diagnostics]:
        if self.trim is not None:  # (velocity trim)
            state = self.trim.correct(state)
        x, y, theta, u, v, r = self.predictor.predict(state)  # as measured when nothing is delayed
        p, md, law = self.params, self.model, self.law
        track = ref
        if self.virtual is not None:  # the translation follows the virtual craft
            heading_v, r_v, r_v_dot = self.virtual.reference(t, self._vref)
            track = self._vref
        c, s = math.cos(theta), math.sin(theta)
        du, dv, dr = self.observe(u, v, r)
        if self.point is None:
            self.guidance.update(x, y, theta, u, v, r, track)  # (guidance)
            fx, fy, ffx, ffy = self.translation(c, s, u, v, du, dv)  # (translation surface)
        else:  # the centre of percussion: guidance and translation on the point l ahead, its rows of eq. (3) added
            lr, pt = self.point.lead * r, self.point
            self.guidance.update(x + pt.lead * c, y + pt.lead * s, theta, u, v + lr, r, pt.reference(theta, track))
            fx, fy, ffx, ffy = self.translation(c, s, u, v, du, dv, lr)
            bx, by = pt.body_force(r, md.d_rs * self._sign(r) + md.d_r * r - dr)
            wx, wy = c * bx - s * by, s * bx + c * by  # in the world frame, added to F and to F_ff
            fx, fy, ffx, ffy = fx + wx, fy + wy, ffx + wx, ffy + wy
        w = p.heading_feedback
        hx, hy = ffx + w * (fx - ffx), ffy + w * (fy - ffy)  # F_h
        if self.virtual is None:
            psi_d, psi_dot, psi_ddot = self.command_filter(self.heading_target(hx, hy))  # (heading law)
        else:  # the virtual craft's heading, turned as far as the feedback turns F_h from F_ff
            corr, corr_dot, corr_ddot = self.command_filter(wrap(math.atan2(hy, hx) - math.atan2(ffy, ffx)))
            psi_d, psi_dot, psi_ddot = heading_v + corr, r_v + corr_dot, r_v_dot + corr_ddot
        e_psi = wrap(theta - psi_d)
        r_d, rd_dot = self.yaw_rate_reference(e_psi, r, psi_dot)
        e_r = r - r_d
        s2 = e_r + self.i2
        ge_r = law.integrand(e_r)
        mz = (md.d_rs * self._sign(r) + md.d_r * r - dr + md.J * (rd_dot + psi_ddot) - md.J * (ge_r + law.reaching(s2))
              - p.k_M * sgm(s2, p.gamma, p.sigma))
        want_x, want_y = (c * fx + s * fy) / md.b_f, -mz / (md.a * md.b_f)  # T cos(delta), T sin(delta)
        thrust, delta = self.allocate(want_x, want_y)  # (allocation)
        self.last = (u, v, r, md.b_f * thrust * math.cos(delta), md.b_f * thrust * math.sin(delta))
        self.hold_or_integrate(thrust, delta, want_x, want_y, ge_r)
        d = self.record(ref, self._e, e_r, self._s, s2, want_x, math.atan2(want_y, max(want_x, 1e-12)),
                        int(thrust * math.cos(delta) < want_x - 1e-9), int(abs(delta) >= self.limits.delta_max))
        d.heading_d, d.e_heading = psi_d, e_psi
        if self.virtual is not None or self.point is not None:  # logged: the centre of mass's errors to the reference
            d.x_d, d.y_d, d.x_e, d.y_e = ref[0], ref[1], x - ref[0], y - ref[1]
        self.predictor.push(thrust, delta)
        return thrust, delta, d

    def translation(self, c: float, s: float, u: float, v: float, du: float, dv: float,
                    lr: float = 0.0) -> tuple[float, float, float, float]:
        """The translation surface: the world force F the translation needs, and F_ff, what holding v_d takes; lr
        the sway of the tracked point over the centre of mass's (centre of percussion), whose drag the craft feels."""
        p, md, g, law = self.params, self.model, self.guidance, self.law
        e_u, e_v = u - g.u_d, v + lr - g.v_d
        e_mag = math.hypot(e_u, e_v)
        s1, s2v = e_u + self.i1, e_v + self.iv
        s_mag = math.hypot(s1, s2v)
        ge = law.integrand(e_mag) / e_mag if e_mag > 0.0 else 0.0  # g(e) = ge e
        gs = (law.reaching(s_mag) + p.k_T / md.m * sgm(s_mag, p.gamma, p.sigma)) / s_mag if s_mag > 0.0 else 0.0
        bu, bv = ge * e_u + gs * s1, ge * e_v + gs * s2v  # g(e) + g(S) + reaching, body frame
        drag_u = md.d_us * self._sign(u) + md.d_u * u - du  # the drag less what the disturbance gives
        drag_v = md.d_vs * self._sign(v) + md.d_v * v - dv
        fx = md.m * g.ax_d - md.m * (c * bu - s * bv) + c * drag_u - s * drag_v
        fy = md.m * g.ay_d - md.m * (s * bu + c * bv) + s * drag_u + c * drag_v
        hold_u = md.d_us * self._sign(g.u_d) + md.d_u * g.u_d - du  # F_ff: what holding v_d takes
        hold_v = md.d_vs * self._sign(g.v_d - lr) + md.d_v * (g.v_d - lr) - dv
        hx = md.m * g.ax_d + c * hold_u - s * hold_v
        hy = md.m * g.ay_d + s * hold_u + c * hold_v
        self._e, self._s, self._gu, self._gv = e_mag, s_mag, ge * e_u, ge * e_v
        return fx, fy, hx, hy

    def observe(self, u: float, v: float, r: float) -> tuple[float, float, float]:
        """(F_wu, F_wv, M_wr) estimated: eq. (3) solved for the disturbance with the last step's
        force and the velocities' change over the step, low-passed over observer_time (a
        disturbance observer; 0 switches it off). Model mismatch shows up in it as well."""
        tau, md = self.params.observer_time, self.model
        if tau <= 0.0 or self.last is None:
            return self.dist
        u0, v0, r0, fx, fy = self.last
        dt = self.dt
        raw = (md.m * ((u - u0) / dt - v0 * r0) + md.d_us * self._sign(u0) + md.d_u * u0 - fx,
               md.m * ((v - v0) / dt + u0 * r0) + md.d_vs * self._sign(v0) + md.d_v * v0 - fy,
               md.J * (r - r0) / dt + md.d_rs * self._sign(r0) + md.d_r * r0 + md.a * fy)
        k = dt / (tau + dt)
        self.dist = tuple(d + k * (x - d) for d, x in zip(self.dist, raw, strict=True))
        return self.dist

    def command_filter(self, target: float) -> tuple[float, float, float]:
        """(psi_d, its rate, its acceleration): the heading target through a critically damped
        second-order filter of bandwidth heading_bandwidth (command-filtered backstepping, Farrell
        et al., IEEE TAC 2009), so the translation's demand turns the nose no faster than the
        heading loop follows; the filter's own derivatives are fed forward exactly."""
        w = self.params.heading_bandwidth
        if self.psi_f != self.psi_f:
            self.psi_f, self.psi_f_dot = target, 0.0
        acc = w * w * wrap(target - self.psi_f) - 2.0 * w * self.psi_f_dot
        self.psi_f += self.dt * self.psi_f_dot
        self.psi_f_dot += self.dt * acc
        return self.psi_f, self.psi_f_dot, acc

    def heading_target(self, fx: float, fy: float) -> float:
        """psi_d: the direction of the world force F_h, measured from the desired course chi_d with
        its along-course part at least forward_force, so the nose never turns back to brake
        (the drag brakes; T cannot reverse) and a small force's direction does not swing it."""
        chi_d = self.guidance.chi_d
        ct, st = math.cos(chi_d), math.sin(chi_d)
        along, across = ct * fx + st * fy, -st * fx + ct * fy
        return chi_d + math.atan2(across, max(along, self.params.forward_force))

    def hold_or_integrate(self, thrust: float, delta: float, want_x: float, want_y: float, ge_r: float) -> None:
        """Forward Euler on the integrals of the translation surface and the heading law, each held
        while its actuator is at a limit and integrating would push it further (anti-windup): for S the thrust along the
        heading (across it the force comes from turning, not from a limit), for S2 the rudder."""
        got_x, got_y = thrust * math.cos(delta), thrust * math.sin(delta)
        tol = 1e-9 * (1.0 + abs(want_x) + abs(want_y))
        gu = self._gu
        if not ((got_x < want_x - tol and gu < 0.0) or (got_x > want_x + tol and gu > 0.0)):
            self.i1 += self.dt * gu  # a larger S asks for less force along g(e)
            self.iv += self.dt * self._gv
        if not ((got_y < want_y - tol and ge_r > 0.0) or (got_y > want_y + tol and ge_r < 0.0)):
            self.i2 += self.dt * ge_r  # a larger S2 asks for more T sin(delta)

    def allocate(self, fx: float, fy: float) -> tuple[float, float]:
        """The allocation: T cos(delta) = fx and T sin(delta) = fy (the side force the rudder's torque
        comes with) exactly where the limits allow; else the rudder at its limit, the thrust
        what the surge asks at that angle, or what the turn needs up to steerage_thrust."""
        lim = self.limits
        if fx > 0.0:
            delta = math.atan2(fy, fx)
            if abs(delta) <= lim.delta_max:
                return min(math.hypot(fx, fy), lim.T_max), delta
        if fy == 0.0:
            return 0.0, 0.0
        delta = math.copysign(lim.delta_max, fy)
        turn = min(abs(fy) / math.sin(lim.delta_max), self.params.steerage_thrust)
        thrust = max(fx / math.cos(lim.delta_max) if fx > 0.0 else 0.0, turn)
        return min(thrust, lim.T_max), delta
