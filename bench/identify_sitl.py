"""acv identify on a real ArduPilot SITL flight, where the truth is known: `acv sitl` flies the
identify manoeuvre (with vehicle_sitl's link delays predicted over) on a plant the fit does not
know (mass x1.3, friction x0.7), then `acv identify` fits its log, ArduPilot's EKF as the
measurement. Prints each parameter against the plant's, and the validation. Needs ArduPilot SITL
(ACV_ARDUPILOT or ../shared/ardupilot-sitl) and a network namespace (root).

usage: python bench/identify_sitl.py [--duration S] [--coast S --coast-every S] [--keep DIR]"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = """extends = "identify"
name = "identify_sitl"
[controller]
command_delay = 0.045
[controller.state_age]
position = 0.135
heading = 0.0
velocity = 0.0
yaw_rate = 0.05
[model_mismatch]
mass = 1.3
friction = 0.7
"""
TRUTH = {"m": 0.585 * 1.3, "J": 0.01 * 1.3, "d_u": 0.07, "d_v": 0.14, "d_r": 0.0035, "d_us": 0.007, "d_vs": 0.007,
         "d_rs": 0.00035}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--coast", type=float, default=0.0, help="[excitation] coast: coast-downs of S seconds")
    parser.add_argument("--coast-every", type=float, default=12.0, help="[excitation] coast_every [s] (default 12)")
    parser.add_argument("--keep", type=Path, help="a folder to keep the flight's log and the fitted scenario in")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        coast = f"[excitation]\ncoast = {args.coast!r}\ncoast_every = {args.coast_every!r}\n" if args.coast else ""
        (folder / "identify_sitl.toml").write_text(SCENARIO + coast)
        acv = [sys.executable, "-m", "controller_runtime.cli"]
        fly = subprocess.run([*acv, "sitl", "--config", str(folder / "identify_sitl.toml"), "--duration",
                              f"{args.duration:g}", "--out", str(folder / "flight.mcap")], capture_output=True,
                             text=True, cwd=ROOT)
        if fly.returncode != 0:
            sys.exit(f"acv sitl failed ({fly.returncode}):\n{fly.stdout[-2000:]}{fly.stderr[-2000:]}")
        fit = subprocess.run([*acv, "identify", str(folder / "flight.mcap"), "--out", str(folder / "craft.toml")],
                             capture_output=True, text=True, cwd=ROOT)
        print(fit.stdout)
        if fit.returncode != 0:
            sys.exit(f"acv identify failed ({fit.returncode}): {fit.stderr}")
        sys.path.insert(0, str(ROOT))
        from controller_runtime.scenario import load_scenario

        fitted = load_scenario(config=folder / "craft.toml").vehicle
        print(f"{'parameter':<10}{'plant':>12}{'fitted':>12}{'error':>10}")
        for name, truth in TRUTH.items():
            value = getattr(fitted, name)
            print(f"{name:<10}{truth:>12.5g}{value:>12.5g}{(value - truth) / truth:>+10.1%}")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("identify_sitl", "acv identify on an ArduPilot SITL flight of a known plant"):
        main()
