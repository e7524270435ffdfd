"""The same plant, the same circle, ours and PX4's own controllers, all on the real PX4 SITL
(../shared/px4-sitl or --px4 / ACV_PX4) flying the plant FMU through `acv px4-physics`:

(a) ours: `acv sitl --autopilot px4` (scenario vehicle_px4: `vehicle` with the link's delays
    predicted over), the underactuated FxTSMC flying through `acv hil` in MANUAL;
(b) PX4 OFFBOARD following velocity targets at 10 Hz (SET_POSITION_TARGET_LOCAL_NED, velocity
    only): the reference's velocity plus a position loop of this ground station's. PX4's
    Ackermann rover flies a velocity target as a speed and a bearing (its speed, attitude and
    yaw-rate controllers), and a position target by pure pursuit to the point at its speed limit,
    never both at once (a position wins: AckermannPosControl);
(c) PX4 OFFBOARD following the reference point itself (position only), the way PX4's rover
    chases a moving target.
(b) and (c) with PX4 tuned for this craft by bench/px4_offboard.params (through PX4_PARAM_*; every
name read back, one this PX4 lacks is an error): the throttle that holds a speed (RO_MAX_THR_SPEED
from the plant's drag: T = d_u u + d_us), speed, heading and yaw-rate gains for a craft whose
rudder turns it through the fan's thrust, not through wheels.

All errors come from PX4's own LOCAL_POSITION_NED (for (a) the bridge's ticks, else this ground
station's samples at --rate), RMS over the second half: against the reference at the time, and
as the radial error |p| - 3 m; printed with ours over PX4's best (goal <= 0.5).

Runs itself inside a private network namespace (PX4 listens on 0.0.0.0); needs root.
usage: python bench/vs_px4.py [--px4 DIR] [--duration 60] [--rate 50]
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
    POSITION_ONLY,
    RADIUS,
    TARGET_HZ,
    VELOCITY_ONLY,
    _acv,
    _tracking,
    corrected_velocity,
    fly_sampled,
)
from controller_runtime.log.reader import read_run
from controller_runtime.scenario import load_scenario
from hil.ardupilot.sitl import read_parm_file
from hil.bridge.preflight import Preflight
from hil.mavlink.dialect import mavlink, px4_custom_mode
from hil.mavlink.link import VehicleLink
from hil.px4.sitl import default_px4, free_instance, start_px4, stop_px4
from hil.sitl.netns import run_in_private_netns

ROOT = Path(__file__).resolve().parent.parent
TUNING = Path(__file__).resolve().parent / "px4_offboard.params"
OFFBOARD = 6  # PX4's main mode


def ours(px4: Path, duration: float, rate: float, work: Path) -> tuple[float, float]:
    """(RMS second half, the same of the radial error) of `acv sitl --autopilot px4`."""
    log = work / "ours.mcap"
    run = subprocess.run(_acv("sitl", "--autopilot", "px4", "--px4", str(px4), "--duration", f"{duration:g}",
                              "--rate", f"{rate:g}", "--out", str(log)), cwd=ROOT, capture_output=True, text=True,
                         timeout=duration + 200)
    if run.returncode != 0:
        raise SystemExit(f"acv sitl failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    ticks = read_run(log).ticks
    ticks = ticks[ticks["lateness_us"] >= 0]  # a stale tick repeats the previous sample
    late = ticks["t"] >= duration / 2
    err = np.hypot(ticks["x"] - ticks["x_d"], ticks["y"] - ticks["y_d"])[late]
    radial = np.hypot(ticks["x"][late], ticks["y"][late]) - RADIUS
    return float(np.sqrt(np.mean(err ** 2))), float(np.sqrt(np.mean(radial ** 2)))


def _until(link: VehicleLink, send, ok, timeout: float, what: str) -> None:
    """Stream targets (send) until ok() holds; SystemExit naming `what` after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while not ok():
        if time.monotonic() > deadline:
            raise SystemExit(f"PX4 did not {what} within {timeout:g} s (it said: {link.tel.last_text!r})")
        send()
        link.pump(1.0 / TARGET_HZ)


def _fly_offboard(px4: Path, duration: float, rate: float, work: Path, velocity: bool) -> np.ndarray:
    """Boot PX4 on `acv px4-physics`, stream OFFBOARD targets, arm; rows (t, north, east, vn, ve)."""
    name = "velocity" if velocity else "position"
    tuning = read_parm_file(TUNING)
    instance = free_instance()
    physics = subprocess.Popen(_acv("px4-physics", "--listen", f"127.0.0.1:{4560 + instance}", "--duration",
                                    f"{duration + 300:g}", "--out", str(work / f"{name}-physics.mcap")), cwd=ROOT,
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
        if not velocity:
            link.mav.set_position_target_local_ned_send(int(t * 1e3), link.target_system, link.target_component,
                                                        mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY, north, east, 0,
                                                        0, 0, 0, 0, 0, 0, 0, 0)
            return
        vn, ve = corrected_velocity(ref, (north, east), link.tel.position)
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
        link.send_command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, OFFBOARD, 0)
        _until(link, streaming, lambda: link.tel.custom_mode == px4_custom_mode("OFFBOARD"), 10, "enter OFFBOARD")
        link.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        _until(link, streaming, lambda: link.tel.armed, 10, "arm")
        samples = fly_sampled(link, duration, rate, send, "PX4")
        link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    finally:
        if link is not None:
            link.close()
        stop_px4(proc)
        physics.terminate()
        physics.wait(timeout=20)
    return np.array(samples)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--px4", help="PX4 SITL folder (default: $ACV_PX4, ../shared/px4-sitl)")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--only", choices=["ours"], help="fly row (a) alone")
    args = ap.parse_args()
    if os.environ.get("ACV_SITL_NETNS") != "1":
        return run_in_private_netns([sys.executable, *sys.argv])
    px4 = default_px4(args.px4)
    x0, y0 = load_scenario("vehicle").initial[:2]
    with tempfile.TemporaryDirectory(prefix="acv-vs-px4-") as tmp:
        work = Path(tmp)
        rows = {"(a) ours: acv sitl --autopilot px4 (FxTSMC, MANUAL)": ours(px4, args.duration, args.rate, work)}
        flights = () if args.only else ((True, "(b) PX4 OFFBOARD, velocity targets + position loop"),
                                        (False, "(c) PX4 OFFBOARD, the reference point"))
        for velocity, label in flights:
            try:
                rms, radial, speed = _tracking(_fly_offboard(px4, args.duration, args.rate, work, velocity),
                                               args.duration, (x0, y0))
                rows[label] = (rms, radial)
                print(f"{label}: mean speed {speed:.3f} m/s", flush=True)
            except SystemExit as exc:
                print(f"{label}: failed: {exc}", flush=True)
    print(f"{'':56s} {'RMS 2nd half':>13s} {'radial RMS':>11s}")
    for label, (rms, radial) in rows.items():
        print(f"{label:56s} {rms:10.3f} m {radial:9.3f} m")
    ours_rms = next(iter(rows.values()))[0]
    best = min((v[0] for k, v in rows.items() if not k.startswith("(a)")), default=math.nan)
    print(f"ours / PX4's best: {ours_rms / best:.2f} (goal <= 0.5)")
    return 0


if __name__ == "__main__":
    from results_page import results_page

    with results_page("vs_px4", "The circle: ours against PX4's own controllers"):
        sys.exit(main())
