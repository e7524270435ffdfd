"""A random search over the underactuated FxTSMC's gains on one vehicle scenario: `draws` draws
(the first the scenario as it is), each gain drawn independently from its list below, each run
60 s in `acv sim`; prints the second-half RMS of each draw and, last, the best.

    python bench/gain_search.py [--scenario vehicle_gusts] [--draws 60] [--seed 1] [--set KEY=VALUE ...]

--link ardupilot|px4 flies each draw over that autopilot's link on the simulated clock
(runtime.link_emulation) at 50 Hz instead, scored as a SITL flight is, on the position as the
controller got it; --state-error LOG (repeatable: `acv sitl` logs) adds that flight's estimate
error tick by tick (log.estimate_error), and a draw's score is its worst over the logs.

--set (a JSON value) fixes a key under every draw. How the README's "nothing better than
0.0785 m" on the gusts was found (seeds 1 and 2, 60 each), on the centre of mass, as the scenario
was before the centre of percussion: --set controller.control_point=0 --set controller.heading_feedback=0.3
--set controller.observer_time=0.3 (the last two for the first draw; the others draw them).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
from pathlib import Path

import numpy as np
from vehicle_table import parse_sets

from controller_runtime.log.estimate_error import estimate_error
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.link_emulation import LINKS, fly
from controller_runtime.scenario import load_scenario, with_overrides

LINK_RATE = 50.0  # Hz, as acv sitl flies

SPACE = {"controller.observer_time": [0.05, 0.1, 0.2, 0.3, 0.5, 1.0],
         "controller.heading_feedback": [0.1, 0.2, 0.3, 0.45, 0.6],
         "controller.heading_bandwidth": [1.0, 1.5, 2.0, 3.0], "controller.alpha": [0.2, 0.3, 0.5, 0.8],
         "controller.beta": [0.05, 0.1, 0.2], "controller.k_T": [0.0, 0.02, 0.05, 0.1],
         "controller.k_M": [0.0005, 0.001, 0.002, 0.004], "controller.steerage_thrust": [0.03, 0.05, 0.08],
         "controller.guidance.approach_distance": [0.2, 0.3, 0.5, 0.8],
         "controller.guidance.approach_speed": [0.05, 0.1, 0.2], "controller.coulomb_smoothing": [0.01, 0.02, 0.05],
         "controller.alpha_psi": [0.3, 0.5, 1.0], "controller.beta_psi": [0.8, 1.5, 3.0]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="vehicle_gusts")
    parser.add_argument("--draws", type=int, default=60)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--link", choices=sorted(LINKS), help="fly over this autopilot's link (50 Hz)")
    parser.add_argument("--state-error", action="append", default=[], metavar="LOG",
                        help="an acv sitl log whose estimate error is replayed (with --link)")
    args = parser.parse_args(argv)
    if args.state_error and not args.link:
        parser.error("--state-error needs --link")
    fixed = parse_sets(args.set)
    errors = [estimate_error(read_run(path), LINK_RATE) for path in args.state_error] or [None]
    rng = random.Random(args.seed)
    best = (math.inf, {})
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.draws):
            gains = {k: rng.choice(v) for k, v in SPACE.items()} if i else {}
            scenario = load_scenario(args.scenario, overrides={**fixed, **gains})
            if args.link:
                scenario = with_overrides(scenario, rate=LINK_RATE)
                scores = [fly(scenario, LINKS[args.link], state_error=e).rms_as_measured for e in errors]
                rms, status = max(scores), " ".join(f"{x:.4f}" for x in scores)
            else:
                rms, status = _sim(scenario, Path(tmp))
            print(f"{rms:.4f} m  {status}  {json.dumps(gains)}", flush=True)
            if rms < best[0]:
                best = (rms, gains)
    print(f"best of {args.draws} draws on {args.scenario}: {best[0]:.4f} m with "
          f"{json.dumps(best[1]) if best[1] else 'its own gains'}")
    return 0


def _sim(scenario, tmp: Path) -> tuple[float, str]:
    """acv sim's RMS over the second half, and the run's status."""
    run = run_cosim(scenario, tmp / "run.mcap")
    if run.status != "completed":
        return math.nan, run.status
    ticks = read_run(run.log_path).ticks
    half = ticks["t"] >= scenario.duration / 2
    return math.sqrt(float(np.mean(ticks["x_e"][half] ** 2 + ticks["y_e"][half] ** 2))), run.status


if __name__ == "__main__":
    from results_page import results_page

    with results_page("gain_search", "A random search over the FxTSMC's gains"):
        sys.exit(main())
