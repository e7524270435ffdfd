"""The underactuated FxTSMC around its chosen gains on one scenario (docs/vehicle_controller.md,
the centre of percussion): every combination of the tracked point (share of the way to the rudder's centre of
percussion), the sideslip's lag, the heading's share of the feedback and the observer's time,
each flown 60 s in `acv sim`; prints the second-half RMS of each, then for each point how many of
its combinations are within the goal, their median and their worst.

    python bench/control_point_grid.py [--scenario vehicle_gusts] [--goal 0.03] [--jobs 2]

How the README's "17 of 27 within 0.03 m" at the centre of percussion on vehicle_gusts was
measured (81 runs, about 5 minutes on two cores).
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from vehicle_table import fly

GRID = {"controller.control_point": [0.8, 1.0, 1.2], "controller.sideslip_time": [20.0, 40.0, 80.0],
        "controller.heading_feedback": [0.5, 0.6, 0.7], "controller.observer_time": [0.05, 0.1, 0.15]}


def _one(job: tuple[str, dict]) -> tuple[dict, dict]:
    name, overrides = job
    with tempfile.TemporaryDirectory() as tmp:
        return overrides, fly(name, "underactuated_fxtsmc", Path(tmp), overrides)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="vehicle_gusts")
    parser.add_argument("--goal", type=float, default=0.03, help="RMS over the second half [m]")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    jobs = [(args.scenario, dict(zip(GRID, values, strict=True))) for values in itertools.product(*GRID.values())]
    by_point: dict[float, list[float]] = {}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for overrides, r in pool.map(_one, jobs):
            rms = r["rms"] if r["status"] == "completed" and r["within"] else float("inf")
            by_point.setdefault(overrides["controller.control_point"], []).append(rms)
            keys = ", ".join(f"{k.split('.')[-1]} {v:g}" for k, v in overrides.items())
            print(f"{rms:.4f} m  rudder at its limit {r['rudder_at_limit']:.1%}  {r['status']}  {keys}", flush=True)
    for point, values in sorted(by_point.items()):
        within = sum(v <= args.goal for v in values)
        print(f"control_point {point:g}: {within} of {len(values)} within {args.goal:g} m, median "
              f"{statistics.median(values):.4f} m, worst {max(values):.4f} m")
    return 0


if __name__ == "__main__":
    from results_page import results_page

    with results_page("control_point_grid", "The FxTSMC around its gains on the gusts, by tracked point"):
        sys.exit(main())
