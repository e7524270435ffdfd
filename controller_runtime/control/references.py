"""Reference trajectories (x_d, y_d) with exact first and second derivatives.

Each reference fills a preallocated list ``out`` with
``[x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot]`` at time t (world frame of docs/spec.md §1).
Its parameters are a table of the scenario (`[reference]`, `type` picks the shape).
"""

from __future__ import annotations

import bisect
import math
from typing import Annotated, Protocol

import msgspec

from controller_runtime.control.constraints import Point, Positive

REF_SIZE = 6


class Reference(Protocol):
    name: str

    def sample(self, t: float, out: list[float]) -> None: ...


class _Params(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="type"):
    pass


class PaperParams(_Params, tag="paper"):
    """docs/spec.md §8 [choice]: xd_dot = A sin(w t), yd_dot = A cos(w t) from the origin."""

    amplitude: float = 0.1  # m/s, A
    omega: Positive = 1.0  # rad/s, w


class CircleParams(_Params, tag="circle"):
    radius: Positive = 2.0  # m
    omega: float = 0.2  # rad/s, counter-clockwise when positive
    center: Point = (0.0, 0.0)  # m, [x, y]
    phase: float = -math.pi / 2  # rad, the start's angle on the circle


class FigureEightParams(_Params, tag="figure_eight"):
    width: Positive = 2.0  # m
    height: Positive = 1.0  # m
    omega: float = 0.2  # rad/s
    center: Point = (0.0, 0.0)  # m, [x, y]


class LineParams(_Params, tag="line"):
    start: Point = (0.0, 0.0)  # m, [x, y]
    heading: float = 0.0  # rad
    speed: float = 0.2  # m/s


class WaypointParams(_Params, tag="waypoints"):
    points: Annotated[list[Point], msgspec.Meta(min_length=2)] = msgspec.field(  # m, [[x, y], ...]
        default_factory=lambda: [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)])
    speed: Positive = 0.2  # m/s along the legs

    def __post_init__(self) -> None:
        for i, (a, b) in enumerate(zip(self.points, self.points[1:], strict=False)):
            if a[0] == b[0] and a[1] == b[1]:
                raise ValueError(f"points[{i}] and points[{i + 1}] are the same point")


class PolygonParams(_Params, tag="polygon"):
    """A closed polygon flown round and round at constant speed, each corner a circular arc of
    corner_radius [m] (a craft that cannot brake with its fan keeps moving through a corner)."""

    points: Annotated[list[Point], msgspec.Meta(min_length=3)] = msgspec.field(  # m, [[x, y], ...], the corners
        default_factory=lambda: [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)])
    speed: Positive = 0.2  # m/s
    corner_radius: Positive = 0.5  # m

    def __post_init__(self) -> None:
        corners = _polygon_corners(self.points)
        n = len(self.points)
        for i in range(n):
            a, b = self.points[i], self.points[(i + 1) % n]
            room = math.hypot(b[0] - a[0], b[1] - a[1])
            need = self.corner_radius * (math.tan(abs(corners[i][1]) / 2) + math.tan(abs(corners[(i + 1) % n][1]) / 2))
            if room == 0.0:
                raise ValueError(f"points[{i}] and points[{(i + 1) % n}] are the same point")
            if need > room:
                raise ValueError(f"corner_radius {self.corner_radius:g} m does not fit edge {i} ({room:.3g} m long, "
                                 f"its two corners need {need:.3g} m)")


def _polygon_corners(points: list[Point]) -> list[tuple[float, float]]:
    """(direction of the edge leaving vertex i, signed turn angle at vertex i) for each vertex."""
    n = len(points)
    dirs = [math.atan2(points[(i + 1) % n][1] - points[i][1], points[(i + 1) % n][0] - points[i][0])
            for i in range(n)]
    return [(dirs[i], math.remainder(dirs[i] - dirs[i - 1], 2 * math.pi)) for i in range(n)]


