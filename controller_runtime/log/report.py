"""The summary table printed at the end of a run, from its result (`acv.result`: the run's
timing and the tracking metrics), and printed again by `acv replay` from the log."""

from __future__ import annotations

import math
from typing import Any


def _fmt(value: Any, unit: str = "") -> str:
    """A value with its unit; a settling time that never came (inf in the run, null in the log's
    JSON) reads "not settled", a metric without ticks (NaN, null) "n/a"."""
    if value is None:
        return "not settled" if unit == "s" else "n/a"
    if isinstance(value, float):
        if math.isinf(value):
            return "not settled"
        if math.isnan(value):
            return "n/a"
        text = f"{value:.4g}"
    else:
        text = str(value)
    return f"{text} {unit}".strip()


def _timing_rows(result: dict[str, Any]) -> list[tuple[str, str, str]]:
    rows = []
    overruns = result.get("overruns")
    if isinstance(overruns, dict):
        detail = ", ".join(f"{name} {n}" for name, n in overruns.items() if n)
        rows.append(("task budget overruns", _fmt(sum(overruns.values())), detail))
    for key, label, unit in (("cycle_overruns", "cycle overruns (all tasks > period)", ""),
                             ("missed_cycles", "missed cycles (dropped by skips)", ""), ("skips", "skips", ""),
                             ("lateness_p99_us", "lateness p99", "us"), ("lateness_max_us", "max lateness", "us"),
                             ("compute_mean_us", "controller mean", "us"), ("wall_s", "wall time", "s")):
        if key in result:
            rows.append((label, _fmt(result[key], unit), ""))
    if result.get("nmpc_solves"):  # a planning controller: its solves, each a task run of its own
        rows.append(("NMPC solves", _fmt(result["nmpc_solves"]),
                     f"{_fmt(result.get('nmpc_failed_solves', 0))} stopped at max_iter or failed, "
                     f"{_fmt(result.get('nmpc_rescues', 0))} solved again from the reference"))
        rows.append(("NMPC solve mean / max", f"{result.get('nmpc_solve_mean_us', 0) / 1e3:.4g} / "
                     f"{result.get('nmpc_solve_max_us', 0) / 1e3:.4g} ms", ""))
        if "nmpc_plans_flown" in result:  # the plans as the control task flew them (control.nmpc, runtime.planner)
            rows.append(("NMPC plans flown", _fmt(result["nmpc_plans_flown"]),
                         f"{_fmt(result.get('nmpc_late_plans', 0))} late, budget "
                         f"{result.get('nmpc_plan_budget_s', 0):g} s ({_fmt(result.get('nmpc_planner_overruns', 0))} "
                         "solves over it)"))
            rows.append(("NMPC plan age mean / max", f"{result.get('nmpc_plan_age_mean_s', 0) * 1e3:.4g} / "
                         f"{result.get('nmpc_plan_age_max_s', 0) * 1e3:.4g} ms",
                         f"{_fmt(result.get('nmpc_fallback_ticks', 0))} ticks on the safe law (no plan to fly)"))
    wall, duration = result.get("wall_s"), result.get("duration_s")
    if wall and duration:
        rows.append(("real-time factor", _fmt(duration / wall, "x"), ""))
    return rows


def summary_lines(result: dict[str, Any], bound_s: float | None, timing: bool = True) -> list[str]:
    """Rows of (quantity, value, paper bound)."""
    bound = f"<= {bound_s:.3g} s (2 T_max, eq. 32)" if bound_s else ""
    rows: list[tuple[str, str, str]] = [
        ("ticks", _fmt(result.get("ticks", 0)), ""),
        ("RMS position error", _fmt(result.get("rms_position_error_m", math.nan), "m"), ""),
        ("max position error", _fmt(result.get("max_position_error_m", math.nan), "m"), ""),
        ("RMS velocity error", _fmt(result.get("rms_velocity_error_mps", math.nan), "m/s"), ""),
        ("max velocity error", _fmt(result.get("max_velocity_error_mps", math.nan), "m/s"), ""),
        ("surfaces settled (|S| < 1e-3)", _fmt(result.get("settling_surfaces_s", math.inf), "s"),
         f"<= {bound_s / 2:.3g} s (T_max, eq. 28)" if bound_s else ""),
        ("velocity errors settled (< 1e-3)", _fmt(result.get("settling_velocity_s", math.inf), "s"), bound),
        ("position error settled (< 1e-3)", _fmt(result.get("settling_position_s", math.inf), "s"),
         "asymptotic (tanh guidance)"),
        ("peak thrust", _fmt(result.get("peak_thrust_N", math.nan), "N"), ""),
        ("peak rudder", _fmt(result.get("peak_rudder_rad", math.nan), "rad"), ""),
    ]
    if result.get("stale_ticks"):
        rows.append(("ticks without fresh telemetry (neutral)", _fmt(result["stale_ticks"]), ""))
    if timing:
        rows += _timing_rows(result)
    width = max(len(r[0]) for r in rows)
    vwidth = max(len(r[1]) for r in rows)
    return [f"  {name:<{width}}  {value:<{vwidth}}  {note}".rstrip() for name, value, note in rows]
