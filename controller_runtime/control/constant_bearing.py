"""Constant-bearing guidance for an underactuated craft (Breivik & Fossen, "Guidance laws for
planar motion control", 47th IEEE CDC, 2008, section III-C), with the reference's velocity fed
forward. With p~ = p - p_d the position error:

    v_d = pd_dot - U_a p~ / sqrt(p~'p~ + Delta^2)                                        (CB-1)

the desired world velocity: the reference's own plus an approach velocity toward it whose speed
is at most U_a (reached far away; within Delta it fades linearly). Its exact time derivative
(the equivalent control needs it) uses the kinematics of eq. (3) for p_dot:

    d/dt (p~/s) = p~_dot / s - p~ (p~ . p~_dot) / s^3,   s = sqrt(p~'p~ + Delta^2)        (CB-2)

From v_d: the desired body velocities u_d, v_d of the paper's eqs. (6)-(7) with v_d in place of
(w_x, w_y), their derivatives as in eqs. (8)-(9), and the desired course chi_d = atan2(v_dy, v_dx)
with chi_d_dot = (v_dx a_y - v_dy a_x)/|v_d|^2 (a_d the derivative of CB-1)."""

from __future__ import annotations

import math

import msgspec

from controller_runtime.control.constraints import Positive


class BearingGains(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """U_a [m/s], the largest approach speed, and Delta [m], the distance within which the
    approach slows down linearly (CB-1)."""

    approach_speed: Positive = 0.1  # m/s, U_a of (CB-1)
    approach_distance: Positive = 0.5  # m, Delta of (CB-1)


class ConstantBearingGuidance:
    """Evaluates (CB-1), (CB-2) and what follows from them; results are attributes, overwritten
    by each update, named as the paper's guidance (control.guidance) names its own."""

    __slots__ = ("ax_d", "ay_d", "chi_d", "chi_dot", "gains", "u_d", "ud_dot", "v_d", "vd_dot", "vx_d", "vy_d", "x_e",
                 "y_e")

    def __init__(self, gains: BearingGains) -> None:
        self.gains = gains
        self.x_e = self.y_e = self.u_d = self.v_d = self.ud_dot = self.vd_dot = 0.0
        self.chi_d = self.chi_dot = 0.0
        self.vx_d = self.vy_d = self.ax_d = self.ay_d = 0.0  # v_d and its derivative, world frame

    def update(self, x: float, y: float, theta: float, u: float, v: float, r: float, ref: list[float]) -> None:
        g = self.gains
        x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot = ref
        ex, ey = x - x_d, y - y_d
        c, s_th = math.cos(theta), math.sin(theta)
        ex_dot = c * u - s_th * v - xd_dot  # kinematics of eq. (3) minus the reference's velocity
        ey_dot = s_th * u + c * v - yd_dot
        s = math.sqrt(ex * ex + ey * ey + g.approach_distance * g.approach_distance)
        k = g.approach_speed / s
        vx = xd_dot - k * ex  # (CB-1)
        vy = yd_dot - k * ey
        radial = (ex * ex_dot + ey * ey_dot) / (s * s)
        ax = xd_ddot - k * (ex_dot - ex * radial)  # (CB-2)
        ay = yd_ddot - k * (ey_dot - ey * radial)
        speed2 = vx * vx + vy * vy
        self.x_e, self.y_e = ex, ey
        self.vx_d, self.vy_d, self.ax_d, self.ay_d = vx, vy, ax, ay
        if speed2 > 1e-12:  # the course of a velocity too small to have one is kept
            self.chi_d = math.atan2(vy, vx)
            self.chi_dot = (vx * ay - vy * ax) / speed2
        else:
            self.chi_dot = 0.0
        self.u_d = c * vx + s_th * vy  # eq. (6) on v_d
        self.v_d = -s_th * vx + c * vy  # eq. (7) on v_d
        self.ud_dot = r * self.v_d + c * ax + s_th * ay  # as eqs. (8)-(9)
        self.vd_dot = -r * self.u_d - s_th * ax + c * ay
