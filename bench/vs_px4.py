"""The same plant, the same circle, ours and PX4's own controllers, all on the real PX4 SITL
(../shared/px4-sitl or --px4 / ACV_PX4) flying the plant FMU through `acv px4-physics`:

(a) ours: `acv sitl --autopilot px4` (scenario vehicle_px4: `vehicle` with the link's delays
    predicted over; vehicle_px4_rtk on --gnss rtk), the underactuated FxTSMC flying through
    `acv hil` in MANUAL;
(b) PX4 OFFBOARD following velocity targets at 10 Hz (SET_POSITION_TARGET_LOCAL_NED, velocity
    only): the reference's velocity plus a position loop of this ground station's. PX4's
    Ackermann rover flies a velocity target as a speed and a bearing (its speed, attitude and
    yaw-rate controllers), and a position target by pure pursuit to the point at its speed limit,
    never both at once (a position wins: AckermannPosControl);
(c) PX4 OFFBOARD following the reference point itself (position only), the way PX4's rover
    chases a moving target;
(d) PX4 OFFBOARD with the reference's position and velocity in one setpoint. PX4's rover takes the
    position and drops the velocity (AckermannOffboardMode / AckermannPosVelControl: a position
    setpoint wins, its cruising speed the speed limit) and consumes no acceleration, so (d) flies
    as (c) does: flown to show it;
(e) a mission flown by PX4's own rover position controller (AUTO.MISSION): the circle as
    waypoints every --spacing s of the reference after a DO_CHANGE_SPEED to its 0.3 m/s, with the
    acceptance radius of bench/px4_mission.params. A mission keeps no time, so its measure is the
    radial error (the distance to the path).
(b)-(e) with PX4 tuned for this craft by bench/px4_offboard.params (through PX4_PARAM_*; every
name read back, one this PX4 lacks is an error): the throttle that holds a speed (RO_MAX_THR_SPEED
from the plant's drag: T = d_u u + d_us), speed, heading and yaw-rate gains for a craft whose
rudder turns it through the fan's thrust, not through wheels; (e) also bench/px4_mission.params.

All errors come from PX4's own LOCAL_POSITION_NED (for (a) the bridge's ticks, else this ground
station's samples at --rate), RMS over the second half: against the reference at the time, and
as the radial error |p| - 3 m; printed with ours over PX4's best (goal <= 0.25).

Each route flies once per --seeds seed of the simulated sensors' noise (hil/px4/sensors.py: the
GNSS's white noise and its wandering bias, the IMU's), the same seeds for every route, so a
flight of ours and one of PX4's meet the same draw of the estimator's error; the table gives
each route's mean over the seeds (and its spread), the ratio the mean of the per-seed ratios.
One seed's flights are not independent samples: the noise is the same draw each time.

Runs itself inside a private network namespace (PX4 listens on 0.0.0.0); needs root.
usage: python bench/vs_px4.py [--px4 DIR] [--duration 60] [--rate 50] [--routes ours,b,c,d,e] [--spacing 1]
                             [--seeds 1,2,3] [--gnss sbas|rtk]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.vs_ardupilot import (
    CORRECTION,
    GAIN,
    POSITION_ONLY,
    REFERENCE_SPEED,
    STALLED,
    TARGET_HZ,
    VELOCITY_ONLY,
    _acv,
    _tracking,
    bridge_errors,
    corrected_velocity,
    fly_sampled,
    home,
    upload_mission,
    waypoint,
)
from controller_runtime.cli.commands_sitl import default_sitl_scenario
from controller_runtime.log.reader import read_run
from controller_runtime.scenario import load_scenario
from hil.ardupilot.sitl import read_parm_file
from hil.bridge.preflight import Preflight
from hil.mavlink.dialect import mavlink, px4_custom_mode
from hil.mavlink.link import VehicleLink
from hil.px4.sensors import RECEIVERS
from hil.px4.sitl import default_px4, free_instance, start_px4, stop_px4
from hil.sitl.netns import run_in_private_netns

ROOT = Path(__file__).resolve().parent.parent
TUNING = Path(__file__).resolve().parent / "px4_offboard.params"
MISSION = Path(__file__).resolve().parent / "px4_mission.params"
POSITION_AND_VELOCITY = POSITION_ONLY & ~(mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
                                          | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE)
ROUTES = {"ours": "(a) ours: acv sitl --autopilot px4 (FxTSMC, MANUAL)",
          "b": "(b) PX4 OFFBOARD, velocity targets + position loop", "c": "(c) PX4 OFFBOARD, the reference point",
          "d": "(d) PX4 OFFBOARD, position and velocity in one setpoint",
          "e": "(e) PX4 AUTO.MISSION, the circle as waypoints (radial is its measure)"}
OFFBOARD = 6  # PX4's main mode


def ours(px4: Path, duration: float, rate: float, work: Path, seed: int = 1,
         scenario: str = "vehicle_px4", gnss: str = "sbas") -> tuple[float, float, float]:
    """(RMS second half, the same of the radial error, mean speed) of `acv sitl --autopilot px4`."""
    log = work / f"ours-{Path(scenario).stem}-{seed}.mcap"
    given = "--config" if scenario.endswith(".toml") else "--scenario"
    try:
        run = subprocess.run(_acv("sitl", "--autopilot", "px4", "--px4", str(px4), "--duration", f"{duration:g}",
                                  "--rate", f"{rate:g}", "--seed", str(seed), "--gnss", gnss, given, scenario,
                                  "--out", str(log)),
                             cwd=ROOT, capture_output=True, text=True, timeout=duration + 200)
    except subprocess.TimeoutExpired as exc:
        said = "".join(x.decode(errors="replace") if isinstance(x, bytes) else x or ""
                       for x in (exc.stdout, exc.stderr))
        raise SystemExit(f"acv sitl did not end within {duration + 200:g} s; it said:\n{said[-3000:]}") from None
    if run.returncode != 0:
        raise SystemExit(f"acv sitl failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    ticks = read_run(log).ticks
    late = ticks[(ticks["lateness_us"] >= 0) & (ticks["t"] >= duration / 2)]
    return *bridge_errors(ticks, duration), float(np.hypot(late["u"], late["v"]).mean())


def _until(link: VehicleLink, send, ok, timeout: float, what: str) -> None:
    """Stream targets (send) until ok() holds; SystemExit naming `what` after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while not ok():
        if time.monotonic() > deadline:
            raise SystemExit(f"PX4 did not {what} within {timeout:g} s (it said: {link.tel.last_text!r})")
        send()
        link.pump(1.0 / TARGET_HZ)


