"""The figure eight (`vehicle_figure_eight`: 6 m x 2 m, 0.20-0.36 m/s), ours against ArduPilot
Rover's AUTO mode on a dense waypoint mission, the same plant on real Rover SITL (../shared or
--ardupilot / ACV_ARDUPILOT) through `acv sitl-physics`:

(a) ours: `acv sitl` on the figure eight with the SITL link's delays predicted over (the
    `vehicle_sitl` delays on `vehicle_figure_eight`), the underactuated FxTSMC flying MANUAL;
(e) Rover AUTO: the path as a mission of NAV_WAYPOINTs, one every --spacing s of the reference
    (two laps), uploaded with the MISSION protocol, flown with bench/ardupilot_guided.parm's speed
    and steering tuning and bench/ardupilot_auto.parm's waypoint tuning (--tuning: a comma-separated
    list of files in its place);
(e') (e) with AUTO's S-curves set for this craft: bench/ardupilot_auto_scurve.parm's WP_ACCEL and
    WP_JERK after bench/ardupilot_auto.parm;
(f) Rover FOLLOW behind a virtual lead at the reference point (bench/vs_ardupilot.py's route f),
    timed, so also measured against the timed reference.

AUTO keeps no time along the path, so both are measured by their distance to the path (the
nearest point of the curve sampled every 5 ms), RMS over the second half, from the vehicle's own
LOCAL_POSITION_NED; ours also against the timed reference. Printed: ours over AUTO's (goal <= 0.25).
Runs itself inside a private network namespace (SITL listens on 0.0.0.0); needs root.

usage: python bench/vs_ardupilot_auto.py [--ardupilot PATH] [--duration 60] [--spacing 0.5]
       [--only ours|ardupilot] [--tuning PARM[,PARM...]] [--routes ours,e,e2,f] [--repeat N]
"""

from __future__ import annotations

import argparse
import math
import subprocess
from pathlib import Path

import numpy as np
from vs_ardupilot import (
    GUIDED,
    ROOT,
    _acv,
    _fly_rover,
    bench_parser,
    flights,
    follow_samples,
    home,
    run_bench,
    upload_mission,
    waypoint,
    work_dir,
)

from controller_runtime.log.reader import read_run
from controller_runtime.scenario import load_scenario
from hil.mavlink.link import VehicleLink

AUTO = Path(__file__).resolve().parent / "ardupilot_auto.parm"
AUTO_SCURVE = Path(__file__).resolve().parent / "ardupilot_auto_scurve.parm"
SCENARIO = "vehicle_figure_eight"


def _path(step_s: float = 0.005) -> np.ndarray:
    """(x, y) of the figure eight over one period, every step_s of its time."""
    ref, out = load_scenario(SCENARIO).build_reference(), [0.0] * 6
    period = 2 * math.pi / ref.omega
    pts = []
    for t in np.arange(0.0, period, step_s):
        ref.sample(float(t), out)
        pts.append((out[0], out[1]))
    return np.array(pts)


