"""Reference trajectories (x_d, y_d) with exact first and second derivatives.

Each reference fills a preallocated list ``out`` with
``[x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot]`` at time t (world frame of SPEC section 1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

from controller_runtime.errors import ConfigError

REF_SIZE = 6


class Reference(Protocol):
    name: str

    def sample(self, t: float, out: list[float]) -> None: ...

    def describe(self) -> dict[str, Any]: ...


class PaperReference:
    """SPEC section 8 [choice]: the integrator xd_dot = A*sin(w t), yd_dot = A*cos(w t) from
    x_d(0) = y_d(0) = 0, so x_d = A/w (1 - cos w t), y_d = A/w sin w t ("a linear system with
    sinusoidal input"; desired velocities within [-0.1, 0.1] m/s for A = 0.1)."""

    name = "paper"

    def __init__(self, amplitude: float = 0.1, omega: float = 1.0) -> None:
        _positive("reference.omega", omega)
        _finite("reference.amplitude", amplitude)
        self.amplitude, self.omega = float(amplitude), float(omega)

    def sample(self, t: float, out: list[float]) -> None:
        a, w = self.amplitude, self.omega
        s, c = math.sin(w * t), math.cos(w * t)
        out[0] = a / w * (1.0 - c)
        out[1] = a / w * s
        out[2] = a * s
        out[3] = a * c
        out[4] = a * w * c
        out[5] = -a * w * s

    def describe(self) -> dict[str, Any]:
        return {"type": self.name, "amplitude": self.amplitude, "omega": self.omega}


class CircleReference:
    """x_d = cx + R cos(w t + phi), y_d = cy + R sin(w t + phi): counter-clockwise for w > 0."""

    name = "circle"

    def __init__(self, radius: float = 2.0, omega: float = 0.2, center: Sequence[float] = (0.0, 0.0),
                 phase: float = -math.pi / 2) -> None:
        _positive("reference.radius", radius)
        _finite("reference.omega", omega)
        self.radius, self.omega, self.phase = float(radius), float(omega), float(phase)
        self.center = _point("reference.center", center)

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

    def describe(self) -> dict[str, Any]:
        return {"type": self.name, "radius": self.radius, "omega": self.omega, "center": list(self.center),
                "phase": self.phase}


class FigureEightReference:
    """Lemniscate of Gerono: x_d = cx + A sin(w t), y_d = cy + B sin(2 w t) / 2."""

    name = "figure_eight"

    def __init__(self, width: float = 2.0, height: float = 1.0, omega: float = 0.2,
                 center: Sequence[float] = (0.0, 0.0)) -> None:
        _positive("reference.width", width)
        _positive("reference.height", height)
        _finite("reference.omega", omega)
        self.width, self.height, self.omega = float(width), float(height), float(omega)
        self.center = _point("reference.center", center)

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

    def describe(self) -> dict[str, Any]:
        return {"type": self.name, "width": self.width, "height": self.height, "omega": self.omega,
                "center": list(self.center)}


class LineReference:
    """Straight line at constant speed: p_d = start + speed * t * (cos heading, sin heading)."""

    name = "line"

    def __init__(self, start: Sequence[float] = (0.0, 0.0), heading: float = 0.0, speed: float = 0.2) -> None:
        _finite("reference.heading", heading)
        _finite("reference.speed", speed)
        self.start = _point("reference.start", start)
        self.heading, self.speed = float(heading), float(speed)
        self._vx, self._vy = speed * math.cos(heading), speed * math.sin(heading)

    def sample(self, t: float, out: list[float]) -> None:
        out[0] = self.start[0] + self._vx * t
        out[1] = self.start[1] + self._vy * t
        out[2] = self._vx
        out[3] = self._vy
        out[4] = 0.0
        out[5] = 0.0

    def describe(self) -> dict[str, Any]:
        return {"type": self.name, "start": list(self.start), "heading": self.heading, "speed": self.speed}


class WaypointReference:
    """A polyline through waypoints with smooth timing: each segment follows the quintic
    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero speed and acceleration at every waypoint, so
    position, velocity and acceleration are continuous), timed so the peak speed is `speed`."""

    name = "waypoints"

    def __init__(self, points: Sequence[Sequence[float]] = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0)),
                 speed: float = 0.2) -> None:
        _positive("reference.speed", speed)
        self.points = [_point(f"reference.points[{i}]", p) for i, p in enumerate(points)]
        if len(self.points) < 2:
            raise ConfigError("reference.points needs at least two waypoints")
        self.speed = float(speed)
        self._segments: list[tuple[float, float, tuple[float, float], tuple[float, float]]] = []
        t0 = 0.0
        for i, (a, b) in enumerate(zip(self.points, self.points[1:], strict=False)):
            length = math.hypot(b[0] - a[0], b[1] - a[1])
            if length == 0:
                raise ConfigError(f"reference.points[{i}] and [{i + 1}] are the same point")
            duration = 1.875 * length / speed  # peak of ds/dtau is 15/8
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

    def describe(self) -> dict[str, Any]:
        return {"type": self.name, "points": [list(p) for p in self.points], "speed": self.speed}


REFERENCES = {cls.name: cls for cls in (PaperReference, CircleReference, FigureEightReference, LineReference,
                                        WaypointReference)}


def make_reference(config: dict[str, Any]) -> Reference:
    """Build a reference from a scenario's [reference] table; unknown types and keys are refused."""
    config = dict(config)
    kind = config.pop("type", "paper")
    if kind not in REFERENCES:
        raise ConfigError(f"reference.type {kind!r} is not one of {', '.join(sorted(REFERENCES))}")
    cls = REFERENCES[kind]
    try:
        return cls(**config)
    except TypeError as exc:
        raise ConfigError(f"reference ({kind}): {exc}") from None


def _finite(name: str, value: float) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")


def _positive(name: str, value: float) -> None:
    _finite(name, value)
    if value <= 0:
        raise ConfigError(f"{name} must be > 0, got {value}")


def _point(name: str, value: Sequence[float]) -> tuple[float, float]:
    if len(value) != 2:
        raise ConfigError(f"{name} must be a pair [x, y], got {value!r}")
    for v in value:
        _finite(name, v)
    return float(value[0]), float(value[1])