def _fly_px4(px4: Path, duration: float, rate: float, work: Path, route: str, spacing: float = 1.0,
             seed: int = 1, gnss: str = "sbas", loop: tuple[float, float] = (GAIN, CORRECTION)) -> np.ndarray:
    """Boot PX4 on `acv px4-physics` (its sensors' noise of `seed`, its GNSS receiver `gnss`), stream
    OFFBOARD targets of `route` (b, c, d; `loop` the gain and limit of (b)'s position loop) or upload
    its mission (e), arm; rows (t, north, east, vn, ve)."""
    name = Path(tempfile.mkdtemp(dir=work, prefix=f"route-{route}-{seed}-")).name  # a flight's own
    tuning = {**read_parm_file(TUNING), **(read_parm_file(MISSION) if route == "e" else {}),
              **dict(RECEIVERS[gnss].ekf2)}
    instance = free_instance()
    physics = subprocess.Popen(_acv("px4-physics", "--listen", f"127.0.0.1:{4560 + instance}", "--duration",
                                    f"{duration + 300:g}", "--seed", str(seed), "--gnss", gnss,
                                    "--out", str(work / f"{name}-physics.mcap")), cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.0)
    proc = start_px4(px4, work / f"{name}-root", work / f"{name}-px4.txt", instance, tuning)
    scenario = load_scenario("vehicle")
    x0, y0 = scenario.initial[:2]
    reference, ref = scenario.build_reference(), [0.0] * 6
    link, samples, boot = None, [], time.monotonic()

    def send(t: float) -> None:
        """The target of time t along the reference."""
        reference.sample(t, ref)
        north, east = ref[1] - y0, ref[0] - x0
        if route in ("c", "d"):
            mask, vn, ve = (POSITION_ONLY, 0, 0) if route == "c" else (POSITION_AND_VELOCITY, ref[3], ref[2])
            link.mav.set_position_target_local_ned_send(int(t * 1e3), link.target_system, link.target_component,
                                                        mavlink.MAV_FRAME_LOCAL_NED, mask, north, east, 0,
                                                        vn, ve, 0, 0, 0, 0, 0, 0)
            return
        vn, ve = corrected_velocity(ref, (north, east), link.tel.position, *loop)
        link.mav.set_position_target_local_ned_send(int(t * 1e3), link.target_system, link.target_component,
                                                    mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0, vn, ve, 0,
                                                    0, 0, 0, 0, 0)

    def streaming() -> None:
        """The targets PX4 needs arriving before it takes OFFBOARD and arms in it."""
        send(time.monotonic() - boot)

    try:
        link = VehicleLink("udpin:127.0.0.1:14550")
        link.wait_for_vehicle(60)
        unknown = sorted(n for n in tuning if link.read_param(n) is None)
        if unknown:
            raise SystemExit(f"this PX4 does not know {unknown} ({TUNING})")
        link.set_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e6 / rate)
        Preflight(link, "px4", say=lambda text: None).wait_ready(120, 0.5)
        if route == "e":
            upload_px4_mission(link, mission_points(spacing, 2 * duration))
            main, sub = 4, 4  # AUTO.MISSION
            streaming = lambda: None  # noqa: E731 - a mission needs no stream
        else:
            main, sub = OFFBOARD, 0
        link.send_command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
        mode = px4_custom_mode("MISSION" if route == "e" else "OFFBOARD")
        _until(link, streaming, lambda: link.tel.custom_mode == mode, 10, f"enter {'MISSION' if sub else 'OFFBOARD'}")
        link.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        _until(link, streaming, lambda: link.tel.armed, 10, "arm")
        samples = fly_sampled(link, duration, rate, None if route == "e" else send, "PX4")
        link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    finally:
        if link is not None:
            link.close()
        stop_px4(proc)
        physics.terminate()
        physics.wait(timeout=20)
    return np.array(samples)


