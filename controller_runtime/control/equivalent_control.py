"""Equivalent control, eqs. (17)-(18): the body forces that make the surfaces (12) follow the
reaching law (13) on the nominal model of eq. (3),

    b_f T cos(delta) = d_us sign(u) + d_u u - m v r + m du_d/dt - m (g(e_u) + g(S1))   (17)
    b_f T sin(delta) = d_vs sign(v) + d_v v + m u r + m dv_d/dt - m (g(e_v) + g(S2))   (18)

returned as (F_x, F_y); control.allocation turns them into (T_eq, delta_eq) [docs/spec.md §5]."""

from __future__ import annotations

from controller_runtime.control.notation import sign
from controller_runtime.control.vehicle_model import VehicleModel


def body_forces(model: VehicleModel, u: float, v: float, r: float, ud_dot: float, vd_dot: float, g_eu: float,
                g_ev: float, g_s1: float, g_s2: float) -> tuple[float, float]:
    """(F_x, F_y) of (17)-(18); g_* are the integrand of (12) at e_u, e_v and the reaching law
    (13) at S1, S2."""
    md = model
    fx = md.d_us * sign(u) + md.d_u * u - md.m * v * r + md.m * ud_dot - md.m * (g_eu + g_s1)
    fy = md.d_vs * sign(v) + md.d_v * v + md.m * u * r + md.m * vd_dot - md.m * (g_ev + g_s2)
    return fx, fy