ReferenceParams = PaperParams | CircleParams | FigureEightParams | LineParams | WaypointParams | PolygonParams


class PaperReference:
    """The integrator xd_dot = A*sin(w t), yd_dot = A*cos(w t) from x_d(0) = y_d(0) = 0, so
    x_d = A/w (1 - cos w t), y_d = A/w sin w t ("a linear system with sinusoidal input";
    desired velocities within [-0.1, 0.1] m/s for A = 0.1)."""

    name = "paper"

    def __init__(self, params: PaperParams | None = None) -> None:
        p = params or PaperParams()
        self.amplitude, self.omega = float(p.amplitude), float(p.omega)

    def sample(self, t: float, out: list[float]) -> None:
        a, w = self.amplitude, self.omega
        s, c = math.sin(w * t), math.cos(w * t)
        out[0] = a / w * (1.0 - c)
        out[1] = a / w * s
        out[2] = a * s
        out[3] = a * c
        out[4] = a * w * c
        out[5] = -a * w * s


class CircleReference:
    """x_d = cx + R cos(w t + phi), y_d = cy + R sin(w t + phi): counter-clockwise for w > 0."""

    name = "circle"

    def __init__(self, params: CircleParams | None = None) -> None:
        p = params or CircleParams()
        self.radius, self.omega, self.phase = float(p.radius), float(p.omega), float(p.phase)
        self.center = (float(p.center[0]), float(p.center[1]))

    def sample(self, t: float, out: list[float]) -> None:
        r, w = self.radius, self.omega
        a = w * t + self.phase
        c, s = math.cos(a), math.sin(a)
        out[0] = self.center[0] + r * c
        out[1] = self.center[1] + r * s
        out[2] = -r * w * s
        out[3] = r * w * c
        out[4] = -r * w * w * c
        out[5] = -r * w * w * s


class FigureEightReference:
    """Lemniscate of Gerono: x_d = cx + A sin(w t), y_d = cy + B sin(2 w t) / 2."""

    name = "figure_eight"

    def __init__(self, params: FigureEightParams | None = None) -> None:
        p = params or FigureEightParams()
        self.width, self.height, self.omega = float(p.width), float(p.height), float(p.omega)
        self.center = (float(p.center[0]), float(p.center[1]))

    def sample(self, t: float, out: list[float]) -> None:
        a, b, w = self.width, self.height, self.omega
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        out[0] = self.center[0] + a * s1
        out[1] = self.center[1] + 0.5 * b * s2
        out[2] = a * w * c1
        out[3] = b * w * c2
        out[4] = -a * w * w * s1
        out[5] = -2.0 * b * w * w * s2


class LineReference:
    """Straight line at constant speed: p_d = start + speed * t * (cos heading, sin heading)."""

    name = "line"

    def __init__(self, params: LineParams | None = None) -> None:
        p = params or LineParams()
        self.start = (float(p.start[0]), float(p.start[1]))
        self._vx, self._vy = p.speed * math.cos(p.heading), p.speed * math.sin(p.heading)

    def sample(self, t: float, out: list[float]) -> None:
        out[0] = self.start[0] + self._vx * t
        out[1] = self.start[1] + self._vy * t
        out[2] = self._vx
        out[3] = self._vy
        out[4] = 0.0
        out[5] = 0.0