def mission_points(spacing: float, seconds: float) -> list[tuple[float, float]]:
    """(north, east) of the craft's start, a waypoint every `spacing` s of the reference."""
    scenario = load_scenario("vehicle")
    x0, y0 = scenario.initial[:2]
    reference, out, points = scenario.build_reference(), [0.0] * 6, []
    for t in np.arange(spacing, seconds, spacing):
        reference.sample(float(t), out)
        points.append((out[1] - y0, out[0] - x0))
    return points


def upload_px4_mission(link: VehicleLink, points: list[tuple[float, float]]) -> None:
    """The mission as PX4 takes it (no home item): a DO_CHANGE_SPEED to the reference's speed,
    then a NAV_WAYPOINT per point, offsets from where the craft is now."""
    origin = home(link)
    out = [0.0] * 6
    load_scenario("vehicle").build_reference().sample(0.0, out)
    speed = math.hypot(out[2], out[3])
    change_speed = (mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, (1.0, speed, -1.0, 0.0), 0, 0)
    upload_mission(link, [change_speed] + [waypoint(origin, n, e, math.nan) for n, e in points], who="PX4")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--px4", help="PX4 SITL folder (default: $ACV_PX4, ../shared/px4-sitl)")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--only", choices=["ours"], help="fly row (a) alone")
    ap.add_argument("--routes", help=f"comma-separated, of {', '.join(ROUTES)} (default: all)")
    ap.add_argument("--spacing", type=float, default=1.0, help="seconds of the reference between (e)'s waypoints")
    ap.add_argument("--seeds", default="1", help="the sensors' noise seeds, comma-separated: each route flies "
                                                 "once per seed (default 1)")
    ap.add_argument("--gnss", choices=tuple(RECEIVERS), default="sbas",
                    help="the simulated GNSS receiver every route flies on (hil/px4/sensors.py; default sbas)")
    ap.add_argument("--position-gain", type=float, default=GAIN,
                    help=f"(b): the ground station's position loop [1/s] (default {GAIN:g})")
    ap.add_argument("--correction", type=float, default=CORRECTION,
                    help=f"(b): the most that loop adds to the reference's velocity [m/s] (default {CORRECTION:g})")
    ap.add_argument("--scenario", help="the scenario row (a) flies: a name or a TOML file (default vehicle_px4, "
                                       "vehicle_px4_rtk with --gnss rtk)")
    args = ap.parse_args()
    if os.environ.get("ACV_SITL_NETNS") != "1":
        return run_in_private_netns([sys.executable, *sys.argv])
    routes = args.routes.split(",") if args.routes else (["ours"] if args.only else list(ROUTES))
    seeds = [int(x) for x in args.seeds.split(",")]
    args.scenario = args.scenario or default_sitl_scenario("px4", args.gnss)
    print(f"GNSS receiver {args.gnss}; (a) flies {args.scenario}; (b)'s position loop {args.position_gain:g}/s, "
          f"at most {args.correction:g} m/s", flush=True)
    rows = _fly_all(default_px4(args.px4), routes, seeds, args)
    _report(rows, seeds)
    return 0


