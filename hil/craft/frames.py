"""The one place where the paper's frames meet MAVLink's.

The paper's frames (docs/spec.md §1): world x east, y north, heading theta counter-clockwise from east; body u
forward, v to the left, r counter-clockwise (ENU / FLU). MAVLink and ArduPilot: world NED
(north, east, down), yaw clockwise from north; body FRD (forward, right, down)."""

from __future__ import annotations

import math
from dataclasses import dataclass

GRAVITY = 9.80665  # m/s^2


def wrap_pi(angle: float) -> float:
    """Angle in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def yaw_from_heading(theta: float) -> float:
    """paper heading (CCW from east) -> NED yaw (CW from north)."""
    return wrap_pi(math.pi / 2 - theta)


def heading_from_yaw(yaw: float) -> float:
    """NED yaw (CW from north) -> paper heading (CCW from east)."""
    return wrap_pi(math.pi / 2 - yaw)


@dataclass(frozen=True)
class NedState:
    """Planar vehicle state as MAVLink reports it (LOCAL_POSITION_NED + ATTITUDE)."""

    north: float
    east: float
    yaw: float  # rad, clockwise from north
    vn: float
    ve: float
    yawspeed: float  # rad/s about FRD z (down): clockwise positive


def spec_to_ned(x: float, y: float, theta: float, u: float, v: float, r: float) -> NedState:
    c, s = math.cos(theta), math.sin(theta)
    x_dot, y_dot = c * u - s * v, s * u + c * v  # eq. (3) kinematics
    return NedState(north=y, east=x, yaw=yaw_from_heading(theta), vn=y_dot, ve=x_dot, yawspeed=-r)


def ned_to_spec(n: NedState, origin: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float, float, float,
                                                                                float]:
    """(x, y, theta, u, v, r) from NED position, velocity, yaw and yaw rate; `origin` is where the
    NED frame's origin lies in the paper's world frame (x, y)."""
    theta = heading_from_yaw(n.yaw)
    c, s = math.cos(theta), math.sin(theta)
    x_dot, y_dot = n.ve, n.vn
    u = c * x_dot + s * y_dot
    v = -s * x_dot + c * y_dot
    return origin[0] + n.east, origin[1] + n.north, theta, u, v, -n.yawspeed


def flu_to_frd(vector: tuple[float, float, float]) -> tuple[float, float, float]:
    """Body vectors: forward-left-up <-> forward-right-down (the map is its own inverse)."""
    return vector[0], -vector[1], -vector[2]


def imu_frd(u: float, v: float, r: float, u_dot: float, v_dot: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(gyro, specific force) in body FRD for a planar craft: the accelerometer reads the
    acceleration of the body minus gravity, so -g on z at rest."""
    a_forward = u_dot - v * r  # inertial acceleration in body axes (d/dt V + omega x V)
    a_left = v_dot + u * r
    gyro = flu_to_frd((0.0, 0.0, r))
    accel = flu_to_frd((a_forward, a_left, GRAVITY))  # specific force: a - g, g = (0, 0, -g) in FLU
    return gyro, accel
