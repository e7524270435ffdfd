"""Ticks per second of `acv sim` on the paper scenario (1 kHz, logged) with each kind of plant,
measured side by side in one run, alternately over R rounds (medians):

- the built-in HovercraftPlant in co-simulation, the tick loop in C (runtime/native_loop.py);
- the same with the tick loop in Python (ACV_NATIVE=0), the loop every user's FMU gets;
- the built-in through model exchange (fmpy's CVode at the runtime's period);
- a PythonFMU export (FMI 2) of the same model under other names (tests/helpers/craft_fmus.py,
  RK4 at 0.1 ms in Python), and its PythonFMU3 (FMI 3) twin.

It also prints each plant's largest position difference from the first (the check that all five
fly the same craft). With --effects it prints instead what a first-order thrust lag of 0.2 s and
a rudder rate limit of 1 rad/s do, alone and together, to the paper scenario and to the vehicle
scenario, the controller unchanged (the PythonFMU3 craft; RMS position error over the second half).

usage: python bench/plant_fmus.py [--rounds R] [--seconds S] [--effects]"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from helpers.craft_fmus import VARIABLES, craft_fmu  # noqa: E402

from controller_runtime.log.reader import read_run  # noqa: E402


def _craft_scenario(folder: Path, fmi: int) -> Path:
    fmu = craft_fmu(folder / f"fmi{fmi}", fmi)
    lines = ['extends = "paper"', "[fmu]", f'path = "{fmu}"', "[fmu.variables]",
             *(f'{k} = "{v}"' for k, v in VARIABLES.items()), "[fmu.start]", "east0 = 0.5", "north0 = -0.5"]
    path = folder / f"craft{fmi}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _run(kind: str, args: list[str], out: Path) -> tuple[float, np.ndarray]:
    """One `acv sim` process (PythonFMU's and PythonFMU3's libraries cannot share one); its
    ticks per second of the loop's own wall time, and its path."""
    env = {**os.environ, **({"ACV_NATIVE": "0"} if kind == "built-in, Python loop" else {})}
    run = subprocess.run([sys.executable, "-m", "controller_runtime.cli", "sim", *args, "--out", str(out)],
                         capture_output=True, text=True, env=env, cwd=ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    record = read_run(out)
    result = record.result()
    return result["ticks"] / result["wall_s"], np.column_stack([record.ticks["x"], record.ticks["y"]])


CASES = {"ideal": "", "thrust lag 0.2 s": "thrust_lag = 0.2", "rudder 1 rad/s": "rudder_rate = 1.0",
         "both": "thrust_lag = 0.2\nrudder_rate = 1.0"}


def effects(folder: Path) -> None:
    fmu = craft_fmu(folder / "fmi3", 3)
    variables = "\n".join(f'{k} = "{v}"' for k, v in VARIABLES.items() if k not in ("F_wu", "F_wv", "M_wr"))
    starts = {"paper": "east0 = 0.5\nnorth0 = -0.5", "vehicle": "north0 = -3.3\nthrust_max = 2.0\nrudder_max = 0.5"}
    print(f"{'scenario':<10}{'plant':<20}{'status':<22}{'RMS, 2nd half [m]':>18}")
    for scenario, start in starts.items():
        for case, extra in CASES.items():
            path = folder / f"{scenario}-{case.split()[0]}.toml"
            path.write_text(f'extends = "{scenario}"\n[fmu]\npath = "{fmu}"\n[fmu.variables]\n{variables}\n'
                            f"[fmu.start]\n{start}\n{extra}\n")
            out = folder / "effect.mcap"
            run = subprocess.run([sys.executable, "-m", "controller_runtime.cli", "sim", "--config", str(path),
                                  "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
            record = read_run(out)
            status = record.result()["status"]
            ticks = record.ticks
            late = ticks[ticks["t"] >= ticks["t"][-1] / 2]
            rms = float(np.sqrt(np.mean(late["x_e"] ** 2 + late["y_e"] ** 2)))
            when = f" at {ticks['t'][-1]:.2f} s" if status != "completed" else ""
            shown = rms if status == "completed" else float("nan")
            print(f"{scenario:<10}{case:<20}{status + when:<22}{shown:>10.2e}")
            assert run.returncode in (0, 3), run.stderr


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds a run (default 10)")
    parser.add_argument("--effects", action="store_true", help="what a thrust lag and a rudder rate limit do")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if args.effects:
            effects(folder)
            return
        me = folder / "me.toml"
        me.write_text('extends = "paper"\n[fmu]\ninterface = "me"\n')
        duration = ["--duration", f"{args.seconds:g}"]
        kinds = {"built-in, C loop": ["--scenario", "paper", *duration],
                 "built-in, Python loop": ["--scenario", "paper", *duration],
                 "built-in, model exchange": ["--config", str(me), *duration],
                 "PythonFMU (FMI 2)": ["--config", str(_craft_scenario(folder, 2)), *duration],
                 "PythonFMU3 (FMI 3)": ["--config", str(_craft_scenario(folder, 3)), *duration]}
        rates: dict[str, list[float]] = {k: [] for k in kinds}
        paths: dict[str, np.ndarray] = {}
        for _ in range(args.rounds):
            for kind, sim_args in kinds.items():
                rate, path = _run(kind, sim_args, folder / "run.mcap")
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
    from results_page import results_page

    with results_page("plant_fmus", "Other exporters' plant FMUs in the runtime"):
        main()
