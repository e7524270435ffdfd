"""`acv replay --mavlink`: a HIL log's recorded outgoing frames sent onto a link again, paced as
recorded, and the craft left as safe as a live run leaves it.

The replay follows what its own frames did to the vehicle: an ARM not yet followed by a DISARM,
RC channels overridden and not yet released. However the replay ends (the log's end, Ctrl-C,
SIGTERM, a failed link), whatever it left is undone through hil.bridge.safe_stop: the overridden
channels released (the replay knows no calibration, so releasing them to the RC input is its
neutral) and the disarm confirmed by the vehicle's HEARTBEAT, or exit 10."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.log import mavlink_frames
from controller_runtime.log.reader import LogStream, Other
from hil.bridge.safe_stop import SafeStop, StopReport
from hil.mavlink.dialect import connect, mavlink
from hil.mavlink.link import VehicleLink

VEHICLE_WAIT_S = 3.0  # the vehicle's HEARTBEAT, for the shut-down's confirmations
WATCHED = (mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE)
RC_IGNORE, RC_RELEASE = 65535, 0  # RC_CHANNELS_OVERRIDE chan1..8: leave alone, hand back to RC


def _parser():
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


@dataclass
class ReplayState:
    """What the frames sent so far did to the vehicle."""

    armed: bool = False
    channels: set[int] = field(default_factory=set)  # overridden, not released
    target: tuple[int, int] = (1, 1)
    parser: Any = field(default_factory=_parser, repr=False)  # decodes the frames it watches

    def add(self, frame: bytes) -> None:
        if mavlink_frames.frame_header(frame)[0] not in WATCHED:
            return
        for msg in self.parser.parse_buffer(frame) or []:
            if msg.get_type() == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed, self.target = msg.param1 == 1.0, (msg.target_system, msg.target_component)
            elif msg.get_type() == "RC_CHANNELS_OVERRIDE":
                for ch in range(1, 9):
                    pwm = getattr(msg, f"chan{ch}_raw")
                    if pwm == RC_RELEASE:
                        self.channels.discard(ch)
                    elif pwm != RC_IGNORE:
                        self.channels.add(ch)

    @property
    def needs_stop(self) -> bool:
        return self.armed or bool(self.channels)


class _Release:
    """SafeStop's sender for a replay: neutral and release both hand the overridden channels back."""

    def __init__(self, link: VehicleLink, state: ReplayState) -> None:
        self.link, self.state = link, state

    def neutral(self) -> None:
        self.release()

    def release(self) -> None:
        if self.state.channels:
            values = [RC_RELEASE if ch in self.state.channels else RC_IGNORE for ch in range(1, 9)]
            self.link.mav.rc_channels_override_send(*self.state.target, *values, *([0] * 10))


@dataclass
class Resent:
    frames: int
    stop: StopReport | None = None  # the shut-down, when the replay left the craft armed or overridden
    interrupted: KeyboardInterrupt | None = None  # raised again by the caller once the stop is reported


def send_recorded(stream: LogStream, url: str, speed: float = 1.0) -> Resent:
    """Send the log's /mavlink/tx frames paced as recorded, then undo what they left (module doc)."""
    if not speed > 0:
        raise UserError(f"--speed must be > 0, got {speed}")
    state, result, conn = ReplayState(), Resent(0), None
    try:
        t0_log = t0_wall = 0.0
        for item in stream:
            if not isinstance(item, Other) or item.topic != mavlink_frames.TX_TOPIC:
                continue
            if conn is None:
                conn = connect(url, source_system=255, source_component=190)
                t0_log, t0_wall = item.log_ns, time.monotonic()
            delay = t0_wall + (item.log_ns - t0_log) / 1e9 / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            frame = mavlink_frames.decode(item.data)[1]
            conn.write(frame)
            state.add(frame)
            result.frames += 1
    except KeyboardInterrupt as exc:  # SIGINT, SIGTERM, SIGHUP (stop_signals): stop safely first
        result.interrupted = exc
    finally:
        if conn is not None:
            conn.close()
        if state.needs_stop:
            result.stop = _shut_down(url, state)
    if not result.frames:
        raise UserError(f"{stream.path} holds no /mavlink/tx frames (not an acv hil log)")
    return result


def _shut_down(url: str, state: ReplayState) -> StopReport:
    link = VehicleLink(url)
    try:
        try:
            link.wait_for_vehicle(VEHICLE_WAIT_S)
        except TimeoutError:
            link.target_system, link.target_component = state.target
        report = SafeStop(link, _Release(link, state), None, 1).run(disarm=state.armed)
        report.neutral = "released to the RC input" if state.channels else "not needed"
        return report
    finally:
        link.close()
