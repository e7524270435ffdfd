"""The summary table printed at the end of a run (and again by `acv replay`)."""

from __future__ import annotations

import math
from typing import Any


def _fmt(value: Any, unit: str = "") -> str:
    if isinstance(value, float):
        if math.isinf(value):
            return "not settled"
        text = f"{value:.4g}"
    else:
        text = str(value)
    return f"{text} {unit}".strip()


RUN_ROWS = (("overruns", "overruns (all tasks)", ""), ("missed_cycles", "missed cycles", ""),
            ("lateness_max_us", "max lateness", "us"), ("compute_mean_us", "controller mean", "us"),
            ("wall_s", "wall time", "s"), ("real_time_factor", "real-time factor", "x"))


def summary_lines(metrics: dict[str, Any], bound_s: float | None, run: dict[str, Any] | None = None) -> list[str]:
    """Rows of (quantity, value, paper bound)."""
    rows: list[tuple[str, str, str]] = []
    bound = f"<= {bound_s:.3g} s (2 T_max, eq. 32)" if bound_s else ""
    rows += [
        ("ticks", _fmt(metrics.get("ticks", 0)), ""),
        ("RMS position error", _fmt(metrics.get("rms_position_error_m", math.nan), "m"), ""),
        ("max position error", _fmt(metrics.get("max_position_error_m", math.nan), "m"), ""),
        ("RMS velocity error", _fmt(metrics.get("rms_velocity_error_mps", math.nan), "m/s"), ""),
        ("max velocity error", _fmt(metrics.get("max_velocity_error_mps", math.nan), "m/s"), ""),
        ("surfaces settled (|S| < 1e-3)", _fmt(metrics.get("settling_surfaces_s", math.inf), "s"),
         f"<= {bound_s / 2:.3g} s (T_max, eq. 28)" if bound_s else ""),
        ("velocity errors settled (< 1e-3)", _fmt(metrics.get("settling_velocity_s", math.inf), "s"), bound),
        ("position error settled (< 1e-3)", _fmt(metrics.get("settling_position_s", math.inf), "s"),
         "asymptotic (tanh guidance)"),
        ("peak thrust", _fmt(metrics.get("peak_thrust_N", math.nan), "N"), ""),
        ("peak rudder", _fmt(metrics.get("peak_rudder_rad", math.nan), "rad"), ""),
    ]
    if run:
        for key, label, unit in RUN_ROWS:
            if key in run:
                rows.append((label, _fmt(run[key], unit), ""))
    width = max(len(r[0]) for r in rows)
    vwidth = max(len(r[1]) for r in rows)
    return [f"  {name:<{width}}  {value:<{vwidth}}  {note}".rstrip() for name, value, note in rows]
