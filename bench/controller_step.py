"""Cost of one controller step (guidance + surfaces + equivalent control + reaching terms) in
microseconds, for the FxTSMC and the baselines, on states from the paper scenario.

usage: python bench/controller_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import time

from controller_runtime.control import CONTROLLERS, ActuatorLimits, VehicleModel, make_controller
from controller_runtime.control.references import PaperReference


def step_us(kind: str, steps: int, limits: ActuatorLimits) -> float:
    ctrl = make_controller(kind(), 1e-3, VehicleModel(), limits)
    ref, buf = PaperReference(), [0.0] * 6
    state = [0.5, -0.5, 0.3, 0.1, -0.05, 0.2]
    best = float("inf")
    for _ in range(5):  # best of five batches: the machine's noise only ever adds time
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * 1e-3
            ref.sample(t, buf)
            ctrl.step(t, state, buf)
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    print(f"{'controller':<22}{'paper mode us':>15}{'vehicle mode us':>17}")
    for kind in CONTROLLERS:
        paper = step_us(kind, args.steps, ActuatorLimits())
        vehicle = step_us(kind, args.steps, ActuatorLimits(enabled=True))
        print(f"{kind.__struct_config__.tag:<22}{paper:>15.2f}{vehicle:>17.2f}")
    print("(each step includes sampling the reference; best of 5 batches)")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("controller_step", "One controller step"):
        main()
