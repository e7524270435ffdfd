"""What the NMPC's planner process costs the control task on the wall clock, measured side by
side in one run: acv sim --realtime of the vehicle scenario with its own controller (no planner)
and with the NMPC (its solves in runtime.planner's process), and the NMPC on the simulated clock
with the same plan_budget, whose RMS the wall clock's is compared with.

usage: python bench/planner.py [--duration S] [--budget S] [--rate HZ] [--scenario NAME ...] [--no-baseline]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario


def _row(label: str, run, settle: float) -> tuple[str, float]:
    ticks, r = read_run(run.log_path).ticks, run.result
    late = ticks["t"] >= settle
    rms = math.sqrt(float(np.mean(ticks["x_e"][late] ** 2 + ticks["y_e"][late] ** 2)))
    c = ticks["compute_us"]
    plans = (f"{r['nmpc_plans_flown']:.0f} flown, {r['nmpc_late_plans']:.0f} late, {r['nmpc_planner_overruns']:.0f} "
             f"over budget, solve {r['nmpc_solve_mean_us'] / 1e3:.0f} / {r['nmpc_solve_max_us'] / 1e3:.0f} ms"
             if "nmpc_plans_flown" in r else "")
    return (f"| {label} | {run.status} | {np.mean(c):.0f} / {c.max():.0f} us | {r.get('lateness_p99_us', 0):.0f} / "
            f"{r.get('lateness_max_us', 0):.0f} us | {r.get('missed_cycles', 0)} | {r.get('cycle_overruns', 0)} | "
            f"{rms:.3g} m | {plans} |"), rms


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--budget", type=float, default=0.15, help="the NMPC's plan_budget [s]")
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    ap.add_argument("--scenario", action="append", help="built-in scenario (default: vehicle)")
    ap.add_argument("--no-baseline", action="store_true", help="leave out the run with the scenario's own controller")
    args = ap.parse_args()
    settle = args.duration / 2
    base = {"duration": args.duration, "rate": args.rate}
    nmpc = {**base, "controller.type": "nmpc", "controller.plan_budget": args.budget}
    print(f"{args.duration:g} s at {args.rate:g} Hz, plan_budget {args.budget:g} s; RMS position error over the "
          "second half")
    print("| scenario | run | status | control tick mean / max | lateness p99 / max | missed | cycle overruns | RMS "
          "| plans |")
    print("|---|---|---|---|---|---|---|---|---|")
    runs = [("wall clock, its own controller", base, True)] * (not args.no_baseline) + [
        ("wall clock, NMPC with the planner process", nmpc, True), ("simulated clock, NMPC, same budget", nmpc, False)]
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenario or ["vehicle"]:
            rms = {}
            for label, over, realtime in runs:
                run = run_cosim(load_scenario(name, overrides=over), Path(tmp) / "run.mcap", realtime=realtime)
                line, rms[label] = _row(label, run, settle)
                print(f"| {name} {line}")
            wall, sim = rms[runs[-2][0]], rms[runs[-1][0]]
            print(f"| {name} | NMPC RMS, wall clock over simulated clock: {wall / sim:.2f} | | | | | | | |")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("planner", "The control task's lateness with and without the planner"):
        main()
