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
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

from controller_runtime.cosim import default_log_path, run_metadata
from controller_runtime.errors import UserError
from controller_runtime.executive import Executive, Task, WallClock, request_realtime_priority
from controller_runtime.mcap_log import LogSpec, RunLog
from controller_runtime.scenario import Scenario
from hil.actuator_messages import METHODS, ActuatorSender
from hil.calibration import ActuatorCalibration
from hil.frames import NedState, ned_to_spec
from hil.mavlink_setup import ARDUPILOT_MODES, PX4_MAIN_MODES, connect, mavlink, px4_custom_mode

FRAME_MSGDEF = "uint32 msgid\nuint8 sysid\nuint8 compid\nuint8[] data\n"
FRAME_SCHEMA = "acv_msgs/msg/MavlinkFrame"


def encode_frame(msgid: int, sysid: int, compid: int, data: bytes) -> bytes:
    """CDR of FRAME_MSGDEF: msgid at 0, sysid 4, compid 5, padding to 8, then the byte sequence."""
    return struct.pack(f"<4sIBB2xI{len(data)}s", b"\x00\x01\x00\x00", msgid, sysid, compid, len(data), data)


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 signing key: 32 raw bytes, or 64 hex digits."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read signing key {path}: {exc.strerror}") from None
    text = raw.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode())
        except (ValueError, UnicodeDecodeError):
            pass
    if len(raw) == 32:
        return raw
    raise UserError(f"signing key {path} must hold 32 bytes or 64 hex digits, it holds {len(raw)} bytes")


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
        self.cal = config.calibration or scenario.calibration()
        self.out = out or default_log_path(scenario.name, "hil")
        self.controller = scenario.build_controller()
        self.controller.dt = 1.0 / config.rate
        self.reference = scenario.build_reference()
        self.pos: tuple[float, float, float, float] | None = None  # north, east, vn, ve
        self.att: tuple[float, float] | None = None  # yaw, yawspeed
        self.pos_time = self.att_time = -math.inf
        self.counts: dict[str, int] = {}
        self.target_system = 0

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
        buf = msg.get_msgbuf()
        log.frame(topic, time.time_ns(), encode_frame(msg.get_msgId(), msg.get_srcSystem(), msg.get_srcComponent(),
                                                      bytes(buf)))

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
        manual = (ARDUPILOT_MODES["MANUAL"] if self.cfg.autopilot == "ardupilot"
                  else px4_custom_mode(PX4_MAIN_MODES["MANUAL"]))
        self._require("enter MANUAL mode", mavlink.MAV_CMD_DO_SET_MODE, 1, manual)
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
        scheduler = request_realtime_priority()
        spec = LogSpec(path=self.out, start_ns=time.time_ns(), tick_period_s=1.0 / cfg.rate,
                       metadata=run_metadata(self.scenario, "wall", scheduler,
                                             {"link": cfg.url, "autopilot": cfg.autopilot, "method": cfg.method,
                                              "dry_run": str(cfg.dry_run), "calibration": repr(self.cal)}),
                       attachments=[(self.scenario.source_name or "scenario.toml", "application/toml",
                                     self.scenario.source.encode())],
                       extra_channels=[("/mavlink/rx", FRAME_SCHEMA, "cdr", FRAME_MSGDEF),
                                       ("/mavlink/tx", FRAME_SCHEMA, "cdr", FRAME_MSGDEF)])
        self.log = RunLog(spec, realtime=True)
        sender = None
        status, message, ticks, stale = "completed", "", 0, 0
        try:
            self._wait_for_vehicle()
            sender = ActuatorSender(self.conn.mav, cfg.autopilot, cfg.method, self.cal, self.target_system)
            if not cfg.dry_run:
                self._prepare()
            self.log.event(0.0, "info", f"connected to system {self.target_system}; {cfg.method} at {cfg.rate:g} Hz")
            ticks, stale, status, message = self._loop(sender)
        except KeyboardInterrupt:
            status, message = "interrupted", "interrupted by the user (Ctrl-C)"
        except UserError as exc:
            status, message = "refused", str(exc)
        finally:
            if sender is not None:
                self._shut_down(sender)
            self.log.event(ticks / cfg.rate, "warning" if status != "completed" else "info", message or "done")
            self.log.close()
            self.conn.close()
        return BridgeResult(status, message, ticks, stale, self.out, dict(self.counts))

    def _loop(self, sender: ActuatorSender) -> tuple[int, int, str, str]:
        cfg = self.cfg
        dt = 1.0 / cfg.rate
        cycles = round(cfg.duration * cfg.rate) if cfg.duration else 1 << 40
        ref = [0.0] * 6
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
                self.reference.sample(t, ref)
                thrust, delta, d = self.controller.step(t, state, ref)
                if not (math.isfinite(thrust) and math.isfinite(delta)):
                    sender.neutral()
                    result["status"], result["message"] = "refused", f"tick {k}: controller output not finite"
                    executive.stop()
                    return
                thrust = max(-self.cal.T_max, min(self.cal.T_max, thrust))  # bounded
                delta = max(-self.cal.delta_max, min(self.cal.delta_max, delta))
                sender.send(thrust, delta)
                row[1:7] = state
                row[7], row[8], row[9], row[10] = d.x_d, d.y_d, d.u_d, d.v_d
                row[11], row[12], row[13], row[14], row[15], row[16] = d.x_e, d.y_e, d.e_u, d.e_v, d.s1, d.s2
            row[0] = t
            row[17], row[18] = thrust, delta
            # lateness_us = -1 marks a tick without fresh telemetry: the controller did not run
            late_ns = executive.stats.lateness_ns[min(k, executive.stats.capacity - 1)]
            row[19] = -1.0 if state is None else late_ns * 1e-3
            row[20] = task.last_compute_ns * 1e-3
            self.log.push()

        task = Task("bridge", cycle, budget_us=dt * 1e6)
        executive = Executive(dt, [task], WallClock(), max_cycles=min(cycles, 1 << 20))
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
