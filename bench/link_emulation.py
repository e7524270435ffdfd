"""Each controller through each autopilot, against its simulated-clock figure over the same link:
the scenario flown by runtime.link_emulation (the link's delays and EKF3's velocity gain as
measured, the heading in [-pi, pi], the NMPC's solve taking exactly its plan_budget) and, with
`--fly N`, N times by `acv sitl` through the real SITL (its solves in the planner process beside
the 50 Hz loop; PX4's flights on sensor noise seeds 1..N). RMS position error over the second
half, two ways: of the position the controller got (the vehicle's own LOCAL_POSITION_NED, its age
old, against the reference of the tick: the measure of every SITL figure in the docs) and of the
plant's true position (/sitl/plant).

Each flight also gets its twin: the same scenario over the same link on the simulated clock with
that flight's own estimate error replayed tick by tick (log.estimate_error: the autopilot's state
less the plant's, its ages, noise and bias in it). The twin differs from the flight only in the
clock, the planner's process and the estimator's response to the flight's own motion, so the
flight over its twin is what the wall clock costs.

usage: python bench/link_emulation.py [--duration S] [--fly N] [--autopilot ardupilot|px4 ...]
                                      [--controller fxtsmc|nmpc ...] [--write-page]
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from vs_ardupilot import bridge_errors

from controller_runtime.log import sitl_plant
from controller_runtime.log.estimate_error import estimate_error
from controller_runtime.log.reader import read_run
from controller_runtime.runtime.link_emulation import LINKS, fly
from controller_runtime.scenario import load_scenario, with_overrides

ROOT = Path(__file__).resolve().parent.parent
RATE = 50.0
SCENARIOS = {("ardupilot", "fxtsmc"): "vehicle_sitl", ("ardupilot", "nmpc"): "vehicle_sitl_nmpc",
             ("px4", "fxtsmc"): "vehicle_px4", ("px4", "nmpc"): "vehicle_px4_nmpc"}


def sitl_flight(autopilot: str, scenario: str, duration: float, log: Path, seed: int = 1) -> dict:
    """One `acv sitl` flight (PX4's sensors on their noise seed `seed`): both RMS figures over its
    second half, its counts, and its twin's."""
    cmd = [sys.executable, "-m", "controller_runtime.cli", "sitl", "--autopilot", autopilot, "--scenario", scenario,
           "--duration", str(duration), "--out", str(log), *(["--seed", str(seed)] if autopilot == "px4" else [])]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=duration + 300)
    if done.returncode != 0:
        return {"failed": f"exit {done.returncode}: {done.stdout.strip().splitlines()[-1:]}"}
    record = read_run(log)
    ticks, r = record.ticks, record.result()
    measured, _ = bridge_errors(ticks, duration)
    keep = (ticks["t"] >= duration / 2) & (ticks["lateness_us"] >= 0)
    plant = sitl_plant.table(record.messages.get(sitl_plant.TOPIC, []))
    true = math.nan
    if len(plant):  # the plant's state at each tick's wall-clock time, against the tick's reference
        i = np.clip(np.searchsorted(plant[:, 0], record.tick_log_ns), 0, len(plant) - 1)
        ex, ey = (plant[i, 2] - ticks["x_d"])[keep], (plant[i, 3] - ticks["y_d"])[keep]
        true = math.sqrt(float(np.mean(ex ** 2 + ey ** 2)))
    twin = fly(with_overrides(load_scenario(scenario), rate=RATE, duration=duration), LINKS[autopilot],
               state_error=estimate_error(record, RATE))
    return {"measured": measured, "true": true, "twin": twin, "missed": r.get("missed_cycles", 0),
            "overruns": r.get("cycle_overruns", 0), "longest_ms": float(ticks["compute_us"].max()) / 1e3,
            "plans": (f"{r['nmpc_plans_flown']:.0f} flown, {r['nmpc_late_plans']:.0f} late, solve "
                      f"{r['nmpc_solve_mean_us'] / 1e3:.0f} ms mean" if "nmpc_plans_flown" in r else "")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--fly", type=int, default=0, help="acv sitl flights of each row (default 0: emulation only)")
    ap.add_argument("--autopilot", action="append", choices=("ardupilot", "px4"))
    ap.add_argument("--controller", action="append", choices=("fxtsmc", "nmpc"))
    args = ap.parse_args()
    print(f"{args.duration:g} s at {RATE:g} Hz; RMS position error over the second half [m], of the position as the "
          "controller got it / of the plant's true position")
    print("| autopilot | controller (scenario) | run | as measured | true | control ticks | plans |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for autopilot in args.autopilot or ["ardupilot", "px4"]:
            for controller in args.controller or ["fxtsmc", "nmpc"]:
                name = SCENARIOS[autopilot, controller]
                row = f"| {autopilot} | {controller} ({name}) |"
                emulated = fly(with_overrides(load_scenario(name), rate=RATE, duration=args.duration), LINKS[autopilot])
                r = emulated.report
                plans = (f"{r['nmpc_plans_flown']:.0f} flown, {r['nmpc_late_plans']:.0f} late (budget "
                         f"{r['nmpc_plan_budget_s']:g} s)" if r else "")
                print(f"{row} emulated link, simulated clock | {emulated.rms_as_measured:.3f} | {emulated.rms:.3f} | "
                      f"| {plans} |", flush=True)
                for k in range(args.fly):
                    f = sitl_flight(autopilot, name, args.duration, Path(tmp) / f"{autopilot}-{controller}-{k}.mcap",
                                    seed=k + 1)
                    if "failed" in f:
                        print(f"{row} acv sitl {k + 1} | {f['failed']} | | | |", flush=True)
                        continue
                    twin = f["twin"]
                    print(f"{row} its twin (simulated clock, its estimate error replayed) | "
                          f"{twin.rms_as_measured:.3f} | {twin.rms:.3f} | | |", flush=True)
                    ratio = (f"{f['measured'] / twin.rms_as_measured:.2f}x its twin, "
                             f"{f['measured'] / emulated.rms_as_measured:.2f}x the emulated link")
                    print(f"{row} acv sitl {k + 1} ({ratio}) | {f['measured']:.3f} | {f['true']:.3f} | {f['overruns']} "
                          f"overruns, {f['missed']} missed, longest {f['longest_ms']:.1f} ms | {f['plans']} |",
                          flush=True)


if __name__ == "__main__":
    from results_page import results_page

    with results_page("link_emulation", "Each controller through each autopilot against the simulated clock"):
        main()
