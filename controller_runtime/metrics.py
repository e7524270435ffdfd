"""Run metrics from the logged ticks: what `acv sim` prints and `acv replay` prints again."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

SETTLE_THRESHOLD = 1e-3


def settling_time(t: np.ndarray, signal: np.ndarray, threshold: float = SETTLE_THRESHOLD) -> float:
    """First time after which |signal| stays below threshold to the end; inf if it never does."""
    above = np.flatnonzero(np.abs(signal) >= threshold)
    if above.size == 0:
        return float(t[0]) if t.size else math.inf
    last = above[-1]
    return float(t[last + 1]) if last + 1 < t.size else math.inf


def run_metrics(ticks: np.ndarray) -> dict[str, Any]:
    """RMS / max errors, settling times (position, velocity, surfaces), peak commands, timing."""
    if ticks.size == 0:
        return {"ticks": 0}
    t = ticks["t"]
    pos = np.hypot(ticks["x_e"], ticks["y_e"])
    vel = np.hypot(ticks["e_u"], ticks["e_v"])
    surf = np.maximum(np.abs(ticks["s1"]), np.abs(ticks["s2"]))
    return {
        "ticks": int(ticks.size),
        "duration_s": float(t[-1] - t[0]) + (float(t[1] - t[0]) if t.size > 1 else 0.0),
        "rms_position_error_m": float(np.sqrt(np.mean(pos**2))),
        "max_position_error_m": float(pos.max()),
        "rms_velocity_error_mps": float(np.sqrt(np.mean(vel**2))),
        "max_velocity_error_mps": float(vel.max()),
        "final_position_error_m": float(pos[-1]),
        "settling_position_s": settling_time(t, pos),
        "settling_velocity_s": settling_time(t, vel),
        "settling_surfaces_s": settling_time(t, surf),
        "peak_thrust_N": float(np.abs(ticks["thrust"]).max()),
        "peak_rudder_rad": float(np.abs(ticks["delta"]).max()),
        "lateness_max_us": float(ticks["lateness_us"].max()),
        "compute_mean_us": float(ticks["compute_us"].mean()),
        "compute_max_us": float(ticks["compute_us"].max()),
    }
