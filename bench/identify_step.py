"""The plant FMU's RK4 step inside acv identify's simulations (identify.fit.FIT_STEP): for each step,
what one 5 s window of an `identify` flight costs to simulate and how far its states are from
those of the scenario's own 0.1 ms step. `acv sim` flies the manoeuvre first (30 s, mismatched plant).

usage: python bench/identify_step.py [--windows N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from controller_runtime.identify import fit, report
from controller_runtime.identify.flight_data import read_flight
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.plants import plant_fmu_path
from controller_runtime.scenario import load_scenario

STEPS = (1e-4, 1e-3, 5e-3, 1e-2, 2e-2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=6, help="windows simulated per step (default 6)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = load_scenario("identify", overrides={"duration": 30.0, "model_mismatch.mass": 1.3,
                                                        "model_mismatch.friction": 0.7})
        flight = read_flight([run_cosim(scenario, Path(tmp) / "identify.mcap").log_path])
    nominal_sc = report.nominal_scenario(flight.scenario)
    base, fmu = nominal_sc.plant_parameters(), plant_fmu_path(nominal_sc)
    wins = fit.windows(flight)[:args.windows]
    x0 = [fit.initial_state(w, flight.ages) for w in wins]
    print(f"{len(wins)} windows of {fit.WINDOW_S:g} s at {flight.rate:g} Hz; FIT_STEP = {fit.FIT_STEP:g} s")
    print("| RK4 step | ms a window | farthest from the 0.1 ms step's states |")
    print("|---|---|---|")
    reference = None
    for step in STEPS:
        fit.FIT_STEP = step
        started = time.perf_counter()
        states = np.vstack([fit.simulate(fmu, base, {}, w, x) for w, x in zip(wins, x0, strict=True)])
        took = (time.perf_counter() - started) / len(wins)
        reference = states if reference is None else reference
        print(f"| {step * 1e3:g} ms | {took * 1e3:.1f} | {np.abs(states - reference).max():.1e} |")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("identify_step", "The plant's RK4 step inside acv identify's fit"):
        main()
