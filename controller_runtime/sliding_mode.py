"""The fixed-time terminal sliding mode controller of Karami & Ghasemi (2020), eqs. (12)-(21),
and the two sliding-mode baselines that share its structure (same guidance, same equivalent
control, other surfaces and reaching laws): a finite-time TSMC with one power term, and a
conventional SMC with a boundary layer.

Every step: guidance (4)-(9) -> velocity errors -> surfaces (12) -> equivalent control (17)-(18)
solved jointly for (T_eq, delta_eq) -> reaching terms (19)-(21) -> actuator limits -> integrators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from controller_runtime.control_interface import Diagnostics, GuidedController, allocate, check_allocation, sig, sign
from controller_runtime.errors import ConfigError
from controller_runtime.guidance import GuidanceGains
from controller_runtime.vehicle_model import ActuatorLimits, VehicleModel


def _check_positive(prefix: str, **values: float) -> None:
    for name, value in values.items():
        if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{prefix}.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class FxTSMCParams:
    """Table 2 of the paper. Exponents m/n > 1 and 1/2 < p/q < 1 (positive integers).

    k_T [N] and k_delta [rad] are the switching gains of (19)-(20) [choice: 10 is the thrust gain];
    gamma and sigma shape the sigmoid (21); lam is the table's lambda = 0.9, which no surviving
    equation uses: recorded, unused. allocation: 'paper' (signed T), 'vectored' (T >= 0) or
    'heading' (T >= 0, rudder turns the craft; see control_interface.allocate), which alone uses
    heading_gain [rad/rad], yaw_damping [rad per rad/s] and turn_thrust [N]."""

    p: int = 2
    q: int = 3
    m: int = 3
    n: int = 2
    alpha: float = 4.0
    beta: float = 2.0
    k_T: float = 10.0
    k_delta: float = 0.1
    gamma: float = 1.0
    sigma: float = 1.0
    lam: float = 0.9
    allocation: str = "paper"
    heading_gain: float = 1.0
    yaw_damping: float = 0.2
    turn_thrust: float = 0.5
    guidance: GuidanceGains = field(default_factory=GuidanceGains)

    def __post_init__(self) -> None:
        for name in ("p", "q", "m", "n"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ConfigError(f"controller.{name} must be a positive integer, got {value!r}")
        if self.m <= self.n:
            raise ConfigError(f"controller.m must be greater than controller.n (m/n > 1), got m={self.m}, n={self.n}")
        if self.p >= self.q:
            raise ConfigError(f"controller.p must be less than controller.q (p/q < 1), got p={self.p}, q={self.q}")
        if 2 * self.p <= self.q:
            raise ConfigError(f"controller.p/q must exceed 1/2 (SPEC section 4), got {self.p}/{self.q}")
        _check_positive("controller", alpha=self.alpha, beta=self.beta, k_T=self.k_T, k_delta=self.k_delta,
                        gamma=self.gamma, sigma=self.sigma)
        check_allocation("controller", self.allocation)


@dataclass(frozen=True)
class FiniteTimeParams:
    """Finite-time TSMC baseline: the FxTSMC with the alpha (m/n) power term removed."""

    p: int = 2
    q: int = 3
    beta: float = 2.0
    k_T: float = 10.0
    k_delta: float = 0.1
    gamma: float = 1.0
    sigma: float = 1.0
    allocation: str = "paper"
    guidance: GuidanceGains = field(default_factory=GuidanceGains)

    def __post_init__(self) -> None:
        if not (isinstance(self.p, int) and isinstance(self.q, int) and 0 < self.p < self.q):
            raise ConfigError(f"controller.p and controller.q must be integers with 0 < p < q, got {self.p}, {self.q}")
        _check_positive("controller", beta=self.beta, k_T=self.k_T, k_delta=self.k_delta, gamma=self.gamma,
                        sigma=self.sigma)
        check_allocation("controller", self.allocation)


@dataclass(frozen=True)
class BoundaryLayerParams:
    """Conventional SMC: S = e + lam*int(e), reaching dS/dt = -eta*sat(S/phi)."""

    lam: float = 2.0
    eta: float = 2.0
    phi: float = 0.1
    allocation: str = "paper"
    guidance: GuidanceGains = field(default_factory=GuidanceGains)

    def __post_init__(self) -> None:
        _check_positive("controller", lam=self.lam, eta=self.eta, phi=self.phi)
        check_allocation("controller", self.allocation)


class SlidingModeController(GuidedController):
    """Shared machinery; subclasses give the surface integrand, the reaching law and the switching
    terms. Scalar math in plain Python floats: faster than NumPy for six numbers."""

    name = "sliding_mode"

    def __init__(self, params: Any, dt: float, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        super().__init__(params, dt, model, limits)
        self._sway_channel = params.allocation != "heading"  # the heading allocation has no sway channel
        self._heading_gain = float(getattr(params, "heading_gain", 1.0))
        self._yaw_damping = float(getattr(params, "yaw_damping", 0.2))
        self._turn_thrust = float(getattr(params, "turn_thrust", 0.5))
        self.reset()

    def reset(self) -> None:
        self.i1 = 0.0  # integral terms of eq. (12)
        self.i2 = 0.0

    # -- the three laws a variant defines --------------------------------------------------
    def integrand(self, e: float) -> float:
        raise NotImplementedError

    def reaching(self, s: float) -> float:
        raise NotImplementedError

    def switching(self, s1: float, s2: float) -> tuple[float, float]:
        return 0.0, 0.0

    # -- the step ---------------------------------------------------------------------------
    def step(self, t: float, state: list[float], ref: list[float]) -> tuple[float, float, Diagnostics]:
        x, y, theta, u, v, r = state
        g = self.guidance
        g.update(x, y, theta, u, v, r, ref)
        e_u = u - g.u_d
        e_v = v - g.v_d
        s1 = e_u + self.i1  # eq. (12)
        s2 = e_v + self.i2
        ge_u = self.integrand(e_u)
        ge_v = self.integrand(e_v)
        md = self.model
        # eqs. (17)-(18): the forces that make dS/dt follow the reaching law, solved jointly
        fx = md.d_us * sign(u) + md.d_u * u - md.m * v * r + md.m * g.ud_dot - md.m * (ge_u + self.reaching(s1))
        fy = md.d_vs * sign(v) + md.d_v * v + md.m * u * r + md.m * g.vd_dot - md.m * (ge_v + self.reaching(s2))
        p = self.params
        t_eq, d_eq = allocate(fx, fy, md.b_f, p.allocation, r, math.atan2(g.v_d, g.u_d), self._heading_gain,
                              self._yaw_damping, self._turn_thrust)
        t_r, d_r = self.switching(s1, s2)  # eqs. (19)-(20)
        thrust, delta, t_clip, d_clip = self.limits.apply(t_eq + t_r, d_eq + d_r)
        # integrators of (12), forward Euler over the control period. Against wind-up, each is
        # held while its actuator is clipped and integrating would push it further: a larger S
        # lowers the force of (17)-(18), so T and delta fall as S rises.
        if not (t_clip > 0 > ge_u or t_clip < 0 < ge_u):
            self.i1 += self.dt * ge_u
        if self._sway_channel and not (d_clip > 0 > ge_v or d_clip < 0 < ge_v):
            self.i2 += self.dt * ge_v
        return thrust, delta, self.record(ref, e_u, e_v, s1, s2, t_eq, d_eq, t_eq + t_r, d_eq + d_r, t_clip, d_clip)


def sgm(s: float, gamma: float, sigma: float) -> float:
    """Eq. (21): sigma*(2/(1 + exp(-gamma*s)) - 1), evaluated as sigma*tanh(gamma*s/2) (the same
    function, without overflow for large |s|)."""
    return sigma * math.tanh(0.5 * gamma * s)


class FxTSMC(SlidingModeController):
    """Fixed-time TSMC: integrand and reaching law g(z) = alpha*sig^{m/n}(z) + beta*sig^{p/q}(z),
    eqs. (12)-(13); switching T_r = -k_T sgm(S1), delta_r = -k_delta sgm(S2), eqs. (19)-(21)."""

    name = "fxtsmc"

    def __init__(self, params: FxTSMCParams | None = None, dt: float = 1e-3, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        params = params or FxTSMCParams()
        self._a, self._b = float(params.alpha), float(params.beta)
        self._g1, self._g2 = params.m / params.n, params.p / params.q
        super().__init__(params, dt, model, limits)

    def integrand(self, e: float) -> float:
        """g(e) = alpha sig^{m/n}(e) + beta sig^{p/q}(e), with one sign for both odd powers."""
        mag = abs(e)
        g = self._a * mag**self._g1 + self._b * mag**self._g2
        return g if e >= 0.0 else -g

    reaching = integrand  # eq. (13) uses the same g on S

    def switching(self, s1: float, s2: float) -> tuple[float, float]:
        p = self.params
        return -p.k_T * sgm(s1, p.gamma, p.sigma), -p.k_delta * sgm(s2, p.gamma, p.sigma)


class FiniteTimeTSMC(SlidingModeController):
    """Finite-time TSMC baseline: g(z) = beta*sig^{p/q}(z) alone; its settling time grows with
    the initial error as |S(0)|^{1-p/q} / (beta (1 - p/q))."""

    name = "finite_time_tsmc"

    def __init__(self, params: FiniteTimeParams | None = None, dt: float = 1e-3, model: VehicleModel | None = None,
                 limits: ActuatorLimits | None = None) -> None:
        params = params or FiniteTimeParams()
        self._b, self._g2 = float(params.beta), params.p / params.q
        super().__init__(params, dt, model, limits)

    def integrand(self, e: float) -> float:
        return self._b * sig(e, self._g2)

    reaching = integrand

    def switching(self, s1: float, s2: float) -> tuple[float, float]:
        p = self.params
        return -p.k_T * sgm(s1, p.gamma, p.sigma), -p.k_delta * sgm(s2, p.gamma, p.sigma)


class BoundaryLayerSMC(SlidingModeController):
    """Conventional SMC with a boundary layer: linear surface, saturated reaching law."""

    name = "boundary_layer_smc"

    def __init__(self, params: BoundaryLayerParams | None = None, dt: float = 1e-3,
                 model: VehicleModel | None = None, limits: ActuatorLimits | None = None) -> None:
        super().__init__(params or BoundaryLayerParams(), dt, model, limits)

    def integrand(self, e: float) -> float:
        return self.params.lam * e

    def reaching(self, s: float) -> float:
        p = self.params
        return p.eta * max(-1.0, min(1.0, s / p.phi))
