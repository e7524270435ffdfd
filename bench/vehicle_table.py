"""The README's vehicle table: each built-in vehicle scenario flown in `acv sim` (the plant FMU,
60 s at 1 kHz) by the underactuated FxTSMC and by the NMPC (`controller.type = "nmpc"`), the
RMS position error over the second half, the rudder's share of that half at its limit, every
command checked within the limits; for the NMPC its solve time per plan.

    python bench/vehicle_table.py [--scenarios vehicle,vehicle_figure_eight] [--controllers underactuated_fxtsmc,nmpc]
                                  [--set controller.feedforward=true ...]

--set KEY=VALUE (a JSON value: true, 0.02, "text") changes a key of every run, as the tables of
docs/vehicle_controller.md (virtual craft) and docs/nmpc.md were measured.

The optimum of each scenario is `bench/optimal_bound.py`'s (minutes a scenario: run it apart).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario

SCENARIOS = ("vehicle", "vehicle_figure_eight", "vehicle_waypoints", "vehicle_gusts")
CONTROLLERS = ("underactuated_fxtsmc", "nmpc")


def fly(name: str, controller: str, folder: Path, overrides: dict) -> dict:
    scenario = load_scenario(name, overrides={"controller.type": controller, **overrides})
    run = run_cosim(scenario, folder / f"{name}-{controller}.mcap")
    ticks = read_run(run.log_path).ticks
    half = ticks["t"] >= scenario.duration / 2
    lim = scenario.limits
    within = bool(ticks["thrust"].min() >= 0.0 and ticks["thrust"].max() <= lim.T_max
                  and np.abs(ticks["delta"]).max() <= lim.delta_max)
    return {"status": run.status, "within": within, "wall_s": run.wall_s,
            "rms": math.sqrt(float(np.mean(ticks["x_e"][half] ** 2 + ticks["y_e"][half] ** 2))),
            "rudder_at_limit": float(np.mean(np.abs(ticks["delta"][half]) >= lim.delta_max - 1e-9)),
            "solve_mean_ms": run.result.get("nmpc_solve_mean_us", 0.0) / 1e3,
            "solve_max_ms": run.result.get("nmpc_solve_max_us", 0.0) / 1e3,
            "overruns": run.result.get("overruns", {}).get("nmpc", 0), "solves": run.result.get("nmpc_solves", 0)}


def parse_sets(items: list[str]) -> dict:
    """--set KEY=VALUE items as scenario overrides, each VALUE read as JSON."""
    overrides = {}
    for item in items:
        key, _, value = item.partition("=")
        overrides[key] = json.loads(value)
    return overrides


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    overrides = parse_sets(args.set)
    bad = False
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios.split(","):
            for controller in args.controllers.split(","):
                r = fly(name, controller, Path(tmp), overrides)
                bad |= r["status"] != "completed" or not r["within"]
                extra = ""
                if r["solves"]:
                    extra = (f", {r['solves']} solves, {r['solve_mean_ms']:.0f} ms mean / "
                             f"{r['solve_max_ms']:.0f} ms max, {r['overruns']} past their budget (one interval)")
                print(f"{name:22s} {controller:22s} RMS 2nd half {r['rms']:.4f} m, rudder at its limit "
                      f"{r['rudder_at_limit']:.0%}, {r['status']}, commands within the limits: {r['within']}, "
                      f"{r['wall_s']:.1f} s{extra}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    from results_page import results_page

    with results_page("vehicle_table", "The vehicle scenarios flown by the FxTSMC and the NMPC"):
        sys.exit(main())
