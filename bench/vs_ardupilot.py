"""The same plant, the same circle, ours and ArduPilot's at its best, all on real ArduPilot Rover
SITL (../shared/ardupilot-sitl or --ardupilot / ACV_ARDUPILOT) driving the plant FMU through
`acv sitl-physics`:

(a) ours: `acv sitl` (scenario vehicle_sitl: `vehicle` with the link's delays predicted over), the
    underactuated FxTSMC flying through `acv hil` in MANUAL (RC_CHANNELS_OVERRIDE at --rate);
(b) Rover GUIDED following the reference point, streamed at 10 Hz as SET_POSITION_TARGET_LOCAL_NED
    (position only: Rover navigates to it with its waypoint, speed and steering-rate controllers);
(c) Rover GUIDED following velocity targets at 10 Hz: the reference's velocity plus a position
    loop of this ground station's. Rover's handler (Rover/GCS_MAVLink_Rover.cpp) takes either a
    position or a velocity, never both (a position wins), and drops a message whose acceleration
    is not masked out, so position + velocity + acceleration feed-forward cannot be sent;
(d) Rover's own CIRCLE mode (CIRC_RADIUS 3, CIRC_SPEED 0.3, CIRC_DIR 1), the plant started at the
    circle's centre (the mode circles where it was entered). The mode keeps no time along the
    circle, so its measure is the radial error.
(b)-(d) with Rover tuned for this craft by bench/ardupilot_guided.parm (every name read back; one
this ArduPilot lacks is an error), (d) also bench/ardupilot_circle.parm.

All errors come from the vehicle's own LOCAL_POSITION_NED (for (a) the bridge's ticks, else this
ground station's samples at --rate), RMS over the second half of the run: against the reference
at the time, and as the radial error |p| - 3 m; printed with ours over ArduPilot's best (goal
<= 0.25). The figure eight, ours against Rover AUTO on a dense mission: bench/vs_ardupilot_auto.py.

Runs itself inside a private network namespace (SITL listens on 0.0.0.0); needs root.
usage: python bench/vs_ardupilot.py [--ardupilot PATH] [--duration 60] [--rate 50]
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from controller_runtime.log.reader import read_run
from controller_runtime.scenario import load_scenario
from hil.ardupilot.sitl import default_parm_files, read_parm_file, sitl_command
from hil.bridge.preflight import Preflight
from hil.mavlink.dialect import ARDUPILOT_MODES, mavlink
from hil.mavlink.link import VehicleLink
from hil.sitl.netns import run_in_private_netns

ROOT = Path(__file__).resolve().parent.parent
GUIDED = Path(__file__).resolve().parent / "ardupilot_guided.parm"
CIRCLE = Path(__file__).resolve().parent / "ardupilot_circle.parm"
TARGET_HZ = 10.0
RADIUS = 3.0  # the `vehicle` circle's, centred on the origin
GAIN, CORRECTION = 0.5, 0.15  # the ground station's position loop of (c) [1/s, m/s]
POSITION_ONLY = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
VELOCITY_ONLY = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def _acv(*args: str) -> list[str]:
    return [sys.executable, "-m", "controller_runtime.cli", *args]


def _second_half(t: np.ndarray, ex: np.ndarray, ey: np.ndarray, duration: float) -> float:
    keep = t >= duration / 2
    return float(np.sqrt(np.mean(ex[keep] ** 2 + ey[keep] ** 2)))


def ours(binary: Path, duration: float, rate: float, work: Path) -> tuple[float, float, float]:
    """(RMS second half, the same of the radial error, peak thrust) of `acv sitl --scenario vehicle_sitl`."""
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
    late = ticks["t"] >= duration / 2
    radial = np.hypot(ticks["x"][late], ticks["y"][late]) - RADIUS
    return (_second_half(ticks["t"], ticks["x"] - ticks["x_d"], ticks["y"] - ticks["y_d"], duration),
            float(np.sqrt(np.mean(radial ** 2))), float(ticks["thrust"].max()))


def corrected_velocity(ref, target: tuple[float, float], position) -> tuple[float, float]:
    """(v_north, v_east): the reference's velocity plus this ground station's position loop
    toward `target` (north, east), GAIN per second and CORRECTION at most; the reference's alone
    while no position has come (`position`: the vehicle's north, east, ...)."""
    vn, ve = ref[3], ref[2]
    if position is None:
        return vn, ve
    cn, ce = GAIN * (target[0] - position[0]), GAIN * (target[1] - position[1])
    size = math.hypot(cn, ce)
    if size > CORRECTION:
        cn, ce = cn * CORRECTION / size, ce * CORRECTION / size
    return vn + cn, ve + ce


def fly_sampled(link: VehicleLink, duration: float, rate: float, send, who: str) -> list[tuple[float, ...]]:
    """`duration` seconds of an armed vehicle: send(t) at TARGET_HZ (None: nothing to send),
    LOCAL_POSITION_NED sampled at `rate`; rows (t, north, east, v_north, v_east). SystemExit
    when `who` disarms on its own."""
    samples = []
    t0 = time.monotonic()
    next_target = next_sample = 0.0
    while (t := time.monotonic() - t0) < duration:
        link.receive()
        if send is not None and t >= next_target:
            send(t)
            next_target += 1.0 / TARGET_HZ
        if t >= next_sample and link.tel.position is not None:
            samples.append((t, *link.tel.position))
            next_sample += 1.0 / rate
        if not link.tel.armed:
            raise SystemExit(f"{who} disarmed at t = {t:.1f} s ({link.tel.last_text!r})")
        link.wait_step()
    return samples


def _fly_rover(binary: Path, duration: float, rate: float, work: Path, tuning: list[Path], mode: str,
               physics_args: list[str], send=None, name: str = "rover", before_mode=None) -> np.ndarray:
    """Boot SITL on `acv sitl-physics`, call before_mode(link) (a mission's upload), enter `mode`,
    arm, call send(t, link) at TARGET_HZ, sample LOCAL_POSITION_NED at `rate`; rows (t, north,
    east, v_north, v_east)."""
    physics = subprocess.Popen(_acv("sitl-physics", *physics_args, "--duration", f"{duration + 400:g}",
                                    "--out", str(work / f"{name}-physics.mcap")), cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.0)
    console = open(work / f"{name}-sitl.txt", "wb")  # noqa: SIM115 - closed below
    sitl = subprocess.Popen(sitl_command(binary, 10, default_parm_files(binary, tuning)), cwd=work, stdout=console,
                            stderr=subprocess.STDOUT)
    link, samples = None, []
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
        for path in tuning:
            unknown = sorted(n for n in read_parm_file(path) if link.read_param(n) is None)
            if unknown:
                raise SystemExit(f"this ArduPilot does not know {unknown} ({path})")
        pre.wait_ready(180, 0.5)
        if link.set_param("SIM_SPEEDUP", 1.0) != 1.0:
            raise SystemExit("SITL did not take SIM_SPEEDUP = 1")
        if before_mode is not None:
            before_mode(link)
        pre.enter_mode(mode, ARDUPILOT_MODES[mode])
        pre.arm()
        samples = fly_sampled(link, duration, rate, None if send is None else lambda t: send(t, link), "Rover")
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
    np.save(work / f"{name}-samples.npy", s)
    return s


def _tracking(samples: np.ndarray, duration: float, origin: tuple[float, float]) -> tuple[float, float, float]:
    """(RMS second half against the reference, the same of the radial error, mean speed)."""
    reference, ref = load_scenario("vehicle").build_reference(), [0.0] * 6
    ex, ey = [], []
    for t, north, east, *_ in samples:
        reference.sample(float(t), ref)
        ex.append(origin[0] + east - ref[0])
        ey.append(origin[1] + north - ref[1])
    t = samples[:, 0]
    x, y = origin[0] + samples[:, 2], origin[1] + samples[:, 1]
    radial = np.hypot(x, y) - RADIUS
    late = t >= duration / 2
    speed = np.hypot(samples[late, 3], samples[late, 4]).mean()
    return (_second_half(t, np.array(ex), np.array(ey), duration), float(np.sqrt(np.mean(radial[late] ** 2))),
            float(speed))


def ardupilot_guided(binary: Path, duration: float, rate: float, work: Path,
                     tuning: Path = GUIDED, velocity: bool = False) -> tuple[float, float, float]:
    """Rover GUIDED following the reference streamed at TARGET_HZ: its point (position only), or
    with `velocity` its velocity plus a position loop of ours (GAIN, at most CORRECTION), sent as
    a velocity-only target. Rover takes no more than one of them: its handler of
    SET_POSITION_TARGET_LOCAL_NED (Rover/GCS_MAVLink_Rover.cpp) uses the position alone when one
    is given, and drops any message whose acceleration is not masked out."""
    scenario = load_scenario("vehicle")
    x0, y0 = scenario.initial[:2]
    reference, ref = scenario.build_reference(), [0.0] * 6

    def send(t: float, link: VehicleLink) -> None:
        reference.sample(t, ref)
        if not velocity:
            link.mav.set_position_target_local_ned_send(int(t * 1e3), link.target_system, link.target_component,
                                                        mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
                                                        ref[1] - y0, ref[0] - x0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0)
            return
        vn, ve = corrected_velocity(ref, (ref[1] - y0, ref[0] - x0), link.tel.position)
        link.mav.set_position_target_local_ned_send(int(t * 1e3), link.target_system, link.target_component,
                                                    mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY,
                                                    0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0)

    samples = _fly_rover(binary, duration, rate, work, [tuning], "GUIDED", ["--scenario", "vehicle"], send,
                         name="guided-velocity" if velocity else "guided")
    return _tracking(samples, duration, (x0, y0))


def ardupilot_circle(binary: Path, duration: float, rate: float, work: Path) -> tuple[float, float, float]:
    """Rover's own CIRCLE mode (Rover/mode_circle.cpp): the centre is where the craft is when the
    mode starts, so the plant starts at the circle's centre, facing the reference's start; the
    mode drives out to CIRC_RADIUS and goes round at CIRC_SPEED (bench/ardupilot_circle.parm). Its
    radial error is its measure (the mode keeps no time along the circle)."""
    start = work / "circle-start.toml"
    start.write_text('extends = "vehicle"\nname = "vehicle_circle_centre"\n[initial]\nx = 0.0\ny = 0.0\n'
                     f"theta = {-math.pi / 2!r}\n")
    samples = _fly_rover(binary, duration, rate, work, [GUIDED, CIRCLE], "CIRCLE", ["--config", str(start)],
                         name="circle")
    return _tracking(samples, duration, (0.0, 0.0))


def inner(args: argparse.Namespace) -> None:
    binary = Path(args.ardupilot).resolve()
    with work_dir(args, "acv-bench-vs-") as work:
        print(f"bench/vs_ardupilot.py: the `vehicle` circle (3 m, 0.3 m/s, 0.3 m off at the start), "
              f"{args.duration:g} s, on {binary}", flush=True)
        if args.only != "ardupilot":
            rms_a, radial_a, peak = ours(binary, args.duration, args.rate, work)
            print(f"(a) acv hil, underactuated FxTSMC, MANUAL at {args.rate:g} Hz: RMS {rms_a:.3f} m, radial "
                  f"{radial_a:.3f} m (peak thrust {peak:.2f} N)", flush=True)
        if args.only != "ours":
            tuning = Path(args.tuning).resolve()
            rms_b, radial_b, speed = ardupilot_guided(binary, args.duration, args.rate, work, tuning)
            print(f"(b) Rover GUIDED, position targets at {TARGET_HZ:g} Hz, {tuning.name}: RMS {rms_b:.3f} m, "
                  f"radial {radial_b:.3f} m (mean speed {speed:.2f} m/s)", flush=True)
            rms_c, radial_c, speed = ardupilot_guided(binary, args.duration, args.rate, work, tuning, velocity=True)
            print(f"(c) Rover GUIDED, velocity targets at {TARGET_HZ:g} Hz (the reference's velocity plus "
                  f"{GAIN:g}/s of its position error, at most {CORRECTION:g} m/s): RMS {rms_c:.3f} m, radial "
                  f"{radial_c:.3f} m (mean speed {speed:.2f} m/s)", flush=True)
            rms_d, radial_d, speed = ardupilot_circle(binary, args.duration, args.rate, work)
            print(f"(d) Rover CIRCLE, {CIRCLE.name}: radial {radial_d:.3f} m (RMS against the timed reference "
                  f"{rms_d:.3f} m, which the mode does not follow; mean speed {speed:.2f} m/s)", flush=True)
    if args.only is None:
        print(f"ours / ArduPilot's best: {rms_a / min(rms_b, rms_c):.2f} against GUIDED's best on the timed "
              f"reference, {radial_a / min(radial_b, radial_c, radial_d):.2f} on the radial error (goal <= 0.25)")


def bench_parser(doc: str, tuning: Path, tuning_help: str) -> argparse.ArgumentParser:
    """The options the Rover benches share (this one and bench/vs_ardupilot_auto.py)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--ardupilot", default=os.environ.get("ACV_ARDUPILOT",
                                                             str(ROOT.parent / "shared/ardupilot-sitl/ardurover")))
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=50.0)
    parser.add_argument("--only", choices=("ours", "ardupilot"), help="fly one of the two")
    parser.add_argument("--keep", help="keep the logs and SITL's output in this folder")
    parser.add_argument("--tuning", default=str(tuning), help=tuning_help)
    parser.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    return parser


def run_bench(parser: argparse.ArgumentParser, inner) -> None:
    """inner(args) inside a private network namespace: this script run again there with the same
    arguments and --inner."""
    args = parser.parse_args()
    if args.inner:
        inner(args)
        return
    sys.exit(run_in_private_netns([sys.executable, os.path.abspath(sys.argv[0]), "--inner", *sys.argv[1:]]))


@contextlib.contextmanager
def work_dir(args: argparse.Namespace, prefix: str) -> Iterator[Path]:
    """--keep's folder, else a temporary one removed at the end."""
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        work = Path(args.keep or tmp)
        work.mkdir(parents=True, exist_ok=True)
        yield work


def main() -> None:
    run_bench(bench_parser(__doc__, GUIDED, "Rover's parameters for (b) and (c)"), inner)


if __name__ == "__main__":
    from results_page import results_page

    with results_page("vs_ardupilot", "The circle: ours against ArduPilot Rover's own controllers"):
        main()
