"""An independent solution of eq. (3) for the tests: the plant written again in plain Python and
integrated by SciPy's LSODA (odeint) at tight tolerance; no code is shared with the FMU."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.integrate import odeint

PAPER = {"m": 0.585, "J": 0.01, "a": 0.14, "b_f": 1.0, "d_u": 0.10, "d_v": 0.20, "d_r": 0.005,
         "d_us": 0.01, "d_vs": 0.01, "d_rs": 0.0005}
FRICTIONLESS_COULOMB = {**PAPER, "d_us": 0.0, "d_vs": 0.0, "d_rs": 0.0}


def _sign(z: float) -> float:
    return 1.0 if z > 0 else (-1.0 if z < 0 else 0.0)


def rhs(p: dict, s: Sequence[float], inp: Sequence[float]) -> list[float]:
    """Eq. (3) with inp = (T, delta, F_wu, F_wv, M_wr)."""
    _, _, th, u, v, r = s
    thrust, delta, fu, fv, mr = inp
    fx, fy = p["b_f"] * thrust * math.cos(delta), p["b_f"] * thrust * math.sin(delta)
    return [
        math.cos(th) * u - math.sin(th) * v,
        math.sin(th) * u + math.cos(th) * v,
        r,
        (-p["d_us"] * _sign(u) - p["d_u"] * u + fx + fu) / p["m"] + v * r,
        (-p["d_vs"] * _sign(v) - p["d_v"] * v + fy + fv) / p["m"] - u * r,
        (-p["d_rs"] * _sign(r) - p["d_r"] * r - p["a"] * fy + mr) / p["J"],
    ]


def solve_zoh(p: dict, s0: Sequence[float], inputs: Callable[[float], Sequence[float]], dt: float, n: int,
              ) -> np.ndarray:
    """States at k*dt, k = 0..n, with inputs(k*dt) held over each interval (co-simulation)."""
    out = np.empty((n + 1, 6))
    out[0] = s = np.asarray(s0, float)
    span = np.array([0.0, dt])
    for k in range(n):
        u = tuple(inputs(k * dt))
        s = odeint(lambda z, _t, u=u: rhs(p, z, u), s, span, rtol=1e-12, atol=1e-13, mxstep=100000)[-1]
        out[k + 1] = s
    return out