class WaypointReference:
    """A polyline through waypoints with smooth timing: each segment follows the quintic
    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero speed and acceleration at every waypoint, so
    position, velocity and acceleration are continuous), timed so the peak speed is `speed`."""

    name = "waypoints"

    def __init__(self, params: WaypointParams | None = None) -> None:
        p = params or WaypointParams()
        self.points = [(float(a), float(b)) for a, b in p.points]
        self._segments: list[tuple[float, float, tuple[float, float], tuple[float, float]]] = []
        t0 = 0.0
        for a, b in zip(self.points, self.points[1:], strict=False):
            duration = 1.875 * math.hypot(b[0] - a[0], b[1] - a[1]) / p.speed  # peak of ds/dtau is 15/8
            self._segments.append((t0, duration, a, b))
            t0 += duration
        self.duration = t0

    def sample(self, t: float, out: list[float]) -> None:
        seg = self._segments[-1]
        for candidate in self._segments:
            if t < candidate[0] + candidate[1]:
                seg = candidate
                break
        t0, dur, a, b = seg
        tau = min(max((t - t0) / dur, 0.0), 1.0)
        s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
        ds = 30.0 * tau * tau * (1.0 - tau) ** 2 / dur
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (dur * dur)
        dx, dy = b[0] - a[0], b[1] - a[1]
        out[0] = a[0] + dx * s
        out[1] = a[1] + dy * s
        out[2] = dx * ds
        out[3] = dy * ds
        out[4] = dx * dds
        out[5] = dy * dds


class PolygonReference:
    """PolygonParams: straight legs joined by arcs, travelled at `speed` from the middle of the
    first arc's exit (exact velocity; the acceleration is speed^2/R toward the arc's centre on an
    arc, zero on a leg)."""

    name = "polygon"

    def __init__(self, params: PolygonParams | None = None) -> None:
        p = params or PolygonParams()
        self.speed, radius = float(p.speed), float(p.corner_radius)
        pts = [(float(a), float(b)) for a, b in p.points]
        corners = _polygon_corners(pts)
        n = len(pts)
        self._segments: list[tuple[float, float, tuple]] = []  # (start s, length, geometry)
        s = 0.0
        for i in range(n):
            heading, _ = corners[i]
            turn = corners[(i + 1) % n][1]
            d = (math.cos(heading), math.sin(heading))
            t_in = radius * math.tan(abs(corners[i][1]) / 2)
            t_out = radius * math.tan(abs(turn) / 2)
            a, b = pts[i], pts[(i + 1) % n]
            start = (a[0] + d[0] * t_in, a[1] + d[1] * t_in)
            length = math.hypot(b[0] - a[0], b[1] - a[1]) - t_in - t_out
            self._segments.append((s, length, ("line", start, d)))
            s += length
            side = 1.0 if turn > 0 else -1.0  # +1: a left (counter-clockwise) turn
            entry = (b[0] - d[0] * t_out, b[1] - d[1] * t_out)
            centre = (entry[0] - side * d[1] * radius, entry[1] + side * d[0] * radius)
            angle0 = math.atan2(entry[1] - centre[1], entry[0] - centre[0])
            self._segments.append((s, radius * abs(turn), ("arc", centre, radius, angle0, side)))
            s += radius * abs(turn)
        self.length = s
        self._starts = [seg[0] for seg in self._segments]

    def sample(self, t: float, out: list[float]) -> None:
        s = (self.speed * t) % self.length
        seg = self._segments[bisect.bisect_right(self._starts, s) - 1]
        along, geo, v = s - seg[0], seg[2], self.speed
        if geo[0] == "line":
            _, (x0, y0), (dx, dy) = geo
            out[0], out[1], out[2], out[3], out[4], out[5] = x0 + dx * along, y0 + dy * along, v * dx, v * dy, 0.0, 0.0
            return
        _, (cx, cy), radius, angle0, side = geo
        a = angle0 + side * along / radius
        c, sn = math.cos(a), math.sin(a)
        out[0], out[1] = cx + radius * c, cy + radius * sn
        out[2], out[3] = -side * v * sn, side * v * c
        out[4], out[5] = -v * v / radius * c, -v * v / radius * sn


REFERENCES = {PaperParams: PaperReference, CircleParams: CircleReference, FigureEightParams: FigureEightReference,
              LineParams: LineReference, WaypointParams: WaypointReference, PolygonParams: PolygonReference}


def make_reference(params: ReferenceParams) -> Reference:
    return REFERENCES[type(params)](params)
