"""The ``acv`` command: ``acv fmu build``, ``acv sim``, and the commands later work adds."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from controller_runtime.errors import UserError


def _fmu_build(args: argparse.Namespace) -> int:
    from fmu_plant.build import FmuBuildError, build_fmu

    versions = [args.fmi] if args.fmi else [3, 2]
    for version in versions:
        try:
            path, rebuilt = build_fmu(version, Path(args.out) if args.out else None, force=args.force)
        except FmuBuildError as exc:
            print(f"acv fmu build: {exc}", file=sys.stderr)
            return 1
        print(path if rebuilt else f"{path} (up to date)")
    return 0


def _sim(args: argparse.Namespace) -> int:
    from controller_runtime.bounds import theorem3_bound
    from controller_runtime.cosim import run_cosim
    from controller_runtime.log_reader import read_run
    from controller_runtime.metrics import run_metrics
    from controller_runtime.report import summary_lines
    from controller_runtime.scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(args.scenario, args.config), args.duration, args.rate)
    result = run_cosim(scenario, Path(args.out) if args.out else None, realtime=args.realtime,
                       progress=sys.stderr.isatty())
    record = read_run(result.log_path)
    metrics = run_metrics(record.ticks)
    controller = scenario.build_controller()
    bound = theorem3_bound(controller.params) if controller.name == "fxtsmc" else None
    sim_time = result.ticks / scenario.rate
    run = {"overruns": sum(t["overruns"] for t in result.tasks.values()),
           "missed_cycles": result.cycles.get("missed_cycles", 0),
           "lateness_max_us": result.cycles.get("lateness_max_us", 0.0),
           "compute_mean_us": result.tasks["controller"]["compute_mean_us"], "wall_s": result.wall_s,
           "real_time_factor": sim_time / result.wall_s if result.wall_s > 0 else math.inf}
    print(f"acv sim: scenario {scenario.name} ({scenario.description}); {controller.name} at {scenario.rate:g} Hz, "
          f"{'wall clock, ' + result.scheduler if args.realtime else 'simulated clock'}")
    print("\n".join(summary_lines(metrics, bound, run)))
    if result.log.get("error"):
        print(f"acv sim: warning: {result.log['error']}", file=sys.stderr)
    if result.log.get("dropped"):
        print(f"  warning: {result.log['dropped']} ticks were dropped by a full log ring", file=sys.stderr)
    if args.plot:
        from controller_runtime.plots import plot_run

        paths = plot_run(record.ticks, args.plot, title=scenario.name)
        print(f"figures: {len(paths)} PNGs in {Path(args.plot).resolve()}")
    print(f"log: {result.log_path.resolve()}")
    if result.status != "completed":
        print(f"acv sim: {result.message}", file=sys.stderr)
    return result.exit_code


def _host_port(text: str, default_port: int) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host:
        host, port = text, str(default_port)
    try:
        return host, int(port)
    except ValueError:
        raise UserError(f"--listen must be HOST:PORT, got {text!r}") from None


def _sitl_physics(args: argparse.Namespace) -> int:
    import time

    from controller_runtime.cosim import default_log_path, run_metadata
    from controller_runtime.mcap_log import LogSpec, RunLog
    from controller_runtime.scenario import load_scenario
    from fmu_plant.build import ensure_fmu
    from hil.calibration import ActuatorCalibration
    from hil.sitl_physics import SERVO_MSGDEF, SitlPhysics, encode_servo_cdr, serve

    scenario = load_scenario(args.scenario, args.config)
    host, port = _host_port(args.listen, 9002)
    base = scenario.calibration()
    calibration = ActuatorCalibration(
        T_max=base.T_max, delta_max=base.delta_max, thrust_exponent=base.thrust_exponent,
        steering=dataclasses.replace(base.steering, channel=args.steering_channel or base.steering.channel),
        throttle=dataclasses.replace(base.throttle, channel=args.throttle_channel or base.throttle.channel))
    fmu = ensure_fmu(scenario.fmu.fmi)
    out = Path(args.out) if args.out else default_log_path(scenario.name, "sitl")
    spec = LogSpec(path=out, start_ns=time.time_ns(), tick_period_s=1 / 50,
                   metadata=run_metadata(scenario, "sitl", "driven by SITL frames",
                                         {"calibration": repr(calibration)}),
                   attachments=[(scenario.source_name, "application/toml", scenario.source.encode())],
                   extra_channels=[("/sitl/servo", "acv_msgs/msg/SitlServo", "cdr", SERVO_MSGDEF)])
    log = RunLog(spec, realtime=True)
    physics = SitlPhysics(fmu, scenario, calibration)

    def on_step(frame, t, thrust, delta, outputs) -> None:
        row = log.row
        row[:] = [0.0] * len(row)
        row[0] = t
        row[1:7] = outputs[0:6]
        row[17], row[18] = thrust, delta
        log.push()
        log.frame("/sitl/servo", spec.start_ns + round(t * 1e9), encode_servo_cdr(frame))

    physics.on_step = on_step
    print(f"acv sitl-physics: listening on {host}:{port} for ArduPilot SITL (--model JSON), "
          f"steering channel {calibration.steering.channel}, throttle channel {calibration.throttle.channel}; "
          "Ctrl-C stops")
    try:
        counters = serve(physics, host, port, duration=args.duration)
    except KeyboardInterrupt:
        counters = physics.counters
    except OSError as exc:
        raise UserError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    finally:
        physics.close()
        log.close()
    print(f"frames {counters.frames}, replies {counters.replies}, resends {counters.resends}, restarts "
          f"{counters.restarts}, rate changes {counters.rate_changes}, lost {counters.lost_frames}, "
          f"refused {counters.refused or 0}")
    print(f"log: {out.resolve()}")
    return 0


def _vehicle(args: argparse.Namespace) -> int:
    from controller_runtime.scenario import load_scenario
    from fmu_plant.build import ensure_fmu
    from hil.bridge import load_signing_key
    from hil.vehicle_sim import SimulatedVehicle, run_vehicle

    scenario = load_scenario(args.scenario, args.config)
    try:
        vehicle = SimulatedVehicle(args.listen, scenario, ensure_fmu(scenario.fmu.fmi), autopilot=args.autopilot,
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
          f"overrides {counters.overrides}, override timeouts {counters.override_timeouts}")
    return 0


def _hil(args: argparse.Namespace) -> int:
    from controller_runtime.log_reader import read_run
    from controller_runtime.metrics import run_metrics
    from controller_runtime.scenario import load_scenario, with_overrides
    from hil.bridge import BridgeConfig, HilBridge, load_signing_key

    scenario = with_overrides(load_scenario(args.scenario, args.config), None, args.rate)
    config = BridgeConfig(url=args.connect, autopilot=args.autopilot, method=args.method, rate=scenario.rate,
                          telemetry_timeout=args.telemetry_timeout, arm=not args.no_arm,
                          disarm_on_exit=not args.keep_armed, dry_run=args.dry_run, sysid=args.sysid,
                          duration=args.duration if args.duration is not None else scenario.duration,
                          signing_key=load_signing_key(args.signing_key) if args.signing_key else None)
    bridge = HilBridge(scenario, config, Path(args.out) if args.out else None)
    print(f"acv hil: {args.autopilot} on {args.connect}, {config.method} at {config.rate:g} Hz"
          f"{' (dry run: nothing is sent)' if args.dry_run else ''}", flush=True)
    result = bridge.run()
    record = read_run(result.log_path)
    m = run_metrics(record.ticks)
    print(f"  ticks {result.ticks}, stale {result.stale_ticks}, RMS position error "
          f"{m.get('rms_position_error_m', math.nan):.4g} m, messages in {sum(result.counts.values())}")
    print(f"log: {result.log_path.resolve()}")
    if result.status != "completed":
        print(f"acv hil: {result.message}", file=sys.stderr)
    return result.exit_code


def _replay(args: argparse.Namespace) -> int:
    import tempfile

    from controller_runtime import replay
    from controller_runtime.log_reader import read_run

    record = read_run(args.log)
    print("\n".join(replay.summary(record)))
    status = 0
    if args.verify:
        checked, divergence = replay.verify(record)
        if divergence is None:
            print(f"verify: {checked} ticks reproduced bit for bit")
        else:
            print(f"verify: FAILED at {divergence}", file=sys.stderr)
            status = 1
    if args.resimulate:
        with tempfile.TemporaryDirectory() as tmp:
            diff, n = replay.resimulate(record, Path(tmp) / "resim.mcap", args.tolerance)
        ok = diff <= args.tolerance
        print(f"resimulate: max position difference {diff:.3g} m over {n} ticks "
              f"({'within' if ok else 'BEYOND'} {args.tolerance:g} m)")
        status = status or (0 if ok else 1)
    if args.plot:
        from controller_runtime.plots import plot_run

        paths = plot_run(record.ticks, args.plot, title=record.scenario().get("name", ""))
        print(f"figures: {len(paths)} PNGs in {Path(args.plot).resolve()}")
    if args.export:
        kind, out_dir = args.export
        if kind != "csv":
            raise UserError(f"--export supports csv, not {kind!r}")
        paths = replay.export_csv(record, Path(out_dir))
        print("exported: " + ", ".join(str(p) for p in paths))
    if args.mavlink:
        if not args.confirm_send:
            raise UserError("--mavlink sends the recorded commands to a vehicle: add --confirm-send to do it")
        n = replay.send_mavlink(record, args.mavlink, args.speed)
        print(f"mavlink: sent {n} frames to {args.mavlink}")
    if args.foxglove:
        print(f"foxglove: serving on ws://127.0.0.1:{args.port} at {args.speed:g}x; Ctrl-C stops", flush=True)
        n = replay.serve_foxglove(record, args.speed, args.port)
        print(f"foxglove: {n} messages sent")
    return status


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="acv", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    fmu = sub.add_parser("fmu", help="the hovercraft plant FMU")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True)
    build = fmu_sub.add_parser("build", help="compile and pack the FMU from its C sources")
    build.add_argument("--fmi", type=int, choices=(2, 3), help="FMI version (default: both)")
    build.add_argument("--out", help="output directory (default: build/fmu of the checkout)")
    build.add_argument("--force", action="store_true", help="rebuild even when the sources have not changed")
    build.set_defaults(func=_fmu_build)

    sim = sub.add_parser("sim", help="co-simulate the controller with the plant FMU and log the run to MCAP")
    sim.add_argument("--scenario", default="paper", help="built-in scenario (paper, vehicle, ...)")
    sim.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    sim.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    sim.add_argument("--rate", type=float, help="override the controller rate [Hz]")
    sim.add_argument("--realtime", action="store_true", help="pace the loop on the wall clock")
    sim.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>.mcap)")
    sim.add_argument("--plot", metavar="DIR", help="write the paper's figures 3-7, the path and the commands")
    sim.set_defaults(func=_sim)

    sitl = sub.add_parser("sitl-physics", help="answer ArduPilot SITL's JSON physics backend with the plant FMU")
    sitl.add_argument("--listen", default="127.0.0.1:9002", help="UDP HOST:PORT (default 127.0.0.1:9002)")
    sitl.add_argument("--scenario", default="vehicle", help="scenario giving the plant, its start and T_max")
    sitl.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    sitl.add_argument("--steering-channel", type=int, help="servo channel of the steering (default: scenario, 1)")
    sitl.add_argument("--throttle-channel", type=int, help="servo channel of the throttle (default: scenario, 3)")
    sitl.add_argument("--duration", type=float, help="stop after this many seconds (default: Ctrl-C)")
    sitl.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>-sitl.mcap)")
    sitl.set_defaults(func=_sitl_physics)

    veh = sub.add_parser("vehicle", help="a MAVLink vehicle backed by the plant FMU (ArduPilot or PX4 flavour)")
    veh.add_argument("--listen", default="udpin:127.0.0.1:14550", help="pymavlink URL (default udpin:127.0.0.1:14550)")
    veh.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    veh.add_argument("--scenario", default="vehicle", help="scenario giving the plant, its start and T_max")
    veh.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    veh.add_argument("--sysid", type=int, default=1, help="the vehicle's system id (default 1)")
    veh.add_argument("--gcs-sysid", type=int, default=255, help="the GCS system id whose overrides count (255)")
    veh.add_argument("--override-timeout", type=float, default=3.0, help="RC_OVERRIDE_TIME [s] (default 3)")
    veh.add_argument("--lat", type=float, default=47.397742, help="latitude of the local origin [deg]")
    veh.add_argument("--lon", type=float, default=8.545594, help="longitude of the local origin [deg]")
    veh.add_argument("--rate", type=float, default=100.0, help="physics rate [Hz] (default 100)")
    veh.add_argument("--duration", type=float, help="stop after this many seconds (default: Ctrl-C)")
    veh.add_argument("--signing-key", help="MAVLink 2 signing key file: sign, and refuse unsigned frames")
    veh.set_defaults(func=_vehicle)

    hil = sub.add_parser("hil", help="fly the controller on a vehicle or SITL over MAVLink")
    hil.add_argument("--connect", required=True, help="pymavlink URL: udpout:HOST:PORT, udpin:..., tcp:HOST:PORT")
    hil.add_argument("--autopilot", choices=("ardupilot", "px4"), required=True)
    hil.add_argument("--method", help="ardupilot: rc_override (default) or manual_control; px4: manual_control "
                                      "(default), set_actuator or actuator_control_target")
    hil.add_argument("--scenario", default="vehicle", help="controller, reference and calibration (T_max, delta_max)")
    hil.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    hil.add_argument("--rate", type=float, default=50.0, help="control rate [Hz] (default 50)")
    hil.add_argument("--duration", type=float, help="seconds to run (default: the scenario's duration)")
    hil.add_argument("--telemetry-timeout", type=float, default=0.5, help="state older than this is stale [s]")
    hil.add_argument("--no-arm", action="store_true", help="do not arm (the vehicle must be armed already)")
    hil.add_argument("--keep-armed", action="store_true", help="do not disarm at the end")
    hil.add_argument("--dry-run", action="store_true", help="compute and log, send nothing")
    hil.add_argument("--signing-key", help="MAVLink 2 signing key file (32 bytes or 64 hex digits)")
    hil.add_argument("--sysid", type=int, default=255, help="our system id (ArduPilot honours SYSID_MYGCS)")
    hil.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>-hil.mcap)")
    hil.set_defaults(func=_hil)

    rep = sub.add_parser("replay", help="summarize, verify, plot, export or re-stream an MCAP log")
    rep.add_argument("log", help="an MCAP log of acv sim, acv hil or acv sitl-physics")
    rep.add_argument("--verify", action="store_true", help="recompute every command from the logged states")
    rep.add_argument("--resimulate", action="store_true", help="rerun the closed loop with the FMU and compare")
    rep.add_argument("--tolerance", type=float, default=1e-9, help="--resimulate position tolerance [m]")
    rep.add_argument("--plot", metavar="DIR", help="the figures of acv sim --plot, from the log alone")
    rep.add_argument("--export", nargs=2, metavar=("FORMAT", "DIR"), help="csv DIR: ticks.csv and events.csv")
    rep.add_argument("--foxglove", action="store_true", help="serve the log over the Foxglove WebSocket protocol")
    rep.add_argument("--port", type=int, default=8765, help="--foxglove port (default 8765)")
    rep.add_argument("--speed", type=float, default=1.0, help="playback speed for --foxglove and --mavlink")
    rep.add_argument("--mavlink", metavar="URL", help="send a HIL log's outgoing frames onto a link again")
    rep.add_argument("--confirm-send", action="store_true", help="required with --mavlink")
    rep.set_defaults(func=_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except UserError as exc:
        print(f"acv {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"acv {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
