"""Ticks per second of `acv sim` on the paper scenario (1 kHz, logged) with each kind of plant,
measured side by side in one run, alternately over R rounds (medians):

- the built-in HovercraftPlant in co-simulation, the tick loop in C (runtime/native_loop.py);
- the same with the tick loop in Python (ACV_NATIVE=0), the loop every user's FMU gets;
- the built-in through model exchange (fmpy's CVode at the runtime's period);
- a PythonFMU export (FMI 2) of the same model under other names (tests/helpers/craft_fmus.py,
  RK4 at 0.1 ms in Python), and its PythonFMU3 (FMI 3) twin.

It also prints each plant's largest position difference from the first (the check that all five
fly the same craft). usage: python bench/plant_fmus.py [--rounds R] [--seconds S]"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from helpers.craft_fmus import VARIABLES, craft_fmu  # noqa: E402

from controller_runtime.log.reader import read_run  # noqa: E402
from controller_runtime.runtime import run_cosim  # noqa: E402
from controller_runtime.scenario import load_scenario  # noqa: E402


def _craft_scenario(folder: Path, fmi: int) -> Path:
    fmu = craft_fmu(folder / f"fmi{fmi}", fmi)
    lines = ['extends = "paper"', "[fmu]", f'path = "{fmu}"', "[fmu.variables]",
             *(f'{k} = "{v}"' for k, v in VARIABLES.items()), "[fmu.start]", "east0 = 0.5", "north0 = -0.5"]
    path = folder / f"craft{fmi}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _run(kind: str, scenario, out: Path) -> tuple[float, np.ndarray]:
    if kind == "built-in, Python loop":
        os.environ["ACV_NATIVE"] = "0"
    try:
        t0 = time.perf_counter()
        result = run_cosim(scenario, out)
        wall = time.perf_counter() - t0
    finally:
        os.environ.pop("ACV_NATIVE", None)
    assert result.status == "completed", result.message
    ticks = read_run(out).ticks
    return result.ticks / wall, np.column_stack([ticks["x"], ticks["y"]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds a run (default 10)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        over = {"duration": args.seconds}
        kinds = {"built-in, C loop": load_scenario("paper", overrides=over),
                 "built-in, Python loop": load_scenario("paper", overrides=over),
                 "built-in, model exchange": load_scenario("paper", overrides={**over, "fmu.interface": "me"}),
                 "PythonFMU (FMI 2)": load_scenario(config=_craft_scenario(folder, 2), overrides=over),
                 "PythonFMU3 (FMI 3)": load_scenario(config=_craft_scenario(folder, 3), overrides=over)}
        rates: dict[str, list[float]] = {k: [] for k in kinds}
        paths: dict[str, np.ndarray] = {}
        for _ in range(args.rounds):
            for kind, scenario in kinds.items():
                rate, path = _run(kind, scenario, folder / "run.mcap")
                rates[kind].append(rate)
                paths[kind] = path
        first = next(iter(kinds))
        base = statistics.median(rates[first])
        print(f"acv sim, paper scenario, {args.seconds:g} s at 1 kHz, logged; medians of {args.rounds} rounds")
        print(f"{'plant':<28}{'ticks/s':>12}{'vs first':>10}{'max |dp| [m]':>15}")
        for kind in kinds:
            median = statistics.median(rates[kind])
            diff = float(np.abs(paths[kind] - paths[first]).max())
            print(f"{kind:<28}{median:>12.0f}{median / base:>10.3f}{diff:>15.2e}")


if __name__ == "__main__":
    main()
