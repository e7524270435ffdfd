"""`acv hil`: the controller in wall-clock time against a real autopilot (or SITL, or `acv
vehicle`) over MAVLink. State comes from LOCAL_POSITION_NED + ATTITUDE, commands go out as
actuator messages (hil.bridge.actuator_messages), every frame both ways is logged to MCAP.

Safety, for a person standing next to the craft: our HEARTBEAT at 1 Hz; nothing but it is sent
before the vehicle's heartbeat; telemetry rates, parameters and readiness checked, MANUAL and
arming confirmed by ACK and HEARTBEAT (hil.bridge.preflight); commands streamed every tick, bounded by
the calibration; stale or implausible telemetry makes the command neutral and, if it lasts,
ends the run; a vehicle that leaves MANUAL, disarms or reports a failsafe ends the run with its
own status; whatever ends the run (the end, Ctrl-C, an error, a bug): neutral, overrides
released, disarmed unless --keep-armed. `--dry-run` computes and logs but sends nothing at all.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.exit_status import RUN_STATUS, ExitStatus
from controller_runtime.log import mavlink_frames
from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.log.writer import LogSpec, LogWriteError, RunLog
from controller_runtime.runtime import ClosedLoop, Executive, default_log_path, reference_path, run_metadata
from controller_runtime.runtime.planner import planner_for
from controller_runtime.runtime.plants import plant_fmu_path
from controller_runtime.runtime.realtime import control_cpu_split, realtime_settings
from controller_runtime.runtime.stop_signals import stop_of
from controller_runtime.runtime.virtual_craft_process import closed_loop_or_craft
from controller_runtime.scenario import Scenario
from hil.bridge.actuator_messages import METHODS, ActuatorSender
from hil.bridge.loop import BridgeLoop, RunEnded
from hil.bridge.preflight import Preflight, Refused
from hil.bridge.safe_stop import SafeStop, StopReport
from hil.craft.calibration import ActuatorCalibration, calibration_of
from hil.craft.frames import NedState, ned_to_spec
from hil.mavlink.dialect import ARDUPILOT_MODES, mavlink, px4_custom_mode
from hil.mavlink.link import VehicleLink
from hil.mavlink.link_budget import LinkPlan

EXIT_CODES = {s: code for s, code in RUN_STATUS.items() if s != "diverged"}  # what acv hil ends with
STALE_WARNING_FRACTION = 0.05


@dataclass
class BridgeConfig:
    url: str
    autopilot: str = "ardupilot"
    method: str | None = None  # default: rc_override (ArduPilot), manual_control (PX4)
    rate: float = 50.0
    telemetry_timeout: float = 0.5  # s: older state is stale
    abort_after: float = 5.0  # s of stale telemetry before the run ends
    arm: bool = True
    disarm_on_exit: bool = True
    dry_run: bool = False
    sysid: int = 255
    compid: int = 190
    signing_key: bytes | None = None
    heartbeat_wait: float = 15.0
    duration: float = 60.0
    ready_timeout: float = 120.0
    min_telemetry_rate: float = 10.0
    origin: str = "initial"  # where LOCAL_POSITION_NED's origin is: the scenario's initial (x, y), or "world"
    calibration: ActuatorCalibration | None = None
    live: tuple[str, int] | None = None  # (host, port): the log served live over Foxglove's protocol
    link_plan: LinkPlan | None = None  # a serial link's budget (hil.mavlink.link_budget): rates that fit the wire
    failsafe: str = "require"  # the autopilot's stop for a silent bridge (hil.mavlink.failsafe): require, set or off

    def check(self) -> None:
        if self.autopilot not in METHODS:
            raise UserError(f"--autopilot must be one of {', '.join(METHODS)}, got {self.autopilot!r}")
        self.method = self.method or METHODS[self.autopilot][0]
        if self.method not in METHODS[self.autopilot]:
            raise UserError(f"--method for {self.autopilot} must be one of {', '.join(METHODS[self.autopilot])}")
        for name, value, low, high in (("--duration", self.duration, 0.0, 1e6), ("--rate", self.rate, 0.0, 1e4),
                                       ("--telemetry-timeout", self.telemetry_timeout, 0.0, 60.0),
                                       ("--ready-timeout", self.ready_timeout, -1e-9, 3600.0),
                                       ("--min-telemetry-rate", self.min_telemetry_rate, -1e-9, 1e4)):
            if not (isinstance(value, int | float) and math.isfinite(value) and low < value <= high):
                raise UserError(f"{name} must be a number in ({max(low, 0):g}, {high:g}], got {value}")
        if self.failsafe not in ("require", "set", "off"):
            raise UserError(f"failsafe must be require, set or off, got {self.failsafe!r}")
        if self.origin not in ("initial", "world"):
            raise UserError(f"--origin must be initial or world, got {self.origin!r}")
        if not 1 <= self.sysid <= 255:
            raise UserError(f"--sysid must be 1..255, got {self.sysid}")


@dataclass
class BridgeResult:
    status: str
    message: str
    ticks: int
    stale_ticks: int
    log_path: Path
    counts: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    result: dict[str, Any] = field(default_factory=dict)  # the log's acv.result

    @property
    def exit_code(self) -> ExitStatus:
        return EXIT_CODES[self.status]


class HilBridge:
    def __init__(self, scenario: Scenario, config: BridgeConfig, out: Path | None = None, say=print) -> None:
        config.check()
        self.scenario, self.cfg, self.say = scenario, config, say
        self.cal = config.calibration or calibration_of(scenario)
        self.out = Path(out) if out else default_log_path(scenario.name, "hil")
        self.planner = planner_for(scenario, scenario.initial)  # the NMPC's solves: runtime.planner
        try:  # a virtual craft that no run left on disk is computed beside the checks (runtime.virtual_craft_process)
            self.loop, self.craft = closed_loop_or_craft(scenario, bound=(self.cal.T_max, self.cal.delta_max))
        except BaseException:
            if self.planner is not None:
                self.planner.close()
            raise
        if self.craft is not None or self.planner is not None:  # seconds of work, done beside the checks
            say(f"controller: {scenario.startup_work()}, in a process of its own beside the checks ...")
        if self.loop is not None and self.planner is not None:  # no NMPC has a virtual craft
            self.loop.controller.planner = self.planner
        # An autopilot's EKF puts its local origin where the craft was when it first had a position:
        # the craft starts at the scenario's initial (x, y), so that is where LOCAL_POSITION_NED's origin lies.
        self.origin = scenario.initial[:2] if config.origin == "initial" else (0.0, 0.0)
        self.manual_mode = ARDUPILOT_MODES["MANUAL"] if config.autopilot == "ardupilot" else px4_custom_mode("MANUAL")
        self.log: RunLog | None = None
        self.link: VehicleLink | None = None
        self.executive: Executive | None = None
        self.warnings: list[str] = []
        self.armed_by_us = False
        self.stop_report: StopReport | None = None
        self.stale = 0
        self.zero_row = [0.0] * len(TICK_FIELDS)

    def _await_loop(self) -> None:
        """The closed loop, once the virtual craft computed beside the checks is on disk (the link
        kept alive meanwhile: our heartbeat, PX4's neutral stream)."""
        if self.loop is not None:
            return
        took, waited = self.craft.wait(self.link.pump)
        self.loop = ClosedLoop(self.scenario, bound=(self.cal.T_max, self.cal.delta_max))
        self.say(f"controller: the virtual craft is ready after {took:.2f} s ({waited:.2f} s of them after the checks)")

    # -- what the link hands us ----------------------------------------------------------------
    def _frame(self, topic: str, data: bytes) -> None:
        if self.log is not None:
            self.log.frame(topic, time.time_ns(), mavlink_frames.encode(data))

    def _text(self, severity: int, text: str) -> None:
        """Every STATUSTEXT goes to /acv/log (and PreArm reasons and warnings to the user)."""
        level = "error" if severity <= mavlink.MAV_SEVERITY_ERROR else (
            "warning" if severity <= mavlink.MAV_SEVERITY_WARNING else "info")
        if self.log is not None:
            self.log.event(self._t(), level, f"vehicle: {text}")
        if level != "info" or text.startswith(("PreArm", "Arm")):
            self.say(f"  vehicle says: {text}")

    def _t(self) -> float | None:
        """Tick time once the loop runs; None (now, on the wall clock) before."""
        ex = self.executive
        return ex.cycle / self.cfg.rate if ex is not None else None

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        self.say(f"warning: {message}")
        if self.log is not None:
            self.log.event(self._t(), "warning", message)

    # -- the run -----------------------------------------------------------------------------
    def _spec(self) -> LogSpec:

        cfg = self.cfg
        fmu = plant_fmu_path(self.scenario)  # the plant a resimulation of this run uses
        return LogSpec(path=self.out, start_ns=time.time_ns(),
                       metadata=run_metadata(self.scenario, "wall", "wall clock", link=cfg.url, autopilot=cfg.autopilot,
                                             method=cfg.method, dry_run=cfg.dry_run, calibration=self.cal.describe(),
                                             command_bound=[self.cal.T_max, self.cal.delta_max]),
                       attachments=[(self.scenario.source_name or "scenario.toml", "application/toml",
                                     self.scenario.source.encode()), (fmu.name, "application/zip", fmu.read_bytes())],
                       extra_channels=mavlink_frames.CHANNELS,
                       reference_path=reference_path(self.scenario, cfg.duration), writer_cpus=control_cpu_split()[1],
                       live=cfg.live)

    def run(self, log: RunLog | None = None, after_ready=None) -> BridgeResult:
        """Fly the run. `log`: an open log to write into (its owner closes it with
        `self.control_result`); `after_ready(link)`: called once the vehicle is ready, before arming."""
        cfg = self.cfg
        self.owns_log = log is None
        self.log = log or RunLog(self._spec(), realtime=True)
        self.after_ready = after_ready
        status, message, ticks, sender = "completed", "", 0, None
        try:
            try:
                self.link = VehicleLink(cfg.url, cfg.sysid, cfg.compid, cfg.signing_key, cfg.dry_run,
                                        on_frame=self._frame, on_text=self._text)
            except OSError as exc:
                raise UserError(f"cannot open {cfg.url}: {exc.strerror or exc}") from None
            limits = self.scenario.divergence
            self.link.max_position, self.link.max_speed, self.link.max_yaw_rate = (
                limits.max_position, limits.max_speed, limits.max_yaw_rate)
            try:
                self.link.wait_for_vehicle(cfg.heartbeat_wait)
            except TimeoutError as exc:
                raise UserError(str(exc)) from None
            sender = ActuatorSender(self.link.mav, cfg.autopilot, cfg.method, self.cal, self.link.target_system,
                                    self.link.target_component)
            if self.planner is not None:  # its first plan out before the checks, never between arming and loop
                self.planner.wait_ready()
            if not cfg.dry_run:
                self._prepare(sender)
            self._await_loop()  # a dry run's: its checks are the vehicle's heartbeat alone
            self.log.event(None, "info", f"connected to system {self.link.target_system}; {cfg.method} at "
                                        f"{cfg.rate:g} Hz")
            with realtime_settings(True):
                ticks = self._loop(sender)
        except RunEnded as exc:
            status, message = exc.status, str(exc)
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP (runtime.stop_signals)
            stop = stop_of(exc)
            status, message = stop.status, stop.description
        except Refused as exc:
            status, message = "refused", str(exc)
        except LogWriteError as exc:
            status, message = "log_failed", str(exc)
        except UserError as exc:
            status, message = "refused", str(exc)
        except Exception as exc:  # a bug must still leave the craft safe: shut down, then report it
            status, message = "failed", f"{type(exc).__name__}: {exc}"
        finally:
            ticks = self.executive.stats.cycles if self.executive is not None else ticks
            self._shut_down(sender)
            if self.planner is not None:
                self.planner.close()
            if self.craft is not None:
                self.craft.close()
            if self.stop_report is not None and self.stop_report.unsafe:  # outranks whatever ended the run
                status, message = "unsafe", f"{self.stop_report.describe()}; the run ended: {message or status}"
            result = self._finish(status, message, ticks)
        return BridgeResult(status, message, ticks, self.stale, self.out, dict(self.link.tel.counts) if self.link
                            else {}, self.warnings, result)

    def _prepare(self, sender: ActuatorSender) -> None:
        cfg, link = self.cfg, self.link
        if cfg.autopilot == "px4":  # PX4 arms in Manual only while MANUAL_CONTROL is arriving
            last = [0.0]

            def neutral_stream() -> None:
                if time.monotonic() - last[0] >= 0.05:
                    sender.neutral()
                    last[0] = time.monotonic()

            link.keep_alive = neutral_stream
        if cfg.autopilot == "ardupilot":  # ArduPilot answers a command once: no second ACK to wait for
            link.ack_settle = 0.0
        pre = Preflight(link, cfg.autopilot, self.say)
        for warning in pre.check_parameters(cfg.sysid, self.cal.steering.channel, self.cal.throttle.channel,
                                            cfg.rate, cfg.method in ("rc_override", "manual_control"),
                                            cfg.telemetry_timeout):
            self.warn(warning)
        if cfg.link_plan is not None:
            off = pre.quiet_other_streams()
            self.say(f"link: switched off on this link: {', '.join(off) or 'nothing'}")
        pre.request_telemetry(cfg.rate, cfg.link_plan.servo_hz if cfg.link_plan is not None else 0.0)
        if cfg.failsafe == "off":
            self.warn("--no-autopilot-failsafe: the autopilot's own stop is not checked, so if acv hil dies "
                      "without a chance to stop, the craft keeps its last command")
        else:
            stop = pre.check_failsafe(configure=cfg.failsafe == "set")
            self.say(f"failsafe: {stop}")
            self.log.event(None, "info", f"failsafe: {stop}")
        if cfg.autopilot == "px4":  # what PX4's SERVO_OUTPUT_RAW shows for no thrust, read while the link is up
            self.px4_neutral = pre.px4_neutral_pwm(self.cal.throttle.channel)
        pre.wait_ready(cfg.ready_timeout, cfg.telemetry_timeout)
        if self.after_ready is not None:
            self.after_ready(link)
        pre.check_telemetry(cfg.min_telemetry_rate)
        self._await_loop()  # before MANUAL and arming: nothing waits between arming and the loop
        pre.enter_manual()
        if cfg.arm:
            self.armed_by_us = True  # from here on, the shut-down disarms whatever happens
            pre.arm()
        link.keep_alive = lambda: None

    def state(self) -> list[float] | None:
        """The vehicle's state in the paper's frames, or None when stale or implausible."""
        t, now = self.link.tel, time.monotonic()
        if t.position is None or t.attitude is None:
            return None
        if now - t.position_time > self.cfg.telemetry_timeout or now - t.attitude_time > self.cfg.telemetry_timeout:
            return None
        n, e, vn, ve = t.position  # plausible: the link dropped anything beyond the divergence limits
        yaw, yawspeed = t.attitude
        return list(ned_to_spec(NedState(north=n, east=e, yaw=yaw, vn=vn, ve=ve, yawspeed=yawspeed), self.origin))

    def watch(self) -> None:
        """End the run if the vehicle left MANUAL, disarmed itself or reports a failsafe."""
        t = self.link.tel
        if self.cfg.dry_run or time.monotonic() - t.heartbeat_time > 2.0:
            return
        if t.system_status in (mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY):
            raise RunEnded("failsafe", f"the vehicle reports a failsafe (system status {t.system_status})")
        if self.armed_by_us and not t.armed:
            raise RunEnded("disarmed", "the vehicle disarmed during the run")
        if t.custom_mode is not None and t.custom_mode != self.manual_mode:
            raise RunEnded("mode_changed", f"the vehicle left MANUAL (custom mode now {t.custom_mode})")

    def _loop(self, sender: ActuatorSender) -> int:

        loop = BridgeLoop(self, sender)
        self.executive = loop.executive
        return loop.run()

    def _shut_down(self, sender: ActuatorSender | None) -> None:
        """Neutral, overrides released, disarmed when asked, each confirmed by the vehicle where
        it can be (hil.bridge.safe_stop): whatever ended the run."""
        if sender is None or self.link is None or self.cfg.dry_run:
            return
        neutral = ((self.cal.throttle.to_pwm(self.cal.thrust_to_norm(0.0)),) if self.cfg.autopilot == "ardupilot"
                   else getattr(self, "px4_neutral", None))
        disarm = self.armed_by_us and self.cfg.disarm_on_exit
        self.stop_report = SafeStop(self.link, sender, neutral, self.cal.throttle.channel).run(disarm)
        self.say(f"stop: {self.stop_report.describe()}")
        if self.log is not None:
            self.log.event(self._t(), "error" if self.stop_report.unsafe else "info",
                           f"stop: {self.stop_report.describe()}")

    def _finish(self, status: str, message: str, ticks: int) -> dict:
        if ticks and self.stale / ticks > STALE_WARNING_FRACTION:
            self.warn(f"{self.stale} of {ticks} ticks ({100 * self.stale / ticks:.1f} %) had no fresh telemetry")
        timing = self.executive.stats.report() if self.executive is not None else {}
        stop = self.stop_report.describe() if self.stop_report is not None else "nothing sent"
        self.control_result = {"status": status, "message": message, "ticks": ticks, "stale_ticks": self.stale,
                               "stop": stop,
                               "warnings": self.warnings, **timing,
                               "counts": dict(self.link.tel.counts) if self.link is not None else {}}
        if self.executive is not None:
            self.control_result["overruns"] = {t.name: t.overruns for t in self.executive.tasks}
        if self.loop is not None:  # the NMPC's solves and plans
            self.control_result.update(self.loop.controller.report())
        result = self.control_result
        if self.log is not None:
            self.log.event(self._t(), "warning" if status != "completed" else "info", message or "done")
            if self.owns_log:
                result = self.log.close(self.control_result)
        if self.link is not None:
            self.link.close()
        return result
