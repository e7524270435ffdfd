"""`acv fmu build`, `acv sim` and `acv replay`."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from controller_runtime.errors import UserError


def _fmu_build(args: argparse.Namespace) -> int:
    from fmu_plant.build import FmuBuildError, build_fmu

    for version in [args.fmi] if args.fmi else [3, 2]:
        try:
            path, rebuilt = build_fmu(version, Path(args.out) if args.out else None, force=args.force)
        except FmuBuildError as exc:
            print(f"acv fmu build: {exc}", file=sys.stderr)
            return 1
        except (FileExistsError, NotADirectoryError) as exc:
            raise UserError(f"build: --out {exc.filename} is not a directory") from None
        except OSError as exc:
            raise UserError(f"build: cannot write to {exc.filename or args.out}: {exc.strerror or exc}") from None
        print(path if rebuilt else f"{path} (up to date)")
    return 0


def fxtsmc_bound(scenario_table: dict) -> float | None:
    """The bound on the velocity errors' settling of the scenario's controller
    (control.bounds.velocity_bound); None for the baselines, which have none."""
    from controller_runtime.control.bounds import velocity_bound
    from controller_runtime.control.factory import ControllerParams
    from controller_runtime.scenario import decode

    controller = scenario_table.get("controller", {})
    return velocity_bound(decode(ControllerParams, controller, "controller")) if "type" in controller else None


def _sim(args: argparse.Namespace) -> int:
    from controller_runtime.log.report import summary_lines
    from controller_runtime.runtime import run_cosim
    from controller_runtime.scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(args.scenario, args.config), args.duration, args.rate)
    result = run_cosim(scenario, Path(args.out) if args.out else None, realtime=args.realtime,
                       progress=sys.stderr.isatty())
    clock = f"wall clock, {result.scheduler}" if args.realtime else "simulated clock"
    print(f"acv sim: scenario {scenario.name} ({scenario.description}); {scenario.controller_type} at "
          f"{scenario.rate:g} Hz, {clock}")
    if result.status == "log_failed":  # the metrics are the writer's, and it stopped
        print(f"  ticks                             {result.ticks} run, the log failed")
    else:
        print("\n".join(summary_lines(result.result, fxtsmc_bound(scenario.resolved()))))
    if result.result.get("dropped"):
        print(f"  warning: {result.result['dropped']} ticks were dropped by a full log ring", file=sys.stderr)
    if args.plot and result.log_path is not None and result.status != "log_failed":
        from controller_runtime.log.plots import plot_log

        paths = plot_log(result.log_path, args.plot)
        print(f"figures: {len(paths)} PNGs in {Path(args.plot).resolve()}")
    print(f"log: {result.log_path.resolve()}")
    if result.status != "completed":
        print(f"acv sim: {result.message}", file=sys.stderr)
    return result.exit_code


def _replay(args: argparse.Namespace) -> int:
    from controller_runtime.log import replay
    from controller_runtime.log.reader import LogStream
    from controller_runtime.runtime import resimulate, verify
    from hil.traffic import MavlinkTraffic

    path = Path(args.log)
    traffic = MavlinkTraffic()
    print("\n".join(replay.summarize(LogStream(path), [traffic.add], fxtsmc_bound)))
    print("\n".join(traffic.lines()))
    status = 0
    if args.verify:
        checked, divergence = verify(LogStream(path))
        if divergence is None:
            print(f"verify: {checked} ticks reproduced bit for bit")
        else:
            print(f"verify: FAILED at {divergence}", file=sys.stderr)
            status = 1
    if args.resimulate:
        if not (args.tolerance >= 0 and math.isfinite(args.tolerance)):
            raise UserError(f"--tolerance must be a finite number >= 0, got {args.tolerance}")
        diff, n = resimulate(LogStream(path), args.tolerance)
        ok = diff <= args.tolerance
        print(f"resimulate: max position difference {diff:.3g} m over {n} ticks "
              f"({'within' if ok else 'BEYOND'} {args.tolerance:g} m)")
        status = status or (0 if ok else 1)
    if args.plot:
        from controller_runtime.log.plots import plot_log

        paths = plot_log(path, args.plot)
        print(f"figures: {len(paths)} PNGs in {Path(args.plot).resolve()}")
    if args.export:
        kind, out_dir = args.export
        if kind != "csv":
            raise UserError(f"--export supports csv, not {kind!r}")
        paths = replay.export_csv(LogStream(path), Path(out_dir))
        print("exported: " + ", ".join(str(p) for p in paths))
    if args.mavlink:
        from hil.traffic import send_recorded

        if not args.confirm_send:
            raise UserError("--mavlink sends the recorded commands to a vehicle: add --confirm-send to do it")
        n = send_recorded(LogStream(path), args.mavlink, args.speed)
        print(f"mavlink: sent {n} frames to {args.mavlink}")
    if args.foxglove:
        print(f"foxglove: serving on ws://127.0.0.1:{args.port} at {args.speed:g}x; Ctrl-C stops", flush=True)
        n = replay.serve_foxglove(path, args.speed, args.port)
        print(f"foxglove: {n} messages sent")
    return status


def add(sub) -> None:
    from controller_runtime.cli import options as opt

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

    rep = sub.add_parser("replay", help="summarize, verify, plot, export or re-stream an MCAP log")
    rep.add_argument("log", help="an MCAP log of acv sim, acv hil or acv sitl-physics")
    rep.add_argument("--verify", action="store_true", help="recompute every command from the logged states")
    rep.add_argument("--resimulate", action="store_true", help="rerun the closed loop with the FMU and compare")
    rep.add_argument("--tolerance", type=opt.number(0.0, 1e6), default=1e-9, help="--resimulate position tolerance [m]")
    rep.add_argument("--plot", metavar="DIR", help="the figures of acv sim --plot, from the log alone")
    rep.add_argument("--export", nargs=2, metavar=("FORMAT", "DIR"), help="csv DIR: ticks.csv and events.csv")
    rep.add_argument("--foxglove", action="store_true", help="serve the log over the Foxglove WebSocket protocol")
    rep.add_argument("--port", type=opt.PORT, default=8765, help="--foxglove port (default 8765)")
    rep.add_argument("--speed", type=opt.SPEED, default=1.0, help="playback speed for --foxglove and --mavlink")
    rep.add_argument("--mavlink", metavar="URL", type=opt.mavlink_url,
                     help="send a HIL log's outgoing frames onto a link again")
    rep.add_argument("--confirm-send", action="store_true", help="required with --mavlink")
    rep.set_defaults(func=_replay)
