"""Co-simulation speed and wall-clock timing, each measured side by side with its baseline in
the same run.

(1) Speed as a user sees it: `acv sim --scenario paper` (10 s at 1 kHz, full MCAP logging, the
    summary printed) as a whole process, beside a whole process of fmpy's own `simulate_fmu`
    driving the same FMU open loop with the same inputs (the commands the closed loop logged) and
    start values (bench/fmpy_open_loop.py), and beside both the same `acv sim` with its tick loop
    in Python (ACV_NATIVE=0, what runtime/native_loop.py replaces). They run alternately; medians
    of N rounds and their ratio (goal: acv / fmpy <= 1.1). (1b) the same for a long run, --long-seconds (300, one pair
    by default; goal <= 0.35: the loop's own cost per tick, start-up no longer counting).
(2) Wall-clock timing: a bare sleep-then-spin loop at 1 kHz doing nothing and the runtime's
    closed loop at 1 kHz with logging, alternately in rounds under the same real-time settings:
    missed periods per second and lateness p50 / p99 / max of both (medians of the rounds) (goals: the runtime's missed
    per second <= 2 x the bare loop's + 1, its p99 <= 1.5 x the bare loop's).

usage: python bench/cosim.py [--pairs N] [--long-seconds S] [--long-pairs N] [--wall-seconds S] [--rounds R]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.executive import LatencyHistogram
from controller_runtime.runtime.realtime import realtime_settings
from controller_runtime.scenario import load_scenario, with_overrides
from fmu_plant.build import ensure_fmu

ROOT = Path(__file__).resolve().parent.parent


def _timed(cmd: list[str], env: dict[str, str] | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, env=env)
    return time.perf_counter() - t0


def speed(tmp: Path, fmu: Path, pairs: int, seconds: float, goal: float, label: str) -> None:
    """acv sim and simulate_fmu as whole processes on the paper scenario run for `seconds`."""
    scenario = with_overrides(load_scenario("paper"), duration=seconds)
    first = tmp / f"inputs-{seconds:g}.mcap"
    sim = [sys.executable, "-m", "controller_runtime.cli", "sim", "--scenario", "paper", "--duration", f"{seconds:g}"]
    subprocess.run([*sim, "--out", str(first)], check=True, capture_output=True, cwd=ROOT)
    ticks = read_run(first).ticks
    table = np.zeros(ticks.size, dtype=[("time", float), ("T", float), ("delta", float)])
    table["time"], table["T"], table["delta"] = ticks["t"], ticks["thrust"], ticks["delta"]
    np.save(tmp / "inputs.npy", table)
    (tmp / "start.json").write_text(json.dumps(scenario.plant_parameters()))
    fmpy_cmd = [sys.executable, str(ROOT / "bench" / "fmpy_open_loop.py"), str(fmu), str(tmp / "inputs.npy"),
                str(tmp / "start.json"), f"{seconds:g}"]
    acv_s, fmpy_s, py_s = [], [], []
    python_loop = {**os.environ, "ACV_NATIVE": "0"}  # the same run with the tick loop in Python
    for i in range(pairs):
        order = [([*sim, "--out", str(tmp / f"run{i}.mcap")], acv_s, None), (fmpy_cmd, fmpy_s, None),
                 ([*sim, "--out", str(tmp / f"py{i}.mcap")], py_s, python_loop)]
        for cmd, into, env in order if i % 2 == 0 else order[::-1]:
            into.append(_timed(cmd, env))
    a, f = statistics.median(acv_s), statistics.median(fmpy_s)
    wall = read_run(tmp / "run0.mcap").result()["wall_s"]
    print(f"{label} paper scenario, {seconds:g} s at 1 kHz, whole processes (median of {pairs} pairs, run alternately)")
    print(f"    acv sim, full MCAP logging    {a:6.3f} s   (each: {', '.join(f'{x:.3f}' for x in acv_s)}; "
          f"control loop {wall:.3f} s, {wall / ticks.size * 1e6:.1f} us per tick)")
    print(f"    fmpy simulate_fmu, open loop  {f:6.3f} s   (each: {', '.join(f'{x:.3f}' for x in fmpy_s)}; "
          f"{f / ticks.size * 1e6:.1f} us per tick)")
    p_wall = read_run(tmp / "py0.mcap").result()["wall_s"]
    print(f"    acv sim, tick loop in Python  {statistics.median(py_s):6.3f} s   (ACV_NATIVE=0; control loop "
          f"{p_wall:.3f} s, {p_wall / ticks.size * 1e6:.1f} us per tick)")
    print(f"    ratio acv / fmpy: {a / f:.2f}  (goal <= {goal:g}); with the loop in Python "
          f"{statistics.median(py_s) / f:.2f}", flush=True)


def bare_loop(seconds: float, rate: float = 1000.0, spin_us: float = 200.0) -> dict:
    """Sleep to spin_us before each deadline, spin the rest, do nothing; late starts skip as the
    executive does. Independent of the executive's code: the floor this machine gives."""
    period = round(1e9 / rate)
    n, hist, missed = round(seconds * rate), LatencyHistogram(), 0
    t0 = time.perf_counter_ns() + period
    k = 0
    while k < n:
        deadline = t0 + k * period
        remaining = deadline - time.perf_counter_ns()
        if remaining > spin_us * 1e3:
            time.sleep((remaining - spin_us * 1e3) * 1e-9)
        while time.perf_counter_ns() < deadline:
            pass
        late = time.perf_counter_ns() - deadline
        if late >= period:
            skipped = min(late // period, n - 1 - k)
            k += skipped
            missed += skipped
        hist.add(late)
        k += 1
    return {"missed_cycles": missed, "lateness_p50_us": hist.percentile_us(50),
            "lateness_p99_us": hist.percentile_us(99), "lateness_max_us": hist.max_ns / 1e3}


def wall_clock(tmp: Path, fmu: Path, seconds: float, rounds: int) -> None:
    """Bare loop and runtime alternately, `rounds` times `seconds / rounds` each, so a machine
    whose timing drifts (a VM's neighbours) affects both alike; medians of the rounds."""
    scenario = with_overrides(load_scenario("paper"), duration=seconds / rounds)
    bare, run = [], []
    for _ in range(rounds):
        with realtime_settings(True) as rt:
            bare.append(bare_loop(seconds / rounds))
        run.append(run_cosim(scenario, tmp / "wall.mcap", realtime=True, fmu_path=fmu).result)
    print(f"(2) wall clock, 1 kHz, {rounds} rounds of {seconds / rounds:g} s each ({rt.description}); medians")
    med = {}
    for name, rs in (("bare loop", bare), ("acv runtime, logging", run)):
        m = med[name] = {k: statistics.median(r[k] for r in rs) for k in
                         ("missed_cycles", "lateness_p50_us", "lateness_p99_us", "lateness_max_us")}
        per_s = m["missed_cycles"] / (seconds / rounds)
        print(f"    {name:22s} missed {per_s:6.2f}/s   lateness p50 {m['lateness_p50_us']:7.1f} us   p99 "
              f"{m['lateness_p99_us']:7.1f} us   max {m['lateness_max_us']:8.1f} us")
    b, r = med["bare loop"], med["acv runtime, logging"]
    m_ok = r["missed_cycles"] <= 2 * b["missed_cycles"] + seconds / rounds
    p_ok = r["lateness_p99_us"] <= 1.5 * max(b["lateness_p99_us"], 1.0)
    print(f"    goals: missed/s <= 2 x bare + 1: {'met' if m_ok else 'NOT met'}; p99 <= 1.5 x bare: "
          f"{'met' if p_ok else 'NOT met'}; cycle overruns {sum(x['cycle_overruns'] for x in run)}, "
          f"rows dropped {sum(x['dropped'] for x in run)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--long-seconds", type=float, default=300.0, help="(1b)'s run; 0 skips it")
    parser.add_argument("--long-pairs", type=int, default=1)
    parser.add_argument("--wall-seconds", type=float, default=60.0)
    parser.add_argument("--rounds", type=int, default=3, help="alternations of bare loop and runtime in (2)")
    args = parser.parse_args()
    fmu = ensure_fmu(3)
    with tempfile.TemporaryDirectory() as tmp_name:
        speed(Path(tmp_name), fmu, args.pairs, 10.0, 1.1, "(1)")
        if args.long_seconds > 0:
            speed(Path(tmp_name), fmu, args.long_pairs, args.long_seconds, 0.35, "(1b)")
        if args.wall_seconds > 0:
            wall_clock(Path(tmp_name), fmu, args.wall_seconds, args.rounds)


if __name__ == "__main__":
    from results_page import results_page

    with results_page("cosim", "acv sim against fmpy's simulate_fmu; the wall clock against a bare loop"):
        main()
