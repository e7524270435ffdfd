"""acv identify on a real ArduPilot SITL flight, where the truth is known: `acv sitl` flies the
identify manoeuvre (with vehicle_sitl's link delays predicted over) on a plant the fit does not
know (mass x1.3, friction x0.7), then `acv identify` fits its log, ArduPilot's EKF as the
measurement. Prints each parameter against the plant's, and the validation. Needs ArduPilot SITL
(ACV_ARDUPILOT or ../shared/ardupilot-sitl) and a network namespace (root).

Then the fitted plant open loop: driven by the flight's last OPEN_LOOP_S seconds of commands (as
sent, each the run's command delay later) from the plant's true state, against the path the plant
flew (/sitl/plant); beside it the nominal plant and the true one (what the command path alone costs).
`--log LOG --fitted CRAFT.toml` does that part alone on a kept flight.

usage: python bench/identify_sitl.py [--duration S] [--coast S --coast-every S] [--keep DIR]
       python bench/identify_sitl.py --log LOG.mcap --fitted CRAFT.toml"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO_FILE = ROOT / "bench" / "identify_sitl.toml"  # tests/test_identify_sitl.py flies it too
OPEN_LOOP_S = 20.0
TRUTH = {"m": 0.585 * 1.3, "J": 0.01 * 1.3, "d_u": 0.07, "d_v": 0.14, "d_r": 0.0035, "d_us": 0.007, "d_vs": 0.007,
         "d_rs": 0.00035}


def open_loop(log: Path, fitted: Path, seconds: float = OPEN_LOOP_S) -> None:
    """Each plant driven open loop by the log's last `seconds` of commands from the true state."""
    import numpy as np

    from controller_runtime.identify import fit, report
    from controller_runtime.identify.flight_data import Flight, Segment, read_flight
    from controller_runtime.log import sitl_plant
    from controller_runtime.log.reader import read_run
    from controller_runtime.runtime.plants import plant_fmu_path
    from controller_runtime.scenario import load_scenario

    flight = read_flight([log])
    seg = flight.segments[-1]
    last = seg.t >= seg.t[-1] - seconds
    part = Segment(seg.t[last], seg.state[last], seg.commands[last], seg.source)
    win = fit.windows(Flight(flight.scenario, [part], flight.command_delay, flight.rate), seconds + 1.0)[0]
    record = read_run(log)
    table = sitl_plant.table(record.messages[sitl_plant.TOPIC])
    log_ns = record.tick_log_ns[np.isin(record.ticks["t"], win.t)]
    truth = sitl_plant.state_at(table, log_ns)
    # the inputs the plant had: each physics row's (thrust, delta) over the step that ends at it, in tick time
    tick_t = table[:, 1] - np.median(np.interp(record.tick_log_ns, table[:, 0], table[:, 1]) - record.ticks["t"])
    inside = np.flatnonzero((tick_t > win.t[0]) & (tick_t <= win.t[-1] + 0.1))
    applied = fit.Window(win.t, win.state, np.concatenate([[win.t[0]], tick_t[inside[:-1]]]), table[inside, 8:10])
    plants = {"fitted": load_scenario(config=fitted), "nominal": report.nominal_scenario(flight.scenario),
              "true (the flown plant)": flight.scenario}
    print(f"open loop over the last {win.t[-1] - win.t[0]:.1f} s of commands, from the true state, against the "
          "flown path (largest position error; RMS):")
    print(f"  {'plant':<24}{'the commands applied':>24}{'the commands sent':>24}")
    for name, scenario in plants.items():
        row = []
        for w in (applied, win):
            sim = fit.simulate(plant_fmu_path(scenario), scenario.plant_parameters(), {}, w, truth[0])
            d = np.hypot(sim[:, 0] - truth[:, 0], sim[:, 1] - truth[:, 1])
            row.append(f"{d.max():.3f} m; {np.sqrt(np.mean(d ** 2)):.3f} m")
        print(f"  {name:<24}{row[0]:>24}{row[1]:>24}")


def intervals(report: str) -> dict[str, float]:
    """Each fitted parameter's 95 % half-width from acv identify's table (held ones have none)."""
    out = {}
    for line in report.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[0] in TRUTH:
            out[parts[0]] = float(parts[2])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--log", type=Path, help="a kept flight: only the open-loop check (with --fitted)")
    parser.add_argument("--fitted", type=Path, help="the scenario acv identify wrote for --log")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--coast", type=float, default=0.0, help="[excitation] coast: coast-downs of S seconds")
    parser.add_argument("--coast-every", type=float, default=12.0, help="[excitation] coast_every [s] (default 12)")
    parser.add_argument("--keep", type=Path, help="a folder to keep the flight's log and the fitted scenario in")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    if args.log or args.fitted:
        if not (args.log and args.fitted):
            parser.error("--log and --fitted go together")
        open_loop(args.log, args.fitted)
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        coast = f"[excitation]\ncoast = {args.coast!r}\ncoast_every = {args.coast_every!r}\n" if args.coast else ""
        (folder / "identify_sitl.toml").write_text(SCENARIO_FILE.read_text() + coast)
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
        half = intervals(fit.stdout)
        print(f"{'parameter':<10}{'plant':>12}{'fitted':>12}{'error':>10}  the plant within the 95 % interval")
        for name, truth in TRUTH.items():
            value = getattr(fitted, name)
            within = "held" if name not in half else ("yes" if abs(value - truth) <= half[name] else "no")
            print(f"{name:<10}{truth:>12.5g}{value:>12.5g}{(value - truth) / truth:>+10.1%}  {within}")
        open_loop(folder / "flight.mcap", folder / "craft.toml")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("identify_sitl", "acv identify on an ArduPilot SITL flight of a known plant"):
        main()
