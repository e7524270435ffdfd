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
(b') (b) with S-curve navigation (GUID_OPTIONS bit 6, bench/ardupilot_guided_scurve.parm) in
    place of the position controller's input shaping;
(c') Rover GUIDED following speed and turn-rate targets at 10 Hz: SET_POSITION_TARGET_LOCAL_NED
    with a body-frame velocity and yaw_rate, which Rover flies as a speed and a turn rate
    (set_desired_turn_rate_and_speed); the speed is (c)'s, the turn rate the reference's own plus a
    course loop of this ground station's toward (c)'s velocity. (A velocity in MAV_FRAME_LOCAL_NED
    with a yaw rate is driven backwards whenever its north component is negative: the handler takes
    the direction from vx alone.) SET_ATTITUDE_TARGET reaches the same two calls of Rover's GUIDED
    (set_desired_heading_and_speed with a heading, set_desired_turn_rate_and_speed with a body yaw
    rate, the thrust taken as a share of WP_SPEED), so (c) and (c') stand for it;
(d) Rover's own CIRCLE mode (CIRC_RADIUS 3, CIRC_SPEED 0.3, CIRC_DIR 1), the plant started at the
    circle's centre (the mode circles where it was entered). The mode keeps no time along the
    circle, so its measure is the radial error;
(f) Rover FOLLOW behind a virtual lead at the reference point: GLOBAL_POSITION_INT with the
    reference's velocity at 10 Hz from system id 10 (bench/ardupilot_follow.parm: FOLL_SYSID 10,
    FOLL_OFS_X 0.001 m, since offsets of exactly zero are taken from the first distance). Rover
    commands the lead's velocity plus FOLL_POS_P times the distance, capped at WP_SPEED.
(b)-(f) with Rover tuned for this craft by bench/ardupilot_guided.parm (every name read back; one
this ArduPilot lacks is an error), (d) also bench/ardupilot_circle.parm. `--routes` flies a few.

All errors come from the vehicle's own LOCAL_POSITION_NED (for (a) the bridge's ticks, else this
ground station's samples at --rate), RMS over the second half of the run: against the reference
at the time, and as the radial error |p| - 3 m; printed with ours over ArduPilot's best (goal
<= 0.25). The figure eight, ours against Rover AUTO on a dense mission: bench/vs_ardupilot_auto.py.

Runs itself inside a private network namespace (SITL listens on 0.0.0.0); needs root.
usage: python bench/vs_ardupilot.py [--ardupilot PATH] [--duration 60] [--rate 50] [--routes b,c,c2,...]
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
SCURVE = Path(__file__).resolve().parent / "ardupilot_guided_scurve.parm"
FOLLOW = Path(__file__).resolve().parent / "ardupilot_follow.parm"
LEAD_SYSID = 10  # the virtual lead of (f): FOLL_SYSID in bench/ardupilot_follow.parm
EARTH_RADIUS = 6378137.0  # m: ArduPilot's Location offsets use the same sphere at these distances
ROUTES = ("ours", "b", "b2", "c", "c2", "d", "f")
TARGET_HZ = 10.0
RADIUS = 3.0  # the `vehicle` circle's, centred on the origin
GAIN, CORRECTION = 0.5, 0.15  # the ground station's position loop of (c) [1/s, m/s]
REFERENCE_SPEED, STALLED = 0.3, 0.5  # m/s; a route slower than this share of it did not fly the circle
COURSE_GAIN = 1.0  # 1/s: the ground station's course loop of (c'), --course-gain
POSITION_ONLY = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
VELOCITY_ONLY = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
SPEED_AND_TURN_RATE = VELOCITY_ONLY & ~mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


def _acv(*args: str) -> list[str]:
    return [sys.executable, "-m", "controller_runtime.cli", *args]


def _second_half(t: np.ndarray, ex: np.ndarray, ey: np.ndarray, duration: float) -> float:
    keep = t >= duration / 2
    return float(np.sqrt(np.mean(ex[keep] ** 2 + ey[keep] ** 2)))


def bridge_errors(ticks: np.ndarray, duration: float) -> tuple[float, float]:
    """(RMS, radial RMS) over the second half of an `acv sitl` log's ticks with fresh telemetry (a
    stale tick repeats the sample before), of the position as the bridge got it (the vehicle's
    LOCAL_POSITION_NED; a controller's x_e, y_e may be of the state it predicted) against the
    tick's reference: the measure of every row."""
    t = ticks[ticks["lateness_us"] >= 0]
    late = t["t"] >= duration / 2
    radial = np.hypot(t["x"][late], t["y"][late]) - RADIUS
    return (_second_half(t["t"], t["x"] - t["x_d"], t["y"] - t["y_d"], duration),
            float(np.sqrt(np.mean(radial ** 2))))


def ours(binary: Path, duration: float, rate: float, work: Path) -> tuple[float, float, float]:
    """(RMS second half, the same of the radial error, peak thrust) of `acv sitl --scenario vehicle_sitl`."""
    log = work / "ours.mcap"
    cmd = _acv("sitl", "--ardupilot", str(binary), "--scenario", "vehicle_sitl", "--duration", f"{duration:g}",
               "--rate", f"{rate:g}", "--out", str(log))
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=duration + 200)
    if run.returncode != 0:
        raise SystemExit(f"acv sitl failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    ticks = read_run(log).ticks
    return (*bridge_errors(ticks, duration), float(ticks["thrust"].max()))


def corrected_velocity(ref, target: tuple[float, float], position, gain: float = GAIN,
                       limit: float = CORRECTION) -> tuple[float, float]:
    """(v_north, v_east): the reference's velocity plus this ground station's position loop
    toward `target` (north, east), `gain` per second and `limit` at most; the reference's alone
    while no position has come (`position`: the vehicle's north, east, ...)."""
    vn, ve = ref[3], ref[2]
    if position is None:
        return vn, ve
    cn, ce = gain * (target[0] - position[0]), gain * (target[1] - position[1])
    size = math.hypot(cn, ce)
    if size > limit:
        cn, ce = cn * limit / size, ce * limit / size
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


def turn_rate_target(ref, velocity_ne: tuple[float, float], tel, gain: float = COURSE_GAIN) -> float:
    """The NED yaw rate (clockwise) of (c'): the reference's own turn rate, plus COURSE_GAIN times
    the error of the craft's measured course (its heading while it barely moves) toward
    `velocity_ne`. The course, not the heading: a hovercraft slides sideways through a turn."""
    vx, vy, ax, ay = ref[2], ref[3], ref[4], ref[5]
    omega = (vx * ay - vy * ax) / max(vx * vx + vy * vy, 1e-6)  # counter-clockwise, the paper's frame
    if tel.position is not None and math.hypot(tel.position[2], tel.position[3]) > 0.05:
        have = math.atan2(tel.position[3], tel.position[2])
    elif tel.attitude is not None:
        have = tel.attitude[0]
    else:
        return -omega
    error = (math.atan2(velocity_ne[1], velocity_ne[0]) - have + math.pi) % (2 * math.pi) - math.pi
    return -omega + gain * error


def ardupilot_guided(binary: Path, duration: float, rate: float, work: Path, tuning: list[Path],
                     target: str = "position", course_gain: float = COURSE_GAIN) -> tuple[float, float, float]:
    """Rover GUIDED following the reference streamed at TARGET_HZ as SET_POSITION_TARGET_LOCAL_NED:
    `target` "position": its point; "velocity": its velocity plus a position loop of ours (GAIN,
    at most CORRECTION), velocity only; "turn_rate": that velocity's speed with the turn rate of
    turn_rate_target, in the body frame. Rover's handler (Rover/GCS_MAVLink_Rover.cpp) uses a
    position alone when one is given, and drops any message whose acceleration is not masked out."""
    scenario = load_scenario("vehicle")
    x0, y0 = scenario.initial[:2]
    reference, ref = scenario.build_reference(), [0.0] * 6

    def send(t: float, link: VehicleLink) -> None:
        reference.sample(t, ref)
        mav, ids = link.mav, (int(t * 1e3), link.target_system, link.target_component)
        if target == "position":
            mav.set_position_target_local_ned_send(*ids, mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
                                                   ref[1] - y0, ref[0] - x0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0)
            return
        vn, ve = corrected_velocity(ref, (ref[1] - y0, ref[0] - x0), link.tel.position)
        if target == "velocity":
            mav.set_position_target_local_ned_send(*ids, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY,
                                                   0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0)
            return
        mav.set_position_target_local_ned_send(*ids, mavlink.MAV_FRAME_BODY_NED, SPEED_AND_TURN_RATE, 0, 0, 0,
                                               math.hypot(vn, ve), 0, 0, 0, 0, 0, 0,
                                               turn_rate_target(ref, (vn, ve), link.tel, course_gain))

    samples = _fly_rover(binary, duration, rate, work, tuning, "GUIDED", ["--scenario", "vehicle"], send,
                         name=f"guided-{target}-{len(tuning)}")
    return _tracking(samples, duration, (x0, y0))


def home(link: VehicleLink, timeout: float = 30.0) -> tuple[float, float, int]:
    """(lat, lon) in degrees and the altitude above sea level in mm where the craft is now (before
    it moves: its EKF's origin)."""
    deadline = time.monotonic() + timeout
    link.send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    while time.monotonic() < deadline:
        for msg in link.receive():
            if msg.get_type() == "GLOBAL_POSITION_INT" and msg.lat != 0:
                return msg.lat / 1e7, msg.lon / 1e7, msg.alt
        link.wait_step()
    raise SystemExit("no GLOBAL_POSITION_INT from the vehicle")


MissionItem = tuple[int, int, tuple[float, float, float, float], int, int]  # frame, command, params 1-4, lat, lon
MISSION_TIMEOUT_S = 60.0


def upload_mission(link: VehicleLink, items: list[MissionItem], who: str = "the vehicle") -> None:
    """The mission protocol: MISSION_COUNT, then one MISSION_ITEM_INT per MISSION_REQUEST(_INT),
    until MISSION_ACK; lat and lon in 1e-7 degrees, relative altitude 0."""
    link.mav.mission_count_send(link.target_system, link.target_component, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    deadline = time.monotonic() + MISSION_TIMEOUT_S
    while time.monotonic() < deadline:
        for msg in link.receive():
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                frame, command, params, lat, lon = items[msg.seq]
                link.mav.mission_item_int_send(link.target_system, link.target_component, msg.seq, frame, command,
                                               0, 1, *params, lat, lon, 0.0, mavlink.MAV_MISSION_TYPE_MISSION)
            elif kind == "MISSION_ACK":
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise SystemExit(f"{who} refused the mission (MISSION_ACK type {msg.type})")
                return
        link.wait_step()
    raise SystemExit("the mission upload did not finish (no MISSION_ACK)")


def waypoint(origin: tuple[float, ...], north: float, east: float, yaw: float = 0.0) -> MissionItem:
    """A NAV_WAYPOINT `north`, `east` metres from `origin`, at relative altitude 0 (`yaw`: its
    param 4, NaN for PX4's "unchanged")."""
    lat, lon = offset_location(origin, north, east)
    return (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, yaw),
            round(lat * 1e7), round(lon * 1e7))


def offset_location(origin: tuple[float, ...], north: float, east: float) -> tuple[float, float]:
    """(lat, lon) in degrees `north`, `east` metres from `origin`, as ArduPilot's Location.offset."""
    lat0, lon0 = origin[:2]
    return (lat0 + math.degrees(north / EARTH_RADIUS),
            lon0 + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0)))))


