"""The fixed-time terminal sliding mode controller of Karami & Ghasemi (2020), eqs. (12)-(21),
and the two sliding-mode baselines that share its structure (same guidance, same equivalent
control, other surfaces and reaching laws: control.surfaces).

Every step: guidance (4)-(9) -> velocity errors -> surfaces (12) -> equivalent control (17)-(18)
-> allocation (docs/spec.md §5) -> reaching terms (19)-(21) -> actuator limits -> integrators.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import msgspec

from controller_runtime.control.allocation import allocate_heading, allocate_paper, allocate_vectored
from controller_runtime.control.constraints import NonNegative, Positive, PositiveInt, check_exponents
from controller_runtime.control.equivalent_control import body_forces
from controller_runtime.control.guidance import GuidanceGains
from controller_runtime.control.interface import Diagnostics, GuidedController
from controller_runtime.control.notation import sgm
from controller_runtime.control.surfaces import BoundaryLayerLaw, FiniteTimeLaw, FixedTimeLaw
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel

Allocation = Literal["paper", "vectored", "heading"]


class _Params(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="type"):
    """reaching: 'actuator' (the paper's (19)-(20) literally: T_r and delta_r added to the
    allocated T and delta) or 'force' (the same terms as body forces, added to (17)-(18) before
    allocation: F_x -= b_f k_T sgm(S1), F_y -= k_delta |F| sgm(S2), the force delta_r would add at
    the equivalent thrust, its sign always toward S = 0 even when T is negative)."""

    allocation: Allocation = "paper"  # how (F_x, F_y) become T and delta (control.allocation)
    reaching: Literal["actuator", "force"] = "actuator"  # where the reaching terms (19)-(20) enter
    guidance: GuidanceGains = msgspec.field(default_factory=GuidanceGains)
    heading_gain: Positive = 1.0  # allocation = 'heading' alone uses these three (control.allocation)
    yaw_damping: NonNegative = 0.2  # rad per rad/s
    turn_thrust: NonNegative = 0.5  # N


class FxTSMCParams(_Params, tag="fxtsmc"):
    """Table 2 of the paper. Exponents m/n > 1 and 1/2 < p/q < 1 (positive integers).

    k_T [N] and k_delta [rad] are the switching gains of (19)-(20) [choice: 10 is the thrust gain];
    gamma and sigma shape the sigmoid (21); lam is the table's lambda = 0.9, which no surviving
    equation uses: recorded, unused. allocation: 'paper' (signed T), 'vectored' (T >= 0) or
    'heading' (T >= 0, rudder turns the craft: control.allocation), which alone uses
    heading_gain [rad/rad], yaw_damping [rad per rad/s] and turn_thrust [N], as the baselines do."""

    p: PositiveInt = 2  # p/q in (1/2, 1): the terminal power of eq. (12)
    q: PositiveInt = 3
    m: PositiveInt = 3  # m/n > 1: the fixed-time power
    n: PositiveInt = 2
    alpha: Positive = 4.0  # weight of the m/n power term of eq. (12)
    beta: Positive = 2.0  # weight of the p/q power term of eq. (12)
    k_T: Positive = 10.0  # N, switching gain of (19)
    k_delta: Positive = 0.1  # rad, switching gain of (20)
    gamma: Positive = 1.0  # of the sigmoid (21)
    sigma: Positive = 1.0  # of the sigmoid (21)
    lam: float = 0.9  # Table 2's lambda, recorded, unused

    def __post_init__(self) -> None:
        check_exponents(self.p, self.q, self.m, self.n)


class FiniteTimeParams(_Params, tag="finite_time_tsmc"):
    """Finite-time TSMC baseline: the FxTSMC with the alpha (m/n) power term removed."""

    p: PositiveInt = 2  # p/q in (0, 1)
    q: PositiveInt = 3
    beta: Positive = 2.0  # weight of the p/q power term
    k_T: Positive = 10.0  # N, switching gain of (19)
    k_delta: Positive = 0.1  # rad, switching gain of (20)
    gamma: Positive = 1.0  # of the sigmoid (21)
    sigma: Positive = 1.0  # of the sigmoid (21)

    def __post_init__(self) -> None:
        check_exponents(self.p, self.q, half=False)


class BoundaryLayerParams(_Params, tag="boundary_layer_smc"):
    """Conventional SMC: S = e + lam*int(e), reaching dS/dt = -eta*sat(S/phi)."""

    lam: Positive = 2.0  # S = e + lam int(e)
    eta: Positive = 2.0  # reaching rate
    phi: Positive = 0.1  # boundary layer's width


class SlidingModeController(GuidedController):
    """Shared machinery; a variant gives its surface law (control.surfaces) and its switching
    terms. Scalar math in plain Python floats: faster than NumPy for six numbers."""

    name = "sliding_mode"

    def __init__(self, params: Any, law: Any, dt: float, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        super().__init__(params, dt, model, limits)
        self.law = law
        self._sway_channel = params.allocation != "heading"  # the heading allocation has no sway channel
        self.force_reaching = params.reaching == "force"
        self.reset()

    def reset(self) -> None:
        self.i1 = 0.0  # integral terms of eq. (12)
        self.i2 = 0.0

    def switching(self, s1: float, s2: float) -> tuple[float, float]:
        """Reaching terms (T_r, delta_r) of (19)-(20); none for the boundary-layer baseline."""
        return 0.0, 0.0

    def reaching_forces(self, s1: float, s2: float, fx: float, fy: float) -> tuple[float, float]:
        """reaching = 'force': (F_x, F_y) with the reaching terms in them; none here."""
        return fx, fy

    def allocate(self, fx: float, fy: float, r: float) -> tuple[float, float]:
        p, g = self.params, self.guidance
        if p.allocation == "paper":
            return allocate_paper(fx, fy, self.model.b_f)
        if p.allocation == "vectored":
            return allocate_vectored(fx, fy, self.model.b_f)
        return allocate_heading(fx, self.model.b_f, r, math.atan2(g.v_d, g.u_d), p.heading_gain, p.yaw_damping,
                                p.turn_thrust)

    def step(self, t: float, state: list[float], ref: list[float]) -> tuple[float, float, Diagnostics]:
        x, y, theta, u, v, r = state
        g, law = self.guidance, self.law
        g.update(x, y, theta, u, v, r, ref)
        e_u = u - g.u_d
        e_v = v - g.v_d
        s1 = e_u + self.i1  # eq. (12)
        s2 = e_v + self.i2
        ge_u = law.integrand(e_u)
        ge_v = law.integrand(e_v)
        fx, fy = body_forces(self.model, u, v, r, g.ud_dot, g.vd_dot, ge_u, ge_v, law.reaching(s1), law.reaching(s2))
        if self.force_reaching:
            fx, fy = self.reaching_forces(s1, s2, fx, fy)
            t_r = d_r = 0.0
        t_eq, d_eq = self.allocate(fx, fy, r)
        if not self.force_reaching:
            t_r, d_r = self.switching(s1, s2)  # eqs. (19)-(20)
        thrust, delta, t_clip, d_clip = self.limits.apply(t_eq + t_r, d_eq + d_r)
        # integrators of (12), forward Euler over the control period. Against wind-up, each is
        # held while its actuator is clipped and integrating would push it further: a larger S
        # lowers the force of (17)-(18), so T and delta fall as S rises.
        if not (t_clip > 0 > ge_u or t_clip < 0 < ge_u):
            self.i1 += self.dt * ge_u
        if self._sway_channel and not (d_clip > 0 > ge_v or d_clip < 0 < ge_v):
            self.i2 += self.dt * ge_v
        return thrust, delta, self.record(ref, e_u, e_v, s1, s2, t_eq + t_r, d_eq + d_r, t_clip, d_clip, theta)


class _SigmoidSwitching(SlidingModeController):
    def switching(self, s1: float, s2: float) -> tuple[float, float]:
        """T_r = -k_T sgm(S1), delta_r = -k_delta sgm(S2), eqs. (19)-(21)."""
        p = self.params
        return -p.k_T * sgm(s1, p.gamma, p.sigma), -p.k_delta * sgm(s2, p.gamma, p.sigma)

    def reaching_forces(self, s1: float, s2: float, fx: float, fy: float) -> tuple[float, float]:
        """(19)-(20) as body forces (reaching = 'force'): see _Params."""
        p = self.params
        return (fx - self.model.b_f * p.k_T * sgm(s1, p.gamma, p.sigma),
                fy - p.k_delta * math.hypot(fx, fy) * sgm(s2, p.gamma, p.sigma))


class FxTSMC(_SigmoidSwitching):
    """Fixed-time TSMC: the paper's controller."""

    name = "fxtsmc"

    def __init__(self, params: FxTSMCParams | None = None, dt: float = 1e-3, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        p = params or FxTSMCParams()
        super().__init__(p, FixedTimeLaw(p.alpha, p.beta, p.m, p.n, p.p, p.q), dt, model, limits)


class FiniteTimeTSMC(_SigmoidSwitching):
    """Finite-time TSMC baseline: settling time grows with the initial error as
    |S(0)|^{1-p/q} / (beta (1 - p/q))."""

    name = "finite_time_tsmc"

    def __init__(self, params: FiniteTimeParams | None = None, dt: float = 1e-3, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        p = params or FiniteTimeParams()
        super().__init__(p, FiniteTimeLaw(p.beta, p.p, p.q), dt, model, limits)


class BoundaryLayerSMC(SlidingModeController):
    """Conventional SMC with a boundary layer: linear surface, saturated reaching law."""

    name = "boundary_layer_smc"

    def __init__(self, params: BoundaryLayerParams | None = None, dt: float = 1e-3,
                 model: VehicleModel | None = None, limits: ActuatorLimits | None = None) -> None:
        p = params or BoundaryLayerParams()
        super().__init__(p, BoundaryLayerLaw(p.lam, p.eta, p.phi), dt, model, limits)
