"""Eq. (3) as CasADi expressions: the model the NMPC (control.nmpc) predicts with and
bench/optimal_bound.py optimizes. Coulomb friction's sign is smoothed as tanh(z / smoothing), so
the problem has the derivatives a Newton method needs. CasADi is imported by the caller and
passed in, so this module imports without it."""

from __future__ import annotations

from typing import Any


def eq3(ca: Any, model: Any, x: Any, u: Any, w: Any, smoothing: float) -> Any:
    """The state's derivative, eq. (3): x = (x, y, theta, u, v, r), u = (T, delta), w = the body
    disturbance (F_wu, F_wv, M_wr); `model` has eq. (3)'s parameters (VehicleModel's names)."""
    sgn = lambda z: ca.tanh(z / smoothing)  # noqa: E731
    th, uu, vv, r = x[2], x[3], x[4], x[5]
    fx, fy = model.b_f * u[0] * ca.cos(u[1]), model.b_f * u[0] * ca.sin(u[1])
    return ca.vertcat(
        ca.cos(th) * uu - ca.sin(th) * vv,
        ca.sin(th) * uu + ca.cos(th) * vv,
        r,
        (-model.d_us * sgn(uu) - model.d_u * uu + fx + w[0]) / model.m + vv * r,
        (-model.d_vs * sgn(vv) - model.d_v * vv + fy + w[1]) / model.m - uu * r,
        (-model.d_rs * sgn(r) - model.d_r * r - model.a * fy + w[2]) / model.J,
    )


def rk4_interval(ca: Any, model: Any, dt: float, substeps: int, smoothing: float,
                 disturbance_per_substep: bool = False) -> Any:
    """One control interval of dt, the control held: RK4 in `substeps` steps, as a CasADi
    Function (x, u, w) -> x(dt). w is 3 x 1 (held over the interval) or, with
    disturbance_per_substep, 3 x substeps (one column a substep)."""
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    w = ca.SX.sym("w", 3, substeps if disturbance_per_substep else 1)
    h, xk = dt / substeps, x
    for j in range(substeps):
        wj = w[:, j] if disturbance_per_substep else w
        k1 = eq3(ca, model, xk, u, wj, smoothing)
        k2 = eq3(ca, model, xk + h / 2 * k1, u, wj, smoothing)
        k3 = eq3(ca, model, xk + h / 2 * k2, u, wj, smoothing)
        k4 = eq3(ca, model, xk + h * k3, u, wj, smoothing)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("interval", [x, u, w], [xk])
