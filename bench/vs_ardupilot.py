"""The same plant, the same circle, two controllers, both on real ArduPilot Rover SITL
(../shared/ardupilot-sitl or --ardupilot / ACV_ARDUPILOT) driving the plant FMU through
`acv sitl-physics`:

(a) ours: `acv sitl` (scenario vehicle_sitl: `vehicle` with the link's delays predicted over), the
    underactuated FxTSMC flying through `acv hil` in MANUAL (RC_CHANNELS_OVERRIDE at --rate);
(b) ArduPilot's: Rover in GUIDED following the reference point, streamed at 10 Hz as
    SET_POSITION_TARGET_LOCAL_NED (position only: Rover takes the position and navigates to it
    with its own waypoint, speed and steering-rate controllers), with Rover tuned for this craft
    by bench/ardupilot_guided.parm (every name read back; one this ArduPilot lacks is an error).

Both errors are measured the same way, from the vehicle's own LOCAL_POSITION_NED against the
reference at the time it is used (for (a) the bridge's ticks, for (b) this ground station's
samples at --rate), RMS over the second half of the run; printed side by side with their ratio
(goal: ours <= 0.5 x ArduPilot's).

Runs itself inside a private network namespace (SITL listens on 0.0.0.0); needs root.
usage: python bench/vs_ardupilot.py [--ardupilot PATH] [--duration 60] [--rate 50]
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

from controller_runtime.log.reader import read_run
from controller_runtime.scenario import load_scenario
from hil.link import VehicleLink
from hil.mavlink import ARDUPILOT_MODES, mavlink
from hil.preflight import Preflight
from hil.sitl_launcher import default_parm_files, read_parm_file, run_in_private_netns, sitl_command

ROOT = Path(__file__).resolve().parent.parent
GUIDED = Path(__file__).resolve().parent / "ardupilot_guided.parm"
TARGET_HZ = 10.0
POSITION_ONLY = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def _acv(*args: str) -> list[str]:
    return [sys.executable, "-m", "controller_runtime.cli", *args]


def _second_half(t: np.ndarray, ex: np.ndarray, ey: np.ndarray, duration: float) -> float:
    keep = t >= duration / 2
    return float(np.sqrt(np.mean(ex[keep] ** 2 + ey[keep] ** 2)))


def ours(binary: Path, duration: float, rate: float, work: Path) -> tuple[float, float]:
    """(RMS second half, peak thrust) of `acv sitl --scenario vehicle_sitl`."""
    log = work / "ours.mcap"
    cmd = _acv("sitl", "--ardupilot", str(binary), "--scenario", "vehicle_sitl", "--duration", f"{duration:g}",
               "--rate", f"{rate:g}", "--out", str(log))
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=duration + 200)
    if run.returncode != 0:
        raise SystemExit(f"acv sitl failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    ticks = read_run(log).ticks
    fresh = ticks["lateness_us"] >= 0  # a stale tick (no new telemetry) repeats the previous sample
    ticks = ticks[fresh]
    # the measured position against the reference (x_e, y_e are of the state the controller predicted)
    return (_second_half(ticks["t"], ticks["x"] - ticks["x_d"], ticks["y"] - ticks["y_d"], duration),
            float(ticks["thrust"].max()))


def ardupilot_guided(binary: Path, duration: float, rate: float, work: Path,
                     tuning: Path = GUIDED) -> tuple[float, float]:
    """(RMS second half, mean speed) of Rover GUIDED following the streamed reference point."""
    scenario = load_scenario("vehicle")
    x0, y0 = scenario.config.initial.x, scenario.config.initial.y
    physics = subprocess.Popen(_acv("sitl-physics", "--scenario", "vehicle", "--duration", f"{duration + 400:g}",
                                    "--out", str(work / "guided-physics.mcap")), cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.0)
    console = open(work / "guided-sitl.txt", "wb")  # noqa: SIM115 - closed below
    sitl = subprocess.Popen(sitl_command(binary, 10, default_parm_files(binary, [tuning])), cwd=work, stdout=console,
                            stderr=subprocess.STDOUT)
    link = None
    try:
        for _ in range(100):
            try:
                link = VehicleLink("tcp:127.0.0.1:5760")
                break
            except OSError:
                time.sleep(0.2)
        assert link is not None, "SITL never opened tcp:5760"
        link.wait_for_vehicle(60)
        pre = Preflight(link, "ardupilot", say=lambda text: None)
        pre.request_telemetry(rate)
        wanted = read_parm_file(tuning)
        got = {name: link.read_param(name) for name in wanted}
        unknown = sorted(n for n, v in got.items() if v is None)
        if unknown:
            raise SystemExit(f"this ArduPilot does not know {unknown} ({tuning})")
        pre.wait_ready(180, 0.5)
        if link.set_param("SIM_SPEEDUP", 1.0) != 1.0:
            raise SystemExit("SITL did not take SIM_SPEEDUP = 1")
        pre.enter_mode("GUIDED", ARDUPILOT_MODES["GUIDED"])
        pre.arm()
        reference = scenario.build_reference()
        ref = [0.0] * 6
        samples = []
        t0 = time.monotonic()
        next_target = next_sample = 0.0
        while (t := time.monotonic() - t0) < duration:
            link.receive()
            if t >= next_target:
                reference.sample(t, ref)
                link.mav.set_position_target_local_ned_send(int(t * 1e3), link.target_system, link.target_component,
                                                            mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
                                                            ref[1] - y0, ref[0] - x0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0)
                next_target += 1.0 / TARGET_HZ
            if t >= next_sample and link.tel.position is not None:
                reference.sample(t, ref)
                north, east, vn, ve = link.tel.position
                samples.append((t, x0 + east - ref[0], y0 + north - ref[1], math.hypot(vn, ve)))
                next_sample += 1.0 / rate
            if not link.tel.armed:
                raise SystemExit(f"Rover disarmed at t = {t:.1f} s")
            link.wait_step()
        link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    finally:
        if link is not None:
            link.close()
        sitl.terminate()
        sitl.wait(timeout=20)
        console.close()
        physics.terminate()
        physics.wait(timeout=20)
    s = np.array(samples)
    np.save(work / "guided-samples.npy", s)  # t, error x, error y, speed
    return _second_half(s[:, 0], s[:, 1], s[:, 2], duration), float(s[s[:, 0] >= duration / 2, 3].mean())


def inner(args: argparse.Namespace) -> None:
    binary = Path(args.ardupilot).resolve()
    with tempfile.TemporaryDirectory(prefix="acv-bench-vs-") as tmp:
        work = Path(args.keep or tmp)
        work.mkdir(parents=True, exist_ok=True)
        print(f"bench/vs_ardupilot.py: the `vehicle` circle (3 m, 0.3 m/s, 0.3 m off at the start), "
              f"{args.duration:g} s, on {binary}", flush=True)
        if args.only != "ardupilot":
            rms_a, peak = ours(binary, args.duration, args.rate, work)
            print(f"(a) acv hil, underactuated FxTSMC, MANUAL at {args.rate:g} Hz: RMS {rms_a:.3f} m "
                  f"(peak thrust {peak:.2f} N)", flush=True)
        if args.only != "ours":
            tuning = Path(args.tuning).resolve()
            rms_b, speed = ardupilot_guided(binary, args.duration, args.rate, work, tuning)
            print(f"(b) Rover GUIDED, SET_POSITION_TARGET_LOCAL_NED at {TARGET_HZ:g} Hz, {tuning.name}: "
                  f"RMS {rms_b:.3f} m (mean speed {speed:.2f} m/s)", flush=True)
    if args.only is None:
        print(f"ours / ArduPilot's: {rms_a / rms_b:.2f} (goal <= 0.50)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ardupilot", default=os.environ.get("ACV_ARDUPILOT",
                                                             str(ROOT.parent / "shared/ardupilot-sitl/ardurover")))
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=50.0)
    parser.add_argument("--only", choices=("ours", "ardupilot"), help="fly one of the two")
    parser.add_argument("--keep", help="keep the logs and SITL's output in this folder")
    parser.add_argument("--tuning", default=str(GUIDED), help="Rover's parameters for (b)")
    parser.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inner:
        inner(args)
        return
    cmd = [sys.executable, __file__, "--inner", "--ardupilot", args.ardupilot, "--duration", f"{args.duration:g}",
           "--rate", f"{args.rate:g}",
           *(["--only", args.only] if args.only else []), *(["--keep", args.keep] if args.keep else []),
           "--tuning", args.tuning]
    sys.exit(run_in_private_netns(cmd))


if __name__ == "__main__":
    main()
