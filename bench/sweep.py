"""Sweep throughput, measured side by side in one run on the same rows:

(a) a plain loop in this process over `acv sim`'s closed loop (sweep.runs.run_row, the function
    every Dask worker calls), the baseline with no scheduling at all;
(b) `run_sweep` on a LocalCluster of 1 single-threaded worker process;
(c) `run_sweep` on a LocalCluster of 2 workers.

For each: wall time, runs per second; for (c) the ratio to (b) (goal <= 0.7 on a 2-CPU machine)
and the parallel efficiency (b / (2 c)). What a run costs beyond its simulation: the scheduling
overhead per run ((b) - (a)) / runs, the cluster's start and stop, and the fixed cost of one run
(loading and instantiating the FMU, building the controller), from runs of one tick; goal: the
overhead per run under 10 % of a run's simulation.

usage: python bench/sweep.py [--runs 120] [--duration 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from controller_runtime.sweep import load_sweep, run_sweep
from controller_runtime.sweep.runs import run_row

SWEEP = """scenario = "paper"
[overrides]
duration = {duration}
"initial.x" = 0.0
"initial.y" = 0.0
[sweep]
mode = "random"
runs = {runs}
seed = 11
[sweep.vary]
"initial.u" = {{ uniform = [-2.0, 2.0] }}
"initial.v" = {{ uniform = [-2.0, 2.0] }}
"""


def _spec(tmp: Path, runs: int, duration: float):
    path = tmp / f"sweep-{runs}-{duration:g}.toml"
    path.write_text(SWEEP.format(runs=runs, duration=duration))
    return load_sweep(path)


def plain_loop(spec) -> tuple[float, list[float]]:
    tables = [spec.scenario_for(row).table for row in spec.rows]
    t0 = time.perf_counter()
    walls = []
    for i, table in enumerate(tables):
        row = run_row(i, table)
        assert row["status"] == "completed", row
        walls.append(row["wall_s"])
    return time.perf_counter() - t0, walls


def on_dask(spec, out: Path, workers: int) -> tuple[float, float, list[float]]:
    """(wall of the whole sweep, wall from the cluster ready to the last row written, each run's
    own wall time in its worker)."""
    marks: dict[str, float] = {}
    t0 = time.perf_counter()
    report = run_sweep(spec, out, workers=workers,
                       progress=lambda _p: marks.__setitem__("last", time.perf_counter()),
                       on_start=lambda _d, _n: marks.setdefault("ready", time.perf_counter()))
    wall = time.perf_counter() - t0
    assert report.ran == len(spec.rows) and report.failed == 0, report
    walls = [json.loads(line)["wall_s"] for line in (out / "rows.jsonl").read_text().splitlines()]
    return wall, marks["last"] - marks["ready"], walls


def fixed_cost(tmp: Path) -> float:
    """The median wall of a one-tick run: FMU load and instantiation, controller, metrics."""
    spec = _spec(tmp, 9, 0.001)
    tables = [spec.scenario_for(row).table for row in spec.rows]
    return statistics.median(run_row(i, t)["wall_s"] for i, t in enumerate(tables))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=120)
    parser.add_argument("--duration", type=float, default=5.0)
    args = parser.parse_args()
    print(f"bench/sweep.py: {args.runs} runs of the paper scenario, {args.duration:g} s at 1 kHz each, "
          f"{os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory(prefix="acv-bench-sweep-") as name:
        tmp = Path(name)
        spec = _spec(tmp, args.runs, args.duration)
        run_row(0, spec.scenario_for(spec.rows[0]).table)  # warm this process's imports and FMU build
        fixed = fixed_cost(tmp)
        loop_s, walls = plain_loop(spec)
        one_s, one_inside, one_walls = on_dask(spec, tmp / "one", 1)
        two_s, two_inside, _ = on_dask(spec, tmp / "two", 2)
    per_run = statistics.median(walls)
    sim = per_run - fixed
    print(f"{'':<28}{'wall s':>9}{'runs/s':>9}")
    for label, wall in (("plain loop, one process", loop_s), ("Dask, 1 worker", one_s), ("Dask, 2 workers", two_s)):
        print(f"{label:<28}{wall:>9.2f}{args.runs / wall:>9.2f}")
    ratio = two_s / one_s
    print(f"2 workers / 1 worker: {ratio:.2f} (goal <= 0.70), parallel efficiency {one_s / (2 * two_s):.0%}")
    overhead = (one_inside - loop_s) / args.runs
    in_worker = statistics.median(one_walls) - per_run
    print(f"a run: {per_run * 1e3:.1f} ms median in this process, {statistics.median(one_walls) * 1e3:.1f} ms in a "
          f"Dask worker; of it {fixed * 1e3:.1f} ms fixed (FMU load and instantiate, controller, metrics: a one-tick "
          f"run) and {sim * 1e3:.1f} ms simulation")
    print(f"beyond the simulation, per run: Dask {overhead * 1e3:.1f} ms ({overhead / sim:.1%} of the simulation; "
          f"{in_worker * 1e3:.1f} ms of it inside the worker's run, the rest the first run's imports and the "
          f"hand-offs), fixed cost {fixed / sim:.1%} (goal: together < 10 %: {(overhead + fixed) / sim:.1%})")
    print(f"cluster start and stop: {one_s - one_inside:.2f} s (1 worker), {two_s - two_inside:.2f} s (2 workers), "
          f"paid once a sweep")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("sweep", "acv sweep on Dask against a plain loop"):
        main()
