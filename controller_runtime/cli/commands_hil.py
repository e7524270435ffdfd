"""`acv hil`, `acv vehicle` and `acv sitl-physics`: the MAVLink and SITL side (hil)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controller_runtime.cli import options as opt
from controller_runtime.errors import UserError
from controller_runtime.exit_status import ExitStatus
from controller_runtime.runtime.plants import plant_fmu_path


def _host_port(text: str, default_port: int) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host:
        host, port = text, str(default_port)
    try:
        number = int(port)
    except ValueError:
        raise UserError(f"--listen must be HOST:PORT, got {text!r}") from None
    if not 0 <= number <= 65535:
        raise UserError(f"--listen port must be 0..65535, got {number}")
    return host, number


def _vehicle(args: argparse.Namespace) -> int:
    from controller_runtime.scenario import load_scenario
    from hil.mavlink.signing import load_signing_key
    from hil.vehicle.sim import SimulatedVehicle, run_vehicle

    scenario = opt.checked_plant(load_scenario(args.scenario, args.config), "vehicle")
    try:
        vehicle = SimulatedVehicle(args.listen, scenario, plant_fmu_path(scenario), autopilot=args.autopilot,
                                   system_id=args.sysid, gcs_id=args.gcs_sysid,
                                   override_timeout=args.override_timeout, origin=(args.lat, args.lon),
                                   physics_rate=args.rate,
                                   signing_key=load_signing_key(args.signing_key) if args.signing_key else None)
    except OSError as exc:
        raise UserError(f"cannot open {args.listen}: {exc.strerror or exc}") from None
    print(f"acv vehicle: {args.autopilot} hovercraft (system {args.sysid}) on {args.listen}, scenario "
          f"{scenario.name}; Ctrl-C stops", flush=True)
    try:
        counters = run_vehicle(vehicle, args.duration)
    finally:
        vehicle.close()
    print(f"received {counters.received}, malformed {counters.malformed}, wrong system id {counters.wrong_system}, "
          f"overrides {counters.overrides}, override timeouts {counters.override_timeouts}, "
          f"failsafe disarms {counters.failsafe_disarms}")
    return ExitStatus.OK


def _serial_link(url: str, baud: int | None, autopilot: str, method: str | None, rate: float, signed: bool):
    """(the pymavlink URL, the link's budget): a serial device with a baud rate (`--baud` or
    MAVProxy's `DEVICE,BAUD`) gets rates that fit its wire (hil.mavlink.link_budget); other links none."""
    from hil.bridge.actuator_messages import METHODS
    from hil.mavlink.link_budget import plan_link

    device, _, given = url.partition(",")
    serial = url.split(":", 1)[0] not in opt.URL_SCHEMES
    if baud is not None and not serial:
        raise UserError(f"--baud is for a serial device, not {url!r}")
    if not serial:
        return url, None
    baud = baud or (int(given) if given else None)
    if baud is None:
        return url, None
    try:
        plan = plan_link(baud, rate, method or METHODS[autopilot][0], signed)
    except ValueError as exc:
        raise UserError(f"--baud {baud}: {exc}") from None
    return f"{device},{baud}", plan


def _hil(args: argparse.Namespace) -> int:
    from controller_runtime.scenario import load_scenario, with_overrides
    from hil.bridge.bridge import BridgeConfig, HilBridge
    from hil.mavlink.signing import load_signing_key

    scenario = with_overrides(load_scenario(args.scenario, args.config), None, args.rate)
    url, plan = _serial_link(args.connect, args.baud, args.autopilot, args.method, scenario.rate,
                             signed=args.signing_key is not None)
    if plan is not None:
        _say(plan.describe())
        if plan.rate_hz != scenario.rate:
            scenario = with_overrides(scenario, None, plan.rate_hz)
    config = BridgeConfig(url=url, autopilot=args.autopilot, method=args.method, rate=scenario.rate, link_plan=plan,
                          telemetry_timeout=args.telemetry_timeout, arm=not args.no_arm,
                          disarm_on_exit=not args.keep_armed, dry_run=args.dry_run, sysid=args.sysid,
                          duration=args.duration if args.duration is not None else scenario.duration,
                          ready_timeout=args.ready_timeout, min_telemetry_rate=args.min_telemetry_rate,
                          origin=args.origin, failsafe=opt.failsafe_choice(args),
                          live=None if args.foxglove is None else (opt.LIVE_HOST, args.foxglove),
                          signing_key=load_signing_key(args.signing_key) if args.signing_key else None)
    bridge = HilBridge(scenario, config, Path(args.out) if args.out else None, say=_say)
    if args.foxglove is not None:
        _say(opt.live_view_line(args.foxglove))
    _say(f"acv hil: {args.autopilot} on {args.connect}, {config.method} at {config.rate:g} Hz"
         f"{' (dry run: nothing is sent)' if args.dry_run else ''}")
    return report_bridge(bridge.run())


def _say(text: str) -> None:
    print(text, flush=True)


def report_bridge(result) -> int:
    """The summary of a HIL run (acv hil, acv sitl), and its exit status."""
    from hil.mavlink.link import DROPPED_KINDS

    r = result.result
    dropped = {k: result.counts.get(k, 0) for k in DROPPED_KINDS}
    used = sum(result.counts.values()) - sum(dropped.values())
    print(f"  ticks {result.ticks}, stale {result.stale_ticks}, missed {r.get('missed_cycles', 0)}, RMS position error "
          f"{r.get('rms_position_error_m', float('nan')):.4g} m, messages in {used}")
    print("  dropped: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in dropped.items()))
    for warning in result.warnings:
        print(f"  warning: {warning}")
    print(f"log: {result.log_path.resolve()}")
    if result.status != "completed":
        print(f"acv hil: {result.message}", file=sys.stderr)
    return result.exit_code


def add(sub) -> None:
    veh = opt.command(sub, "vehicle", "a simulated MAVLink vehicle, ArduPilot or PX4 flavour, for acv hil to fly",
                      "The plant FMU behind the messages, modes, arming and RC overrides of that autopilot: a link "
                      "to try acv hil on without an autopilot.",
                      "acv vehicle --listen udpin:127.0.0.1:14550 --autopilot ardupilot")
    veh.add_argument("--listen", type=opt.mavlink_url, default="udpin:127.0.0.1:14550",
                     help="pymavlink URL (default udpin:127.0.0.1:14550)")
    veh.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    veh.add_argument("--scenario", default="vehicle", help="scenario giving the plant, its start and T_max")
    veh.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    veh.add_argument("--sysid", type=opt.SYSID, default=1, help="the vehicle's system id (default 1)")
    veh.add_argument("--gcs-sysid", type=opt.SYSID, default=255, help="the GCS system id whose overrides count (255)")
    veh.add_argument("--override-timeout", type=opt.number(0.0, 120.0), default=3.0,
                     help="RC_OVERRIDE_TIME [s] (default 3)")
    veh.add_argument("--lat", type=opt.LATITUDE, default=47.397742,
                     help="latitude of home, where the craft starts [deg]")
    veh.add_argument("--lon", type=opt.LONGITUDE, default=8.545594,
                     help="longitude of home, where the craft starts [deg]")
    veh.add_argument("--rate", type=opt.number(0.0, 1e4), default=100.0, help="physics rate [Hz] (default 100)")
    veh.add_argument("--duration", type=opt.DURATION, help="stop after this many seconds (default: Ctrl-C)")
    veh.add_argument("--signing-key", help="MAVLink 2 signing key file: sign, and refuse unsigned frames")
    veh.set_defaults(func=_vehicle)
    _add_hil(sub, opt)


def _add_hil(sub, opt) -> None:
    hil = opt.command(sub, "hil", "fly the controller on a real craft or a SITL over MAVLink",
                      "Checks the vehicle before it arms (EKF, mode, failsafe, link budget), streams thrust and "
                      "rudder at the control rate, and on any ending (the duration, Ctrl-C, lost telemetry, a "
                      "fault) sends neutral until the vehicle shows it, then disarms; the vehicle's own failsafe "
                      "stops it if this process dies.",
                      "acv hil --connect /dev/ttyUSB0,57600 --autopilot ardupilot --scenario vehicle",
                      "acv hil --connect udpin:0.0.0.0:14550 --autopilot px4 --duration 60")
    hil.add_argument("--connect", type=opt.mavlink_url, required=True,
                     help="pymavlink URL: udpout:HOST:PORT, udpin:..., tcp:HOST:PORT")
    hil.add_argument("--autopilot", choices=("ardupilot", "px4"), required=True)
    hil.add_argument("--baud", type=opt.integer(300, 4_000_000),
                     help="a serial device's baud rate (also DEVICE,BAUD): telemetry and commands are sized to fit it")
    hil.add_argument("--method", help="ardupilot: rc_override (default) or manual_control; px4: manual_control "
                                      "(default), set_actuator or actuator_control_target")
    hil.add_argument("--scenario", default="vehicle", help="controller, reference and calibration (T_max, delta_max)")
    hil.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    hil.add_argument("--rate", type=opt.RATE, default=50.0, help="control rate [Hz] (default 50)")
    hil.add_argument("--duration", type=opt.DURATION, help="seconds to run (default: the scenario's duration)")
    hil.add_argument("--telemetry-timeout", type=opt.STALE_AFTER, default=0.5,
                     help="state older than this is stale [s]")
    hil.add_argument("--no-arm", action="store_true", help="do not arm (the vehicle must be armed already)")
    hil.add_argument("--keep-armed", action="store_true", help="do not disarm at the end")
    hil.add_argument("--dry-run", action="store_true", help="compute and log, send nothing")
    hil.add_argument("--signing-key", help="MAVLink 2 signing key file (32 bytes or 64 hex digits)")
    hil.add_argument("--sysid", type=opt.SYSID, default=255, help="our system id (the vehicle's MAV_GCS_SYSID)")
    hil.add_argument("--origin", choices=("initial", "world"), default="initial",
                     help="where LOCAL_POSITION_NED's origin lies: the scenario's initial (x, y), where the craft "
                          "started and its EKF set its origin (default), or the scenario's world origin")
    hil.add_argument("--ready-timeout", type=opt.number(0.0, 3600.0, low_inclusive=True), default=120.0,
                     help="wait this long for the vehicle to be ready (EKF, prearm) before arming [s] (default 120)")
    hil.add_argument("--min-telemetry-rate", type=opt.number(0.0, 1e4, low_inclusive=True), default=10.0,
                     help="refuse to start when position/attitude come slower than this [Hz] (default 10)")
    hil.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>-hil.mcap)")
    opt.add_failsafe(hil)
    opt.add_live_view(hil)
    hil.set_defaults(func=_hil)
