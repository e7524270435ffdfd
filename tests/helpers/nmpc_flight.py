"""The NMPC flown through a real autopilot by `acv sitl --scenario vehicle_sitl_nmpc` (ArduPilot) or
`vehicle_px4_nmpc` (PX4), its solves in the planner process (runtime.planner): what every such
flight must show, whichever autopilot."""

from __future__ import annotations

from pathlib import Path

from controller_runtime.log.reader import read_run

SCENARIO = {"ardupilot": "vehicle_sitl_nmpc", "px4": "vehicle_px4_nmpc"}


def check_nmpc_flight(log: Path, duration: float) -> dict:
    """The solves beside the 50 Hz loop, never in it, and the plans flown. How well it tracks is
    not asserted: on a machine busy with another autopilot the planner (nice 19) falls seconds
    behind, which is what it is for (the loop keeps its period); bench/planner.py measures it."""
    record = read_run(log)
    r, ticks = record.result(), record.ticks
    assert r["nmpc_solves"] >= 5 and r["nmpc_plans_flown"] >= 5, r
    assert r["nmpc_solve_mean_us"] > 5_000, r  # the solves took tens of milliseconds: the planner's
    assert r["nmpc_late_plans"] <= r["nmpc_plans_flown"] and r["nmpc_plan_age_max_s"] > 0.0, r
    assert ticks["compute_us"].max() < 20_000, "a control tick took a 50 Hz period: it waited for a solve"
    assert ticks.size == round(duration * 50.0)
    return r