def ardupilot_follow(binary: Path, duration: float, rate: float, work: Path) -> tuple[float, float, float]:
    """(f) on the circle: (RMS second half, radial RMS, mean speed)."""
    samples, origin = follow_samples(binary, duration, rate, work, "vehicle")
    return _tracking(samples, duration, origin)


def follow_samples(binary: Path, duration: float, rate: float, work: Path, scenario_name: str,
                   tuning: tuple[Path, ...] = (GUIDED, FOLLOW)) -> tuple[np.ndarray, tuple[float, float]]:
    """Rover FOLLOW behind a virtual lead at the scenario's reference point: GLOBAL_POSITION_INT at
    TARGET_HZ from LEAD_SYSID with the reference's velocity and course, and its HEARTBEAT at 1 Hz;
    the samples of _fly_rover and the craft's start (SITL's origin)."""
    scenario = load_scenario(scenario_name)
    x0, y0 = scenario.initial[:2]
    reference, ref, lead = scenario.build_reference(), [0.0] * 6, {}

    def before_mode(link: VehicleLink) -> None:
        lead["origin"] = home(link)
        lead["mav"] = mavlink.MAVLink(link.conn, srcSystem=LEAD_SYSID, srcComponent=1)
        lead["beat"] = -1.0

    def send(t: float, link: VehicleLink) -> None:
        reference.sample(t, ref)
        mav = lead["mav"]
        if t - lead["beat"] >= 1.0:
            mav.heartbeat_send(mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                               mavlink.MAV_STATE_ACTIVE)
            lead["beat"] = t
        lat, lon = offset_location(lead["origin"], ref[1] - y0, ref[0] - x0)
        course = math.degrees(math.atan2(ref[2], ref[3])) % 360.0
        # at the craft's own height, above the sea as above home: a lead 584 m below is out of FOLL_DIST_MAX
        mav.global_position_int_send(int(t * 1e3), round(lat * 1e7), round(lon * 1e7), lead["origin"][2], 0,
                                     round(ref[3] * 100), round(ref[2] * 100), 0, round(course * 100) % 36000)

    samples = _fly_rover(binary, duration, rate, work, list(tuning), "FOLLOW", ["--scenario", scenario_name], send,
                         name=f"follow-{scenario_name}", before_mode=before_mode)
    return samples, (x0, y0)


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
    routes = flights(args, ROUTES)
    tuning = Path(args.tuning).resolve()
    rms, radial = {}, {}  # a route flown again keeps its best flight
    with work_dir(args, "acv-bench-vs-") as work:
        print(f"bench/vs_ardupilot.py: the `vehicle` circle (3 m, 0.3 m/s, 0.3 m off at the start), "
              f"{args.duration:g} s, on {binary}", flush=True)
        for route in routes:
            if route == "ours":
                e, r, peak = ours(binary, args.duration, args.rate, work)
                print(f"(a) acv hil, underactuated FxTSMC, MANUAL at {args.rate:g} Hz: RMS {e:.3f} m, "
                      f"radial {r:.3f} m (peak thrust {peak:.2f} N)", flush=True)
            else:
                what, (e, r, speed) = _fly_route(route, binary, args, work, tuning)
                print(f"{what}: RMS {e:.3f} m, radial {r:.3f} m (mean speed {speed:.2f} m/s)", flush=True)
                if speed < STALLED * REFERENCE_SPEED:
                    print(f"  ({route} did not fly the circle: under {STALLED:g} of its speed, left out of the best)")
                    continue
            rms[route], radial[route] = min(e, rms.get(route, e)), min(r, radial.get(route, r))
    theirs = [r for r in rms if r != "ours"]
    if "ours" in rms and theirs:
        best = min((r for r in theirs if r != "d"), key=rms.get, default=None)  # CIRCLE keeps no time
        best_radial = min(theirs, key=radial.get)
        if best is not None:
            print(f"ours / ArduPilot's best on the timed reference ({best}): {rms['ours'] / rms[best]:.2f}")
        print(f"ours / ArduPilot's best on the radial error ({best_radial}): "
              f"{radial['ours'] / radial[best_radial]:.2f} (goal <= 0.25)")


