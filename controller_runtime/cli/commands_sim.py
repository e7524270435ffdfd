"""`acv fmu build`, `acv fmu inspect`, `acv sim` and `acv replay`."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from controller_runtime.cli import options as opt
from controller_runtime.errors import UserError
from controller_runtime.exit_status import ExitStatus


def _fmu_build(args: argparse.Namespace) -> int:
    from fmu_plant.build import FmuBuildError, build_fmu

    if not args.controller and (args.config or args.scenario):
        raise UserError("fmu build: --scenario and --config choose the controller of --controller; the plant FMU "
                        "takes its parameters from each scenario when it runs")
    if args.controller:
        from controller_runtime.export.controller_fmu import build_controller_fmu
        from controller_runtime.scenario import load_scenario

        scenario = load_scenario(args.scenario or "paper", args.config)
    for version in [args.fmi] if args.fmi else [3, 2]:
        try:
            out = Path(args.out) if args.out else None
            path, rebuilt = (build_controller_fmu(scenario, version, out, force=args.force) if args.controller
                             else build_fmu(version, out, force=args.force))
        except FmuBuildError as exc:
            print(f"acv fmu build: {exc}", file=sys.stderr)
            return ExitStatus.FAILED
        except (FileExistsError, NotADirectoryError) as exc:
            raise UserError(f"build: --out {exc.filename} is not a directory") from None
        except OSError as exc:
            raise UserError(f"build: cannot write to {exc.filename or args.out}: {exc.strerror or exc}") from None
        print(path if rebuilt else f"{path} (up to date)")
    return ExitStatus.OK


def _fmu_inspect(args: argparse.Namespace) -> int:
    from controller_runtime.runtime.fmu_inspect import describe_fmu

    path = Path(args.file)
    if not path.is_file():
        raise UserError(f"fmu inspect: {path}: no such file")
    print("\n".join(describe_fmu(path)))
    return ExitStatus.OK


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

    scenario = opt.checked_plant(with_overrides(load_scenario(args.scenario, args.config), args.duration, args.rate),
                                 "sim")
    if args.plot:  # before the run, not after it
        from controller_runtime.log.destinations import check_output_dir

        check_output_dir(Path(args.plot), "--plot")
    if work := scenario.startup_work():
        print(f"acv sim: {work} ...", flush=True)
    live = None
    if args.foxglove is not None:
        live = (opt.LIVE_HOST, args.foxglove)
        print(opt.live_view_line(args.foxglove), flush=True)
    result = run_cosim(scenario, Path(args.out) if args.out else None, realtime=args.realtime,
                       progress=sys.stderr.isatty(), live=live)
    loop = result.result.get("tick_loop", "")
    clock = f"wall clock, {result.scheduler}" if args.realtime else f"simulated clock, tick loop in {loop}"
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
    """Every mode reads the log as far as it goes; a damaged or truncated one ends with
    ExitStatus.DAMAGED_LOG (only UNSAFE outranks it), so a script can tell."""
    from controller_runtime.log import replay
    from controller_runtime.log.reader import LogStream
    from hil.mavlink.traffic import MavlinkTraffic

    path = Path(args.log)
    _check_destinations(args)
    traffic = MavlinkTraffic()
    stream = LogStream(path)
    print("\n".join(replay.summarize(stream, [traffic.add], fxtsmc_bound)))
    print("\n".join(traffic.lines()))
    status = _checks(args, path, damaged=not stream.intact)
    if args.plot:
        from controller_runtime.log.plots import plot_log

        paths = plot_log(path, args.plot)
        print(f"figures: {len(paths)} PNGs in {Path(args.plot).resolve()}")
    if args.export:
        paths = replay.export_csv(LogStream(path), Path(args.export[1]))
        print("exported: " + ", ".join(str(p) for p in paths))
    if args.mavlink:
        status = _resend(args, path) or status
    if args.foxglove:
        print(f"foxglove: serving on ws://127.0.0.1:{args.port} at {args.speed:g}x; Ctrl-C stops", flush=True)
        served = replay.serve_foxglove(path, args.speed, args.port)
        print(f"foxglove: {served.sent} messages sent to {served.clients} client(s); " + (
            "no client lost a message of the channels it subscribed to (each one's backlog held the whole log)"
            if served.lossless else f"a client more than {served.backlog} messages behind, or still subscribed "
            f"when the server stopped ({served.still_subscribed} client(s)), may have missed some")
            + ("" if served.stopped else "; a client that did not read kept the server from stopping: left behind"))
    if not stream.intact:
        print(f"acv replay: the log is damaged or truncated ({'; '.join(stream.damaged) or stream.error}): what "
              f"could be recovered was used", file=sys.stderr)
        status = status if status == ExitStatus.UNSAFE else ExitStatus.DAMAGED_LOG  # every mode; 10 outranks it
    return status


def _resend(args: argparse.Namespace, path: Path) -> int:
    """--mavlink: the recorded frames sent again, then what they left undone (hil.bridge.replay_send);
    10 when the disarm was not confirmed, which outranks the signal that stopped the replay."""
    from controller_runtime.log.reader import LogStream
    from hil.bridge.replay_send import send_recorded

    sent = send_recorded(LogStream(path), args.mavlink, args.speed)
    print(f"mavlink: sent {sent.frames} frames to {args.mavlink}", flush=True)
    if sent.stop is not None:
        print(f"stop: {sent.stop.describe()}", flush=True)
        if sent.stop.unsafe:
            print(f"acv replay: {sent.stop.disarm}", file=sys.stderr)
            return ExitStatus.UNSAFE
    if sent.interrupted is not None:
        raise sent.interrupted
    return ExitStatus.OK


def _checks(args: argparse.Namespace, path: Path, damaged: bool) -> int:
    """--verify and --resimulate: 0 when they pass, 1 when a command or a position differs. On a
    damaged log both check what was recovered up to the first gap; the caller's status is then 11."""
    from controller_runtime.log.reader import LogStream
    from controller_runtime.runtime import resimulate, verify

    status = ExitStatus.OK
    if args.verify:
        checked, divergence, stopped = verify(LogStream(path))
        if divergence is not None:
            print(f"verify: FAILED at {divergence}", file=sys.stderr)
            status = ExitStatus.FAILED
        elif not checked and stopped:
            print(f"verify: nothing verified: {stopped}")
        elif not checked:
            print(f"verify: {'nothing verified' if damaged else 'FAILED'}: the log holds no ticks to verify",
                  file=sys.stderr)
            status = ExitStatus.FAILED
        else:
            print(f"verify: {checked} ticks reproduced bit for bit" + (f"; {stopped}" if stopped else ""))
    if args.resimulate:
        try:
            diff, n, stopped = resimulate(LogStream(path), args.tolerance)
        except UserError:
            if not damaged:
                raise
            print("resimulate: nothing compared: the log holds no ticks (it is damaged or truncated)", file=sys.stderr)
            return ExitStatus.FAILED
        if not n and stopped:
            print(f"resimulate: nothing compared: {stopped}")
            return status
        ok = diff <= args.tolerance
        print(f"resimulate: max position difference {diff:.3g} m over {n} ticks "
              f"({'within' if ok else 'BEYOND'} {args.tolerance:g} m)" + (f"; {stopped}" if stopped else ""))
        status = status or (ExitStatus.OK if ok else ExitStatus.FAILED)
    return status


