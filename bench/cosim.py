"""Co-simulation speed and wall-clock timing.

(1) The paper scenario, 10 s at 1 kHz with full MCAP logging, as fast as possible: wall time and
    real-time factor, beside fmpy's own `simulate_fmu` driving the same FMU open loop for the
    same 10 s with the same inputs (the commands the closed loop logged), and their ratio
    (goal: closed loop / fmpy open loop <= 1.0).
(2) A wall-clock run at 1 kHz with logging (60 s by default): p50, p99 and max lateness of the
    cycle starts and missed cycles (goal: none missed, max lateness under 200 us).

usage: python bench/cosim.py [--wall-seconds S] [--repeat N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario, with_overrides
from fmu_plant.build import ensure_fmu


def closed_loop(tmp: Path, fmu: Path) -> tuple[float, np.ndarray]:
    scenario = load_scenario("paper")
    t0 = time.perf_counter()
    result = run_cosim(scenario, tmp / "bench.mcap", fmu_path=fmu)  # includes finishing the log
    wall = time.perf_counter() - t0
    assert result.status == "completed", result.message
    return wall, read_run(result.log_path).ticks


def fmpy_open_loop(fmu: Path, ticks: np.ndarray) -> float:
    names = ("T", "delta", "F_wu", "F_wv", "M_wr")
    table = np.zeros(ticks.size, dtype=[("time", float)] + [(n, float) for n in names])
    table["time"], table["T"], table["delta"] = ticks["t"], ticks["thrust"], ticks["delta"]
    t0 = time.perf_counter()
    simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=10.0, output_interval=1e-3, input=table,
                 start_values={"x0": 0.5, "y0": -0.5}, output=["x", "y", "theta", "u", "v", "r"])
    return time.perf_counter() - t0


def wall_clock(tmp: Path, fmu: Path, seconds: float) -> dict:
    scenario = with_overrides(load_scenario("paper"), duration=seconds)
    result = run_cosim(scenario, tmp / "wall.mcap", realtime=True, fmu_path=fmu)
    return {**result.result, "scheduler": result.scheduler}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wall-seconds", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=3, help="best of N for part (1)")
    args = parser.parse_args()
    fmu = ensure_fmu(3)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        closed, ticks = min(closed_loop(tmp, fmu) for _ in range(args.repeat))
        open_loop = min(fmpy_open_loop(fmu, ticks) for _ in range(args.repeat))
        print(f"(1) paper scenario, 10 s at 1 kHz (best of {args.repeat})")
        print(f"    acv closed loop, full MCAP logging  {closed:7.3f} s wall   real-time factor {10 / closed:6.1f}")
        rtf = 10 / open_loop
        print(f"    fmpy simulate_fmu, open loop        {open_loop:7.3f} s wall   real-time factor {rtf:6.1f}")
        print(f"    ratio closed / open loop: {closed / open_loop:.2f}  (goal <= 1.0)")
        print(f"(2) wall clock, 1 kHz for {args.wall_seconds:g} s with logging")
        w = wall_clock(tmp, fmu, args.wall_seconds)
        print(f"    scheduler: {w['scheduler']}")
        print(f"    cycles {w['cycles']}, missed {w['missed_cycles']}, lateness p50 {w['lateness_p50_us']:.1f} us, "
              f"p99 {w['lateness_p99_us']:.1f} us, max {w['lateness_max_us']:.1f} us  (goal: 0 missed, max < 200 us)")
        print(f"    task overruns {w['overruns']}, log rows dropped {w['dropped']}")


if __name__ == "__main__":
    main()