def _fly_route(route: str, binary: Path, args: argparse.Namespace, work: Path, tuning: Path):
    """(its line's words, its figures) of one of Rover's routes."""
    d, r = args.duration, args.rate
    if route == "b":
        return (f"(b) Rover GUIDED, position targets at {TARGET_HZ:g} Hz, {tuning.name}",
                ardupilot_guided(binary, d, r, work, [tuning]))
    if route == "b2":
        return (f"(b') Rover GUIDED, position targets at {TARGET_HZ:g} Hz, S-curves ({SCURVE.name})",
                ardupilot_guided(binary, d, r, work, [tuning, SCURVE]))
    if route == "c":
        return (f"(c) Rover GUIDED, velocity targets at {TARGET_HZ:g} Hz (the reference's velocity plus {GAIN:g}/s "
                f"of its position error, at most {CORRECTION:g} m/s)",
                ardupilot_guided(binary, d, r, work, [tuning], "velocity"))
    if route == "c2":
        return (f"(c') Rover GUIDED, speed and turn-rate targets at {TARGET_HZ:g} Hz (c's speed, the reference's "
                f"turn rate plus {args.course_gain:g}/s of the course error)",
                ardupilot_guided(binary, d, r, work, [tuning], "turn_rate", args.course_gain))
    if route == "d":
        return f"(d) Rover CIRCLE, {CIRCLE.name} (radial is its measure)", ardupilot_circle(binary, d, r, work)
    if route == "f":
        return (f"(f) Rover FOLLOW, a virtual lead at the reference point at {TARGET_HZ:g} Hz, {FOLLOW.name}",
                ardupilot_follow(binary, d, r, work))
    raise SystemExit(f"unknown route {route!r}: one of {', '.join(ROUTES)}")


def flights(args: argparse.Namespace, routes: tuple[str, ...]) -> list[str]:
    """The routes to fly, in order, each --repeat times: --routes, else those --only leaves."""
    chosen = args.routes.split(",") if args.routes else [r for r in routes
                                                         if args.only != ("ardupilot" if r == "ours" else "ours")]
    return [r for r in chosen for _ in range(args.repeat)]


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
    parser = bench_parser(__doc__, GUIDED, "Rover's parameters for (b)-(c')")
    parser.add_argument("--routes", help=f"comma-separated, of {', '.join(ROUTES)} (default: all)")
    parser.add_argument("--repeat", type=int, default=1, help="fly each route this many times")
    parser.add_argument("--course-gain", type=float, default=COURSE_GAIN, help="(c')'s course loop [1/s]")
    run_bench(parser, inner)


if __name__ == "__main__":
    from results_page import results_page

    with results_page("vs_ardupilot", "The circle: ours against ArduPilot Rover's own controllers"):
        main()
