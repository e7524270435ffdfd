"""Fixed-time settling bounds of Lemma 1 and Theorems 2-3 (docs/spec.md §7)."""

from __future__ import annotations

from controller_runtime.control.sliding_mode import FxTSMCParams
from controller_runtime.control.underactuated import UnderactuatedParams


def fixed_time(alpha: float, beta: float, m: int, n: int, p: int, q: int) -> float:
    """Lemma 1: dz/dt = -alpha sig^{m/n}(z) - beta sig^{p/q}(z) settles, from any z(0), within
    T_max = (1/alpha) n/(m-n) + (1/beta) q/(q-p)."""
    return n / (alpha * (m - n)) + q / (beta * (q - p))


def lemma1_bound(p: FxTSMCParams) -> float:
    """Lemma 1 with the FxTSMC's gains: Table 2 gives 0.5 + 1.5 = 2.0 s."""
    return fixed_time(p.alpha, p.beta, p.m, p.n, p.p, p.q)


def theorem3_bound(p: FxTSMCParams) -> float:
    """Eq. (32): surfaces within T_max (28), then velocity errors within another T_max (31)."""
    return 2.0 * lemma1_bound(p)


def lyapunov_bound(p: FxTSMCParams, surfaces: int = 1) -> float:
    """Eqs. (27)-(28): with V = 1/2 sum S_i^2, dV/dt <= -A V^d1 - B V^d2, d1 = (m+n)/2n,
    d2 = (p+q)/2q, so T <= 1/(A (d1 - 1)) + 1/(B (1 - d2)). [choice] The paper does not print
    A and B; for N surfaces the power-mean inequalities give A = alpha N^(1-d1) 2^d1 and
    B = beta 2^d2 (N = 1: A = alpha 2^d1)."""
    d1 = (p.m + p.n) / (2 * p.n)
    d2 = (p.p + p.q) / (2 * p.q)
    a = p.alpha * surfaces ** (1 - d1) * 2**d1
    b = p.beta * 2**d2
    return 1 / (a * (d1 - 1)) + 1 / (b * (1 - d2))


def finite_time_bound(beta: float, p: int, q: int, s0: float) -> float:
    """Finite-time reaching dz/dt = -beta sig^{p/q}(z): exactly |z0|^{1-p/q} / (beta (1-p/q)),
    unbounded in z0: the contrast the fixed-time design removes."""
    g = p / q
    return abs(s0) ** (1 - g) / (beta * (1 - g))


def underactuated_bounds(p: UnderactuatedParams) -> tuple[float, float, float]:
    """(T_S, T_psi, 2 T_S + T_psi) of docs/vehicle_controller.md: Lemma 1 for the surfaces (the
    translation's |S| and the yaw rate's S2), then for the velocity errors, then for the heading."""
    t_s = fixed_time(p.alpha, p.beta, p.m, p.n, p.p, p.q)
    t_psi = fixed_time(p.alpha_psi, p.beta_psi, p.m, p.n, p.p, p.q)
    return t_s, t_psi, 2.0 * t_s + t_psi


def velocity_bound(controller: object) -> float | None:
    """Within this every velocity error settles, whatever the start of the reduced error dynamics
    (docs/region_of_attraction.md: not of the whole plant): Theorem 3 (eq. 32) for the
    FxTSMC, 2 T_S for the underactuated FxTSMC; None for the baselines, which have none."""
    if isinstance(controller, FxTSMCParams):
        return theorem3_bound(controller)
    if isinstance(controller, UnderactuatedParams):
        return 2.0 * underactuated_bounds(controller)[0]
    return None
