"""fmpy's own `simulate_fmu` driving the plant FMU open loop: the baseline process of
bench/cosim.py (1). Reads the inputs (a structured .npy of time, T, delta) and the start values
(JSON) the closed loop used, simulates co-simulation at the same 1 ms output interval, and prints
the final position so the run cannot be optimized away.

usage: python bench/fmpy_open_loop.py FMU INPUTS.npy START_VALUES.json STOP_TIME
"""

from __future__ import annotations

import json
import sys

import numpy as np
from fmpy import simulate_fmu


def main(fmu: str, inputs: str, start_values: str, stop_time: str) -> None:
    table = np.load(inputs)
    with open(start_values) as f:
        start = json.load(f)
    result = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=float(stop_time), output_interval=1e-3,
                          input=table, start_values=start, output=["x", "y", "theta", "u", "v", "r"])
    print(f"x {result['x'][-1]:.9f} y {result['y'][-1]:.9f}")


if __name__ == "__main__":
    main(*sys.argv[1:5])
