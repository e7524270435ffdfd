"""`acv sitl`, `acv sitl-physics` and `acv px4-physics`: the autopilots' SITL on our plant (hil)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controller_runtime.cli import options as opt
from controller_runtime.cli.commands_hil import _host_port, _say, report_bridge
from controller_runtime.errors import UserError
from controller_runtime.exit_status import ExitStatus

# hil.px4.sensors.RECEIVERS' names, here without importing hil for a command that is not PX4's
GNSS_RECEIVERS = ("sbas", "rtk")
GNSS_HELP = ("sbas, a hobby-grade receiver (0.1 m white noise, 0.2 m wandering bias); rtk, one with an RTK fix "
             "(1 cm and 1 cm)")


def default_sitl_scenario(autopilot: str, gnss: str | None = None) -> str:
    """The built-in scenario `acv sitl` flies without --scenario or --config."""
    if autopilot != "px4":
        return "vehicle_sitl"
    return "vehicle_px4_rtk" if gnss == "rtk" else "vehicle_px4"


def _physics_inputs(args: argparse.Namespace, default_port: int, kind: str):
    """What `acv sitl-physics` and `acv px4-physics` both take: (scenario, host, port,
    calibration with the channels asked for, log path)."""
    from controller_runtime.runtime import default_log_path
    from controller_runtime.scenario import load_scenario
    from hil.craft.calibration import calibration_of

    scenario = opt.checked_plant(load_scenario(args.scenario, args.config), f"{kind}-physics")
    host, port = _host_port(args.listen, default_port)
    calibration = calibration_of(scenario, args.steering_channel, args.throttle_channel)
    return scenario, host, port, calibration, Path(args.out) if args.out else default_log_path(scenario.name, kind)


def _cannot_listen(host: str, port: int, exc: OSError) -> UserError:
    return UserError(f"cannot listen on {host}:{port}: {exc.strerror or exc}")


def _sitl_physics(args: argparse.Namespace) -> int:
    from hil.ardupilot.json_physics import run_sitl_physics

    scenario, host, port, calibration, out = _physics_inputs(args, 9002, "sitl")
    print(f"acv sitl-physics: listening on {host}:{port} for ArduPilot SITL (--model JSON), steering channel "
          f"{calibration.steering.channel}, throttle channel {calibration.throttle.channel}; Ctrl-C stops",
          flush=True)
    try:
        c = run_sitl_physics(scenario, calibration, host, port, out, duration=args.duration)
    except OSError as exc:
        raise _cannot_listen(host, port, exc) from None
    refused = ", ".join(f"{k} {v}" for k, v in c.refused.items()) or "0"
    print(f"frames {c.frames}, replies {c.replies}, resends {c.resends}, restarts {c.restarts}, rate changes "
          f"{c.rate_changes}, lost {c.lost_frames}, late {c.late_frames}, refused {refused}")
    if c.other_peers:
        print(f"  warning: {c.other_peers} datagrams from addresses other than the SITL that drove the plant were "
              "dropped: another process is sending to this port")
    print(f"log: {out.resolve()}")
    if c.log_error:
        print(f"acv sitl-physics: {c.log_error}; stopped serving SITL, what reached the disk is kept", file=sys.stderr)
        return ExitStatus.LOG_FAILED
    return ExitStatus.OK


def _px4_physics(args: argparse.Namespace) -> int:
    from hil.px4.simulator import run_px4_physics

    scenario, host, port, calibration, out = _physics_inputs(args, 4560, "px4")
    print(f"acv px4-physics: listening on TCP {host}:{port} for PX4 SITL (simulator_mavlink), rudder on output "
          f"{calibration.steering.channel}, fan on output {calibration.throttle.channel}; Ctrl-C stops", flush=True)
    try:
        c, result = run_px4_physics(scenario, calibration, host, port, out, duration=args.duration, speed=args.speed,
                                    seed=args.seed, gnss=args.gnss)
    except OSError as exc:
        raise _cannot_listen(host, port, exc) from None
    print(f"steps {c.steps} ({c.steps * 0.004:.1f} s), controls {c.controls}, invalid {c.invalid_controls}, disarmed "
          f"{c.disarmed_controls}, stalls {c.stalls}, other systems {c.other_systems}, connections {c.connections}, "
          f"disconnects {c.disconnects}")
    for note in c.notes:
        print(f"  {note}")
    print(f"log: {out.resolve()}")
    if result.get("error"):
        print(f"acv px4-physics: {result['error']}; stopped serving PX4, what reached the disk is kept",
              file=sys.stderr)
        return ExitStatus.LOG_FAILED
    return ExitStatus.OK


def _with_link_delay(args: argparse.Namespace, emulate) -> dict:
    """An emulated link's delay added to what the vehicle controller predicts over (the delay predictor): the
    telemetry is that much older, each command that much later, as a user measures on a link."""
    from controller_runtime.control.delay_compensation import MAX_DELAY_S
    from controller_runtime.scenario import load_scenario

    if emulate is None or not emulate.delay_s:
        return {}
    ctrl = load_scenario(args.scenario, args.config).config.controller
    if not hasattr(ctrl, "state_age"):
        return {}
    d, age = emulate.delay_s, ctrl.state_age
    longest = max(ctrl.command_delay, age.position, age.heading, age.velocity, age.yaw_rate) + d
    if longest > MAX_DELAY_S:
        raise UserError(f"--emulate-link {emulate.text!r}: a delay of {d:g} s makes the oldest state the vehicle "
                        f"controller predicts over {longest:g} s old, beyond the {MAX_DELAY_S:g} s it takes "
                        f"(controller.command_delay and state_age are each at most {MAX_DELAY_S:g} s)")
    return {"controller.command_delay": ctrl.command_delay + d, "controller.state_age.position": age.position + d,
            "controller.state_age.heading": age.heading + d, "controller.state_age.velocity": age.velocity + d,
            "controller.state_age.yaw_rate": age.yaw_rate + d}


def _sitl_scenario(args: argparse.Namespace, emulate):
    from controller_runtime.scenario import load_scenario, with_overrides

    if args.scenario is None and args.config is None:
        args.scenario = default_sitl_scenario(args.autopilot, args.gnss)
    return with_overrides(load_scenario(args.scenario, args.config, _with_link_delay(args, emulate)), None, args.rate)


def _sitl_refusals(args: argparse.Namespace) -> None:
    """What `acv sitl --autopilot px4` does not take, refused before anything starts."""
    if args.autopilot != "px4":
        given = next((name for name, value in (("--px4", args.px4), ("--seed", args.seed), ("--gnss", args.gnss))
                      if value is not None), None)
        if given:
            raise UserError(f"{given} is for --autopilot px4 (ArduPilot's binary is given by --ardupilot, and its "
                            "SITL simulates its own sensors)")
        return
    for given, name in ((args.ardupilot, "--ardupilot"), (args.emulate_link, "--emulate-link"),
                        (args.param_file, "--param-file"), (args.method == "rc_override", "--method rc_override")):
        if given:
            raise UserError(f"{name} is for --autopilot ardupilot; PX4 takes MANUAL_CONTROL over its UDP link, and "
                            "its parameters from hil/px4/22100_acv_hovercraft")


def _sitl(args: argparse.Namespace) -> int:
    from hil.ardupilot.sitl import ArduPilotSitl, default_ardupilot
    from hil.bridge.bridge import BridgeConfig
    from hil.bridge.preflight import Refused
    from hil.px4.sitl import Px4Sitl, default_px4
    from hil.sitl import flight, netns
    from hil.sitl.link_emulator import Impairment

    _sitl_refusals(args)
    emulate = Impairment.parse(args.emulate_link) if args.emulate_link else None
    scenario = _sitl_scenario(args, emulate)
    method = "manual_control" if args.autopilot == "px4" else (args.method or "rc_override")
    config = BridgeConfig(url="tcp:127.0.0.1:5760", autopilot=args.autopilot, method=method, rate=scenario.rate,
                          duration=args.duration if args.duration is not None else scenario.duration,
                          ready_timeout=args.ready_timeout, telemetry_timeout=args.telemetry_timeout,
                          failsafe="set")  # the SITL is ours: its failsafe for a silent bridge is set
    config.check()  # every option is refused here, before a namespace or SITL is made
    autopilot = (Px4Sitl(default_px4(args.px4), 1 if args.seed is None else args.seed, args.gnss or "sbas")
                 if args.autopilot == "px4" else
                 ArduPilotSitl(default_ardupilot(args.ardupilot), args.speedup, tuple(map(Path, args.param_file))))
    autopilot.check()  # and again inside the namespace, where it runs

    def fly(live):
        config.live = live
        return flight.fly(autopilot, scenario, config, Path(args.out) if args.out else None, say=_say, emulate=emulate)

    try:
        result = netns.run_namespaced(sys.argv[1:] if args.argv is None else args.argv, fly, args.foxglove,
                                      on_live=lambda port: _say(opt.live_view_line(port)))
    except Refused as exc:
        print(f"acv sitl: {exc}", file=sys.stderr)
        return ExitStatus.REFUSED
    return result if isinstance(result, int) else report_bridge(result)


def add(sub) -> None:
    sitl_cmd = opt.command(sub, "sitl", "fly the controller through ArduPilot or PX4 SITL, in one command",
                           "Starts the autopilot's SITL with the plant FMU as its physics, waits until it is ready, "
                           "flies the scenario through acv hil's bridge and stops everything it started; the log "
                           "holds the plant's true state beside what the autopilot reported.",
                           "acv sitl --duration 60 --foxglove", "acv sitl --autopilot px4 --scenario vehicle_px4")
    sitl_cmd.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot",
                          help="ardupilot (default): Rover SITL on the JSON backend; px4: PX4 SITL on "
                               "simulator_mavlink")
    sitl_cmd.add_argument("--px4", help="PX4 SITL folder, bin/px4 and etc/ (default: $ACV_PX4, ../shared/px4-sitl)")
    sitl_cmd.add_argument("--seed", type=opt.integer(0, 2**31 - 1),
                          help="px4: the simulated sensors' noise seed (default 1; logged as sensor_seed): flights "
                               "with other seeds are other draws of the GNSS's and the IMU's noise")
    sitl_cmd.add_argument("--gnss", choices=tuple(GNSS_RECEIVERS),
                          help=f"px4: the simulated GNSS receiver (default sbas; logged as gnss): {GNSS_HELP}; "
                               "with rtk EKF2_GPS_P_NOISE and EKF2_GPS_V_NOISE are set to 0.2 and the scenario "
                               "is vehicle_px4_rtk")
    sitl_cmd.add_argument("--ardupilot", help="ArduPilot Rover SITL binary (default: $ACV_ARDUPILOT, "
                                              "../shared/ardupilot-sitl/ardurover)")
    sitl_cmd.add_argument("--scenario",
                          help="scenario (plant, controller, reference, calibration; default vehicle_sitl, or "
                               "vehicle_px4 with --autopilot px4: the vehicle scenario with that SITL's link delays "
                               "predicted over; vehicle_px4_rtk with --gnss rtk)")
    sitl_cmd.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    sitl_cmd.add_argument("--duration", type=opt.DURATION, help="seconds to fly (default: the scenario's duration)")
    sitl_cmd.add_argument("--rate", type=opt.RATE, default=50.0, help="control rate [Hz] (default 50)")
    sitl_cmd.add_argument("--speedup", type=opt.number(0.0, 100.0), default=10.0,
                          help="ArduPilot SITL's speedup while it boots (default 10); the run itself is at 1 (PX4 "
                               "boots at 1)")
    sitl_cmd.add_argument("--method", choices=("rc_override", "manual_control"),
                          help="ardupilot: rc_override (default) or manual_control; px4: manual_control")
    opt.add_live_view(sitl_cmd)
    sitl_cmd.add_argument("--emulate-link", metavar="'delay 40ms 10ms loss 3%'",
                          help="SITL and the bridge through a degraded link, in netem's words (delay D [J], loss P%%, "
                               "reorder P%%, rate Rbit); its delay is added to what the controller predicts over")
    sitl_cmd.add_argument("--param-file", action="append", default=[], help="more ArduPilot parameter files")
    sitl_cmd.add_argument("--ready-timeout", type=opt.TIMEOUT, default=120.0, help="wait for EKF and prearm [s]")
    sitl_cmd.add_argument("--telemetry-timeout", type=opt.STALE_AFTER, default=0.5,
                          help="state older than this is stale [s]")
    sitl_cmd.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>-hil.mcap)")
    sitl_cmd.set_defaults(func=_sitl, argv=None)

    sitl = opt.command(sub, "sitl-physics", "serve the plant FMU to ArduPilot SITL's JSON physics backend",
                       "Answers each servo frame of ardurover --model JSON with the plant's state, IMU and "
                       "position; for running SITL and acv hil yourself.",
                       "acv sitl-physics --listen 127.0.0.1:9002 --scenario vehicle")
    sitl.add_argument("--listen", default="127.0.0.1:9002", help="UDP HOST:PORT (default 127.0.0.1:9002)")
    sitl.add_argument("--scenario", default="vehicle", help="scenario giving the plant, its start and T_max")
    sitl.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    sitl.add_argument("--steering-channel", type=opt.CHANNEL,
                      help="servo channel of the steering (default: scenario, 1)")
    sitl.add_argument("--throttle-channel", type=opt.CHANNEL,
                      help="servo channel of the throttle (default: scenario, 3)")
    sitl.add_argument("--duration", type=opt.DURATION, help="stop after this many seconds (default: Ctrl-C)")
    sitl.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>-sitl.mcap)")
    sitl.set_defaults(func=_sitl_physics)

    px4 = opt.command(sub, "px4-physics", "serve the plant FMU to PX4 SITL as its simulator",
                      "PX4's simulator_mavlink connects over TCP: its actuator controls drive the plant, which "
                      "answers with HIL sensors and GPS; for running PX4 SITL and acv hil yourself.",
                      "acv px4-physics --listen 127.0.0.1:4560 --scenario vehicle")
    px4.add_argument("--listen", default="127.0.0.1:4560", help="TCP HOST:PORT PX4 connects to (default "
                                                                "127.0.0.1:4560)")
    px4.add_argument("--scenario", default="vehicle", help="scenario giving the plant, its start and T_max")
    px4.add_argument("--config", help="scenario TOML file (instead of --scenario)")
    px4.add_argument("--steering-channel", type=opt.CHANNEL, help="PX4 output of the rudder (default: the scenario's)")
    px4.add_argument("--throttle-channel", type=opt.CHANNEL, help="PX4 output of the fan (default: the scenario's)")
    px4.add_argument("--speed", type=opt.number(0.0, 100.0, low_inclusive=True), default=1.0,
                     help="times the wall clock (default 1; 0: as fast as PX4 answers)")
    px4.add_argument("--seed", type=opt.integer(0, 2**31 - 1), default=1, help="the sensors' noise seed (default 1)")
    px4.add_argument("--gnss", choices=tuple(GNSS_RECEIVERS), default="sbas",
                     help=f"the simulated GNSS receiver (default sbas): {GNSS_HELP}; for rtk set PX4's "
                          "EKF2_GPS_P_NOISE and EKF2_GPS_V_NOISE to 0.2")
    px4.add_argument("--duration", type=opt.DURATION, help="stop after this many seconds (default: Ctrl-C)")
    px4.add_argument("--out", help="MCAP log file (default logs/<time>-<scenario>-px4.mcap)")
    px4.set_defaults(func=_px4_physics)