def path_error(x: np.ndarray, y: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """Distance of each (x, y) to the nearest sampled point of the curve."""
    d = np.hypot(x[:, None] - curve[None, :, 0], y[:, None] - curve[None, :, 1])
    return d.min(axis=1)


def ours(binary: Path, duration: float, work: Path, curve: np.ndarray) -> tuple[float, float]:
    """(path RMS, timed RMS) over the second half of `acv sitl` on the figure eight."""
    link = load_scenario("vehicle_sitl").table["controller"]  # the link's keys, as acv sitl's own scenario sets them
    ages = "".join(f"{k} = {v!r}\n" for k, v in link["state_age"].items())
    config = work / "figure_eight_sitl.toml"
    config.write_text(f'extends = "{SCENARIO}"\nname = "vehicle_figure_eight_sitl"\n[controller]\n'
                      f"command_delay = {link['command_delay']!r}\nvelocity_trim = {link['velocity_trim']!r}\n"
                      f"[controller.state_age]\n{ages}")
    log = work / "ours.mcap"
    run = subprocess.run(_acv("sitl", "--ardupilot", str(binary), "--config", str(config), "--duration",
                              f"{duration:g}", "--out", str(log)), cwd=ROOT, capture_output=True, text=True,
                         timeout=duration + 200)
    if run.returncode != 0:
        raise SystemExit(f"acv sitl failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    ticks = read_run(log).ticks
    ticks = ticks[(ticks["lateness_us"] >= 0) & (ticks["t"] >= duration / 2)]  # fresh, second half
    err = path_error(ticks["x"], ticks["y"], curve)
    timed = np.hypot(ticks["x"] - ticks["x_d"], ticks["y"] - ticks["y_d"])
    return float(np.sqrt(np.mean(err ** 2))), float(np.sqrt(np.mean(timed ** 2)))


def upload(link: VehicleLink, points: list[tuple[float, float]]) -> None:
    """The mission as ArduPilot takes it: item 0 is home (ArduPilot keeps its own), then a
    NAV_WAYPOINT per (north, east) offset from home."""
    origin = home(link)
    upload_mission(link, [waypoint(origin, 0.0, 0.0)] + [waypoint(origin, n, e) for n, e in points])


def ardupilot_auto(binary: Path, duration: float, rate: float, work: Path, spacing: float,
                   curve: np.ndarray, tuning: tuple[Path, ...] = (AUTO,)) -> tuple[float, int]:
    """(path RMS over the second half, waypoints) of Rover AUTO on the figure eight's mission."""
    scenario = load_scenario(SCENARIO)
    x0, y0 = scenario.initial[:2]
    ref, out = scenario.build_reference(), [0.0] * 6
    points = []
    for t in np.arange(spacing, 2 * (2 * math.pi / ref.omega), spacing):  # two laps, from the path's start
        ref.sample(float(t), out)
        points.append((out[1] - y0, out[0] - x0))  # north, east of the craft's start (SITL's origin)
    samples = _fly_rover(binary, duration, rate, work, [GUIDED, *tuning], "AUTO", ["--scenario", SCENARIO],
                         name="auto", before_mode=lambda link: upload(link, points))
    late = samples[samples[:, 0] >= duration / 2]
    err = path_error(x0 + late[:, 2], y0 + late[:, 1], curve)
    return float(np.sqrt(np.mean(err ** 2))), len(points)


def ardupilot_follow(binary: Path, duration: float, rate: float, work: Path, curve: np.ndarray) -> tuple[float, float]:
    """(path RMS, timed RMS) over the second half of Rover FOLLOW on the figure eight."""
    samples, (x0, y0) = follow_samples(binary, duration, rate, work, SCENARIO)
    late = samples[samples[:, 0] >= duration / 2]
    x, y = x0 + late[:, 2], y0 + late[:, 1]
    ref, out, timed = load_scenario(SCENARIO).build_reference(), [0.0] * 6, []
    for t, xi, yi in zip(late[:, 0], x, y, strict=True):
        ref.sample(float(t), out)
        timed.append(math.hypot(xi - out[0], yi - out[1]))
    return float(np.sqrt(np.mean(path_error(x, y, curve) ** 2))), float(np.sqrt(np.mean(np.square(timed))))


def inner(args: argparse.Namespace) -> None:
    binary = Path(args.ardupilot).resolve()
    curve = _path()
    speed = np.hypot(*np.diff(curve, axis=0).T) / 0.005
    routes = flights(args, ("ours", "e", "e2", "f"))
    tuning = tuple(Path(p).resolve() for p in args.tuning.split(","))
    path = {}
    with work_dir(args, "acv-bench-auto-") as work:
        print(f"bench/vs_ardupilot_auto.py: {SCENARIO} (speed {speed.min():.2f}-{speed.max():.2f} m/s, mean "
              f"{speed.mean():.2f}), {args.duration:g} s, on {binary}", flush=True)
        for route in routes:  # a route flown again keeps its best flight
            if route == "ours":
                e, timed = ours(binary, args.duration, work, curve)
                print(f"(a) acv sitl, underactuated FxTSMC: path RMS {e:.3f} m (timed RMS {timed:.3f} m)", flush=True)
            elif route in ("e", "e2"):
                files = tuning if route == "e" else (*tuning, AUTO_SCURVE)
                e, n = ardupilot_auto(binary, args.duration, args.rate, work, args.spacing, curve, files)
                label = "(e)" if route == "e" else "(e')"
                print(f"{label} Rover AUTO, {n} waypoints every {args.spacing:g} s of the path, "
                      f"{', '.join(p.name for p in files)}: path RMS {e:.3f} m", flush=True)
            elif route == "f":
                e, timed = ardupilot_follow(binary, args.duration, args.rate, work, curve)
                print(f"(f) Rover FOLLOW, a virtual lead at the reference point: path RMS {e:.3f} m "
                      f"(timed RMS {timed:.3f} m)", flush=True)
            else:
                raise SystemExit(f"unknown route {route!r}: one of ours, e, e2, f")
            path[route] = min(e, path.get(route, e))
    theirs = [r for r in path if r != "ours"]
    if "ours" in path and theirs:
        best = min(theirs, key=path.get)
        print(f"ours / Rover's best on the path ({best}): {path['ours'] / path[best]:.2f} (goal <= 0.25)")


def main() -> None:
    parser = bench_parser(__doc__, AUTO, "Rover's waypoint parameters for (e)")
    parser.add_argument("--spacing", type=float, default=0.5, help="seconds of the path between waypoints")
    parser.add_argument("--routes", help="comma-separated, of ours, e, e2, f (default: all)")
    parser.add_argument("--repeat", type=int, default=1, help="fly each route this many times")
    run_bench(parser, inner)


if __name__ == "__main__":
    from results_page import results_page

    with results_page("vs_ardupilot_auto", "The figure eight: ours against Rover AUTO"):
        main()
