"""Guidance law, eqs. (4)-(9): desired body velocities from the position errors, with their
exact time derivatives (docs/spec.md §3), which the equivalent control (17)-(18) needs."""

from __future__ import annotations

import math

import msgspec

from controller_runtime.control.constraints import Positive


class GuidanceGains(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """k_x, l_x, k_y, l_y of eqs. (4)-(5); Table 2: 16, 8, 64, 32."""

    k_x: Positive = 16.0  # eq. (4)
    l_x: Positive = 8.0  # eq. (4)
    k_y: Positive = 64.0  # eq. (5)
    l_y: Positive = 32.0  # eq. (5)


class Guidance:
    """Evaluates eqs. (4)-(9); results are attributes, overwritten by each :meth:`update`."""

    __slots__ = ("gains", "u_d", "ud_dot", "v_d", "vd_dot", "x_e", "y_e")

    def __init__(self, gains: GuidanceGains) -> None:
        self.gains = gains
        self.x_e = self.y_e = self.u_d = self.v_d = self.ud_dot = self.vd_dot = 0.0

    def update(self, x: float, y: float, theta: float, u: float, v: float, r: float, ref: list[float]) -> None:
        g = self.gains
        x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot = ref
        x_e = x - x_d
        y_e = y - y_d
        tx, ty = math.tanh(g.k_x * x_e / g.l_x), math.tanh(g.k_y * y_e / g.l_y)
        w_x = xd_dot - g.l_x * tx  # eq. (4)
        w_y = yd_dot - g.l_y * ty  # eq. (5)
        c, s = math.cos(theta), math.sin(theta)
        u_d = c * w_x + s * w_y  # eq. (6)
        v_d = -s * w_x + c * w_y  # eq. (7)
        x_dot = c * u - s * v  # kinematics of eq. (3)
        y_dot = s * u + c * v
        wx_dot = xd_ddot - g.k_x * (1.0 - tx * tx) * (x_dot - xd_dot)  # sech^2 = 1 - tanh^2
        wy_dot = yd_ddot - g.k_y * (1.0 - ty * ty) * (y_dot - yd_dot)
        self.x_e, self.y_e = x_e, y_e
        self.u_d, self.v_d = u_d, v_d
        self.ud_dot = r * v_d + c * wx_dot + s * wy_dot  # d/dt of eq. (6)
        self.vd_dot = -r * u_d - s * wx_dot + c * wy_dot  # d/dt of eq. (7)