def _check_destinations(args: argparse.Namespace) -> None:
    """Every option that writes or sends is checked before the log is read (UserError)."""
    from controller_runtime.log.destinations import check_output_dir

    if args.resimulate and not (args.tolerance >= 0 and math.isfinite(args.tolerance)):
        raise UserError(f"--tolerance must be a finite number >= 0, got {args.tolerance}")
    if args.export:
        if args.export[0] != "csv":
            raise UserError(f"--export supports csv, not {args.export[0]!r}")
        check_output_dir(Path(args.export[1]), "--export")
    if args.plot:
        check_output_dir(Path(args.plot), "--plot")
    if args.mavlink and not args.confirm_send:
        raise UserError("--mavlink sends the recorded commands to a vehicle: add --confirm-send to do it")


def add(sub) -> None:
    fmu = opt.command(sub, "fmu", "build the hovercraft plant FMU, or inspect any FMU",
                      "The plant of eq. (3) as a native FMU (FMI 2 and 3, co-simulation and model exchange), "
                      "and what a plant FMU of your own offers to a scenario's [fmu] table.",
                      "acv fmu build --out build/fmu", "acv fmu inspect MyCraft.fmu")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True)
    build = opt.command(fmu_sub, "build", "compile and pack the plant FMU, or a scenario's controller as an FMU",
                        "Writes HovercraftPlant-fmi3.fmu and HovercraftPlant-fmi2.fmu (this platform's binary, the "
                        "sources inside); unchanged sources are not rebuilt. With --controller, the scenario's "
                        "sliding-mode controller as a co-simulation FMU for other FMI tools: the plant's state in, "
                        "thrust and rudder out, every gain a parameter.", "acv fmu build --fmi 3 --out build/fmu",
                        "acv fmu build --controller --scenario paper --fmi 2")
    build.add_argument("--controller", action="store_true",
                       help="build the scenario's controller (AcvController-SCENARIO-fmiN.fmu) instead of the plant")
    build.add_argument("--scenario", help="built-in scenario whose controller --controller builds (default paper)")
    build.add_argument("--config", help="scenario TOML file whose controller --controller builds")
    build.add_argument("--fmi", type=int, choices=(2, 3), help="FMI version (default: both)")
    build.add_argument("--out", help="output directory (default: build/fmu of the checkout)")
    build.add_argument("--force", action="store_true", help="rebuild even when the sources have not changed")
    build.set_defaults(func=_fmu_build)
    inspect = opt.command(fmu_sub, "inspect", "what an FMU offers, for a scenario's [fmu] table",
                          "Lists its FMI version, interfaces, inputs, outputs and parameters, and which of them "
                          "the runtime would drive as the plant's state, commands and disturbances.",
                          "acv fmu inspect MyCraft.fmu")
    inspect.add_argument("file", help="an FMU (.fmu)")
    inspect.set_defaults(func=_fmu_inspect)

    sim = opt.command(sub, "sim", "simulate the controller against the plant FMU and log the run",
                      "Runs a scenario (built-in, or a TOML file) on the simulated clock, or paced by the wall clock "
                      "with --realtime; prints the tracking metrics and writes an MCAP log that Foxglove opens.",
                      "acv sim --scenario paper --plot logs/paper", "acv sim --config my_craft.toml --realtime "
                      "--foxglove")
    sim.add_argument("--scenario", default="paper", help="built-in scenario (paper, vehicle, ...)")
    sim.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    sim.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    sim.add_argument("--rate", type=float, help="override the controller rate [Hz]")
    sim.add_argument("--realtime", action="store_true", help="pace the loop on the wall clock")
    sim.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>.mcap)")
    sim.add_argument("--plot", metavar="DIR", help="write the paper's figures 3-7, the path and the commands")
    opt.add_live_view(sim)
    sim.set_defaults(func=_sim)

    rep = opt.command(sub, "replay", "summarize, check, plot, export or re-stream a run's log",
                      "Reads any acv log (a killed run's too): its scenario, metrics and channels; --verify "
                      "recomputes every command, --resimulate reruns the closed loop, --foxglove serves it to "
                      "Foxglove, --mavlink sends a HIL run's frames again.",
                      "acv replay logs/run.mcap --verify", "acv replay logs/run.mcap --foxglove")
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