def _fly_all(px4: Path, routes: list[str], seeds: list[int], args) -> dict[str, dict[int, tuple[float, float]]]:
    """route -> seed -> (RMS, radial RMS) of each flight that flew the circle."""
    x0, y0 = load_scenario("vehicle").initial[:2]
    rows: dict[str, dict[int, tuple[float, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="acv-vs-px4-") as tmp:
        work = Path(tmp)
        for seed in seeds:
            for route in routes:
                label = f"{ROUTES[route]}, seed {seed}"
                try:
                    if route == "ours":
                        rms, radial, speed = ours(px4, args.duration, args.rate, work, seed, args.scenario,
                                                  args.gnss)
                    else:
                        rms, radial, speed = _tracking(_fly_px4(px4, args.duration, args.rate, work, route,
                                                                args.spacing, seed, args.gnss,
                                                                (args.position_gain, args.correction)), args.duration,
                                                       (x0, y0))
                except SystemExit as exc:
                    print(f"{label}: failed: {exc}", flush=True)
                    continue
                print(f"{label}: RMS {rms:.3f} m, radial {radial:.3f} m, mean speed {speed:.3f} m/s", flush=True)
                if speed < STALLED * REFERENCE_SPEED:
                    print(f"  ({route} did not fly the circle: under {STALLED:g} of its speed, left out)", flush=True)
                    continue
                rows.setdefault(route, {})[seed] = (rms, radial)
    return rows


def _report(rows: dict[str, dict[int, tuple[float, float]]], seeds: list[int]) -> None:
    """Each route's mean over the seeds (min-max), and ours over PX4's best route, seed by seed."""
    print(f"{'':72s} {'RMS 2nd half':>13s} {'radial RMS':>11s}   over seeds {','.join(map(str, seeds))}")
    for route, flights in rows.items():
        rms, radial = np.array(list(flights.values())).T
        print(f"{ROUTES[route]:72s} {rms.mean():10.3f} m {radial.mean():9.3f} m   "
              f"({rms.min():.3f}-{rms.max():.3f} m in {len(rms)})")
    theirs = {r: v for r, v in rows.items() if r != "ours"}
    if "ours" not in rows or not theirs:
        return
    for measure, routes, what in ((0, {r: v for r, v in theirs.items() if r != "e"}, "the timed reference"),
                                  (1, theirs, "the radial error")):  # a mission keeps no time
        if not routes:
            continue
        best = min(routes, key=lambda r: np.mean([f[measure] for f in routes[r].values()]))
        ratios = [rows["ours"][s][measure] / routes[best][s][measure] for s in seeds
                  if s in rows["ours"] and s in routes[best]]
        if ratios:
            print(f"ours / PX4's best on {what} ({best}): {np.mean(ratios):.2f} (seed by seed "
                  f"{', '.join(f'{x:.2f}' for x in ratios)}; goal <= 0.25)")


if __name__ == "__main__":
    from results_page import results_page

    peek = argparse.ArgumentParser(add_help=False)  # the page is named before main() parses the rest
    peek.add_argument("--gnss", default="sbas")
    gnss = peek.parse_known_args()[0].gnss
    with results_page("vs_px4" if gnss == "sbas" else f"vs_px4_{gnss}",
                      "The circle: ours against PX4's own controllers"
                      + ("" if gnss == "sbas" else f", on the {gnss.upper()} receiver")):
        sys.exit(main())
