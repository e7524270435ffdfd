"""`acv hil`: the controller in wall-clock time against a real autopilot (or `acv vehicle`, or
SITL) over MAVLink. State comes from LOCAL_POSITION_NED + ATTITUDE, commands go out as actuator
messages (hil.actuator_messages), every frame both ways is logged to MCAP.

Safety, for a person standing next to the craft: our HEARTBEAT at 1 Hz; nothing is sent before
the vehicle's heartbeat; mode and arming by COMMAND_LONG with their ACK checked; commands are
streamed every tick, never only on change, and bounded by the calibration; stale telemetry
(older than the timeout) makes the command neutral (no thrust, steering centred) and, if it
lasts, ends the run; on Ctrl-C, an error or the end: neutral, overrides released, disarmed
when asked. `--dry-run` computes and logs but sends nothing at all (so the link must be one on
which the vehicle streams to us unasked, e.g. a udpin port MAVProxy forwards to).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from controller_runtime.errors import DivergenceError, UserError
from controller_runtime.log.messages import STALE
from controller_runtime.log.writer import LogSpec, RunLog
from controller_runtime.runtime import ClosedLoop, Executive, Task, WallClock, default_log_path, run_metadata
from controller_runtime.runtime.realtime import control_cpu_split, realtime_settings
from controller_runtime.scenario import Scenario
from hil.actuator_messages import METHODS, ActuatorSender
from hil.calibration import ActuatorCalibration, calibration_of
from hil.frames import NedState, ned_to_spec
from hil.mavlink import ARDUPILOT_MODES, FRAME_MSGDEF, FRAME_SCHEMA, connect, encode_frame, mavlink, px4_custom_mode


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
    duration: float | None = None
    calibration: ActuatorCalibration | None = None


@dataclass
class BridgeResult:
    status: str  # completed, interrupted, telemetry_lost, refused
    message: str
    ticks: int
    stale_ticks: int
    log_path: Path
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return {"completed": 0, "interrupted": 130, "telemetry_lost": 4, "refused": 5}[self.status]


class HilBridge:
    def __init__(self, scenario: Scenario, config: BridgeConfig, out: Path | None = None) -> None:
        if config.autopilot not in METHODS:
            raise UserError(f"--autopilot must be one of {', '.join(METHODS)}, got {config.autopilot!r}")
        config.method = config.method or METHODS[config.autopilot][0]
        if config.method not in METHODS[config.autopilot]:
            raise UserError(f"--method for {config.autopilot} must be one of {', '.join(METHODS[config.autopilot])}")
        self.scenario, self.cfg = scenario, config
        self.cal = config.calibration or calibration_of(scenario)
        self.out = out or default_log_path(scenario.name, "hil")
        self.loop = ClosedLoop(scenario, bound=(self.cal.T_max, self.cal.delta_max))  # the link's range
        self.pos: tuple[float, float, float, float] | None = None  # north, east, vn, ve
        self.att: tuple[float, float] | None = None  # yaw, yawspeed
        self.pos_time = self.att_time = -math.inf
        self.counts: dict[str, int] = {}
        self.target_system = 0
        self.result: dict | None = None  # the log's acv.result once the run is over
        self.executive: Executive | None = None

    # -- link -------------------------------------------------------------------------------
    def _open(self) -> None:
        self.conn = connect(self.cfg.url, self.cfg.sysid, self.cfg.compid)
        if self.cfg.signing_key is not None:
            self.conn.setup_signing(self.cfg.signing_key, sign_outgoing=True)
        if self.cfg.dry_run:  # nothing leaves this process: every send becomes a no-op
            self.conn.mav.send = lambda *a, **k: None
        else:
            self.conn.mav.set_send_callback(self._on_send)

    def _on_send(self, msg) -> None:
        self._log_frame("/mavlink/tx", msg)

    def _log_frame(self, topic: str, msg) -> None:
        log = getattr(self, "log", None)
        if log is None:
            return
        log.frame(topic, time.time_ns(), encode_frame(msg.get_msgbuf()))

    def _heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                     mavlink.MAV_STATE_ACTIVE)

    def _receive(self) -> list:
        msgs = []
        while (msg := self.conn.recv_msg()) is not None:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.counts["bad_data"] = self.counts.get("bad_data", 0) + 1
                continue
            self._log_frame("/mavlink/rx", msg)
            if self.target_system and msg.get_srcSystem() != self.target_system:
                self.counts["other_systems"] = self.counts.get("other_systems", 0) + 1
                continue
            self.counts[kind] = self.counts.get(kind, 0) + 1
            now = time.monotonic()
            if kind == "LOCAL_POSITION_NED":
                self.pos, self.pos_time = (msg.x, msg.y, msg.vx, msg.vy), now
            elif kind == "ATTITUDE":
                self.att, self.att_time = (msg.yaw, msg.yawspeed), now
            msgs.append(msg)
        return msgs

    def _wait_for_vehicle(self) -> None:
        deadline = time.monotonic() + self.cfg.heartbeat_wait
        last_beat = -math.inf
        while time.monotonic() < deadline:
            if time.monotonic() - last_beat >= 1.0:
                self._heartbeat()
                last_beat = time.monotonic()
            for msg in self._receive():
                if msg.get_type() == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS:
                    self.target_system = msg.get_srcSystem()
                    return
            time.sleep(0.01)
        raise UserError(f"no vehicle heartbeat on {self.cfg.url} within {self.cfg.heartbeat_wait:g} s")

    def _command(self, command: int, *params: float, timeout: float = 3.0) -> int | None:
        """COMMAND_LONG and its COMMAND_ACK result (None: no answer)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.target_system, 1, command, 0, *p)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in self._receive():
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    return msg.result
            time.sleep(0.005)
        return None

    def _require(self, what: str, command: int, *params: float) -> None:
        result = self._command(command, *params)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            why = "no COMMAND_ACK" if result is None else f"COMMAND_ACK result {result}"
            raise UserError(f"the vehicle refused to {what} ({why})")

    def _prepare(self) -> None:
        interval_us = 1e6 / max(self.cfg.rate, 1.0)
        for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        if self.cfg.autopilot == "ardupilot":
            self._require("enter MANUAL mode", mavlink.MAV_CMD_DO_SET_MODE, 1, ARDUPILOT_MODES["MANUAL"])
        else:
            self._require("enter MANUAL mode", mavlink.MAV_CMD_DO_SET_MODE, 1, px4_custom_mode("MANUAL") >> 16)
        if self.cfg.arm:
            self._require("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    # -- the run ----------------------------------------------------------------------------
    def state(self) -> list[float] | None:
        now = time.monotonic()
        if self.pos is None or self.att is None:
            return None
        if now - self.pos_time > self.cfg.telemetry_timeout or now - self.att_time > self.cfg.telemetry_timeout:
            return None
        n, e, vn, ve = self.pos
        yaw, yawspeed = self.att
        return list(ned_to_spec(NedState(north=n, east=e, yaw=yaw, vn=vn, ve=ve, yawspeed=yawspeed)))

    def run(self) -> BridgeResult:
        cfg = self.cfg
        self._open()
        spec = LogSpec(path=self.out, start_ns=time.time_ns(),
                       metadata=run_metadata(self.scenario, "wall", "wall clock", link=cfg.url, autopilot=cfg.autopilot,
                                             method=cfg.method, dry_run=cfg.dry_run, calibration=self.cal.describe(),
                                             command_bound=[self.cal.T_max, self.cal.delta_max]),
                       attachments=[(self.scenario.source_name or "scenario.toml", "application/toml",
                                     self.scenario.source.encode())],
                       extra_channels=[("/mavlink/rx", FRAME_SCHEMA, "cdr", FRAME_MSGDEF),
                                       ("/mavlink/tx", FRAME_SCHEMA, "cdr", FRAME_MSGDEF)],
                       writer_cpus=control_cpu_split()[1])
        self.log = RunLog(spec, realtime=True)
        sender = None
        status, message, ticks, stale = "completed", "", 0, 0
        try:
            self._wait_for_vehicle()
            sender = ActuatorSender(self.conn.mav, cfg.autopilot, cfg.method, self.cal, self.target_system)
            if not cfg.dry_run:
                self._prepare()
            self.log.event(0.0, "info", f"connected to system {self.target_system}; {cfg.method} at {cfg.rate:g} Hz")
            with realtime_settings(True):
                ticks, stale, status, message = self._loop(sender)
        except KeyboardInterrupt:
            status, message = "interrupted", "interrupted by the user (Ctrl-C)"
        except UserError as exc:
            status, message = "refused", str(exc)
        finally:
            if sender is not None:
                self._shut_down(sender)
            self.log.event(ticks / cfg.rate, "warning" if status != "completed" else "info", message or "done")
            timing = self.executive.stats.report() if self.executive is not None else {}
            self.result = self.log.close({"status": status, "message": message, "ticks": ticks, "stale_ticks": stale,
                                          **timing})
            self.conn.close()
        return BridgeResult(status, message, ticks, stale, self.out, dict(self.counts))

    def _loop(self, sender: ActuatorSender) -> tuple[int, int, str, str]:
        cfg = self.cfg
        dt = 1.0 / cfg.rate
        cycles = round(cfg.duration * cfg.rate) if cfg.duration else 1 << 40
        row = self.log.row
        beat_every = max(1, round(cfg.rate))
        stale_since: list[float | None] = [None]
        result = {"stale": 0, "status": "completed", "message": ""}
        executive: Executive

        def cycle(k: int) -> None:
            self._receive()
            if k % beat_every == 0:
                self._heartbeat()
            t = k * dt
            state = self.state()
            if state is None:  # stale or no telemetry yet: neutral, and give up if it lasts
                sender.neutral()
                result["stale"] += 1
                now = time.monotonic()
                if stale_since[0] is None:
                    stale_since[0] = now
                    self.log.event(t, "warning", f"tick {k}: telemetry older than {cfg.telemetry_timeout:g} s: neutral")
                elif now - stale_since[0] > cfg.abort_after:
                    result["status"] = "telemetry_lost"
                    result["message"] = (f"tick {k}: no fresh telemetry for {cfg.abort_after:g} s: stopped, "
                                         "neutral, overrides released")
                    executive.stop()
                thrust = delta = 0.0
                row[:] = [0.0] * len(row)
            else:
                stale_since[0] = None
                try:
                    thrust, delta, d = self.loop.command(k, t, state)  # bounded by the calibration
                except DivergenceError as exc:
                    sender.neutral()
                    result["status"], result["message"] = "refused", f"controller output unusable: {exc}"
                    executive.stop()
                    return
                sender.send(thrust, delta)
                self.loop.fill_row(row, t, d, thrust, delta)
            row[0] = t
            row[17], row[18] = thrust, delta
            # lateness_us = -1 marks a tick without fresh telemetry: the controller did not run
            row[19] = STALE if state is None else executive.stats.last_lateness_ns * 1e-3
            row[20] = task.last_compute_ns * 1e-3
            self.log.push()

        task = Task("bridge", cycle, budget_us=dt * 1e6)
        executive = Executive(dt, [task], WallClock())
        self.executive = executive
        ran = executive.run(cycles)
        return ran, result["stale"], result["status"], result["message"]

    def _shut_down(self, sender: ActuatorSender) -> None:
        """Neutral, overrides released, disarmed when asked: whatever ended the run."""
        try:
            for _ in range(3):
                sender.neutral()
            sender.release()
            if self.cfg.disarm_on_exit and self.cfg.arm and not self.cfg.dry_run:
                self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, timeout=1.0)
        except OSError:
            pass  # the link is gone: the vehicle's own override timeout takes over
