"""Which part of an autopilot's estimate error costs a flight: the flight's twin (its scenario over
the autopilot's link on the simulated clock, the flight's own estimate error replayed tick by
tick: log.estimate_error, runtime.link_emulation) with the whole error, none of it, and each part
alone (position, heading, velocity, yaw rate). Prints, per log, the RMS over the second half of the
position as the controller got it (the measure of every SITL figure) and the share of ticks with
the rudder at its stop.

    python bench/estimate_error_parts.py LOG.mcap [LOG2.mcap ...] --link px4 [--scenario vehicle_px4]
                                         [--set KEY=VALUE ...]

LOG: `acv sitl` logs (ticks and /sitl/plant). --scenario is what the twin flies (default: the
scenario each log flew, by its name); --set (a JSON value) changes a key of it.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from vehicle_table import parse_sets

from controller_runtime.log.estimate_error import estimate_error
from controller_runtime.log.reader import read_run
from controller_runtime.runtime.link_emulation import LINKS, fly
from controller_runtime.scenario import load_scenario, with_overrides

RATE = 50.0  # Hz, as acv sitl flies
PARTS = {"the whole error": range(6), "none": (), "the position's alone": (0, 1), "the heading's alone": (2,),
         "the velocity's alone": (3, 4), "the yaw rate's alone": (5,)}  # columns of (x, y, theta, u, v, r)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("logs", nargs="+", metavar="LOG")
    parser.add_argument("--link", choices=sorted(LINKS), required=True, help="the autopilot's link the twin flies")
    parser.add_argument("--scenario", help="the scenario the twin flies (default: the one the log flew)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    for path in args.logs:
        record = read_run(path)
        error = estimate_error(record, RATE)
        name = args.scenario or record.metadata["acv.run"]["scenario"]["name"]
        scenario = with_overrides(load_scenario(name, overrides=parse_sets(args.set)), rate=RATE,
                                  duration=len(error) / RATE)
        late = error[len(error) // 2:]
        print(f"{path}: twin of {name} over the {args.link} link; the error's spread over the second half "
              f"(x, y, theta, u, v, r): {', '.join(f'{x:.4f}' for x in late.std(axis=0))}")
        for label, columns in PARTS.items():
            part = np.zeros_like(error)
            part[:, list(columns)] = error[:, list(columns)]
            flight = fly(scenario, LINKS[args.link], state_error=part)
            print(f"  {label:24s} {flight.rms_as_measured:.4f} m, rudder at its stop on "
                  f"{flight.rudder_at_limit:.0%} of the ticks", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
