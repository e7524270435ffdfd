"""The hovercraft FMU as external physics for ArduPilot SITL's JSON backend (`--model JSON`).

SITL sends its servo outputs as little-endian binary frames to UDP 9002: `<HHI16H` (magic
18458) or `<HHI32H` (magic 29569): magic, frame rate [Hz], frame count, PWM [us]. Each new frame
advances the plant by its frame period and is answered, to the sender, with one JSON object on
its own line: timestamp, IMU gyro and specific force (body FRD), NED position and velocity, and
attitude, converted from the paper's frames by hil.craft.frames.

Lockstep: a repeated frame count is a resend, answered again without advancing; a change of
frame rate (SITL ramps it up while it boots) is followed from that frame on. A jump of more than
a second of frames is no frame SITL sends: it is refused, so a forged count cannot make the plant
integrate for hours. A lower count is one of two things. SITL counts its frames from 0 when it
starts (SIM_JSON.cpp; ArduPilot's example backends reset their vehicle on any lower count): a
count back within its first second, either far behind the last one or after a silence, is a
restart and resets the plant. Anything else lower (frame 398 after 399: a resend overtaken on
the way, or a forged frame) is late: dropped and counted, the plant flies on.

One peer drives the plant: the first address that sent a valid frame. Datagrams from any other
address are dropped and counted, unless the peer has been silent for PEER_SILENCE_S and the
newcomer starts a fresh count, as a restarted SITL does from its new port.

SITL's parser (libraries/SITL/SIM_JSON.cpp) is hand-written, not a JSON parser: after
`"gyro":` it expects `[` at once, so the reply is written without blanks
(separators=(",", ":")), and every number is finite (the plant refuses to go non-finite).
"""

from __future__ import annotations

import socket
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

from controller_runtime.log import sitl_outputs
from controller_runtime.runtime import PlantFMU
from controller_runtime.runtime.plants import open_plant, plant_fmu_path
from controller_runtime.scenario import Scenario
from hil.craft.calibration import ActuatorCalibration
from hil.craft.frames import imu_frd, yaw_from_heading
from hil.sitl.physics_log import log_step, open_physics_log, served

MAGIC_16, MAGIC_32 = 18458, 29569
FORMATS = {MAGIC_16: struct.Struct("<HHI16H"), MAGIC_32: struct.Struct("<HHI32H")}
LATE_WINDOW = 50  # frames: a lower count this close behind the last one is late, not a restart...
RESTART_SILENCE_S = 0.5  # ...unless SITL was silent this long before it (a restart takes longer)
PEER_SILENCE_S = 2.0  # SITL resends an unanswered frame every second: a peer silent this long is gone


class PacketError(ValueError):
    """A datagram that is not a SITL servo frame; the message says why."""


@dataclass(frozen=True)
class ServoFrame:
    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]


def parse_servo_packet(data: bytes) -> ServoFrame:
    if len(data) < 2:
        raise PacketError(f"short packet: {len(data)} bytes")
    (magic,) = struct.unpack_from("<H", data)
    fmt = FORMATS.get(magic)
    if fmt is None:
        raise PacketError(f"bad magic {magic} (expected {MAGIC_16} or {MAGIC_32})")
    if len(data) != fmt.size:
        kind = "short" if len(data) < fmt.size else "oversized"
        raise PacketError(f"{kind} packet: {len(data)} bytes for magic {magic} (expected {fmt.size})")
    _, rate, count, *pwm = fmt.unpack(data)
    if rate == 0:
        raise PacketError("frame rate 0")
    return ServoFrame(rate, count, tuple(pwm))


def encode_servo_cdr(frame: ServoFrame) -> bytes:
    """The frame as the log's /sitl/servo keeps it (controller_runtime.log.sitl_outputs)."""
    return sitl_outputs.encode_servo(frame.frame_rate, frame.frame_count, frame.pwm)


def _fresh(frame: ServoFrame) -> bool:
    """Whether a frame count lies within a newly started SITL's first second of frames."""
    return frame.frame_count < max(frame.frame_rate, 1)


@dataclass
class Counters:
    frames: int = 0
    replies: int = 0
    resends: int = 0
    restarts: int = 0
    rate_changes: int = 0
    lost_frames: int = 0
    late_frames: int = 0  # a lower count that is no restart: dropped
    other_peers: int = 0  # datagrams from an address other than the peer's: dropped
    peer_changes: int = 0
    refused: dict[str, int] = field(default_factory=dict)
    log_error: str = ""  # the log writer failed (disk full, ...): serving stopped

    def refuse(self, reason: str) -> None:
        key = reason.split(":")[0].split(" (")[0]
        self.refused[key] = self.refused.get(key, 0) + 1


class SitlPhysics:
    """Transport-free core: `handle(datagram)` returns the reply line, or None for a refused one."""

    def __init__(self, fmu_path: Path, scenario: Scenario, calibration: ActuatorCalibration) -> None:
        self.fmu_path = fmu_path
        self.scenario = scenario
        self.calibration = calibration
        self.counters = Counters()
        self.plant: PlantFMU | None = None
        self.on_step = None  # callback(frame, t, thrust, delta, outputs) after each advance
        self._reset()

    def _reset(self) -> None:
        if self.plant is not None:
            self.plant.close()
        self.plant = open_plant(self.scenario, self.fmu_path, instance_name="sitl")
        self.last_count: int | None = None
        self.rate: int | None = None
        self.t_rate0 = 0.0  # time at which the current frame rate began
        self.k = 0  # frames since then: t = t_rate0 + k / rate, never accumulated
        self.time = 0.0
        self.thrust = self.delta = 0.0
        self.last_reply: bytes | None = None
        self.last_frame_time = -1e18  # monotonic time of the last frame taken

    def close(self) -> None:
        if self.plant is not None:
            self.plant.close()
            self.plant = None

    def handle(self, data: bytes) -> bytes | None:
        try:
            frame = parse_servo_packet(data)
        except PacketError as exc:
            self.counters.refuse(str(exc))
            return None
        c = self.counters
        if self.last_count is not None:
            if frame.frame_count == self.last_count and self.last_reply is not None:
                c.frames += 1
                c.resends += 1
                return self._reply_again()
            if frame.frame_count < self.last_count:
                if not self._restart(frame):
                    c.late_frames += 1
                    return None
                c.restarts += 1
                self._reset()
            elif frame.frame_count - self.last_count > max(frame.frame_rate, 1):
                c.refuse(f"frame count jump: {frame.frame_count - self.last_count} frames after frame "
                         f"{self.last_count}")
                return None
        c.frames += 1
        if self.rate is not None and frame.frame_rate != self.rate:
            c.rate_changes += 1
            self.t_rate0, self.k = self.time, 0
        self.rate = frame.frame_rate
        steps = 0 if self.last_count is None else frame.frame_count - self.last_count
        if steps > 1:
            c.lost_frames += steps - 1
        self._apply(frame)
        if steps:  # the first frame after a (re)start only sets the commands: the reply is t = 0
            self.k += steps
            self.time = self.t_rate0 + self.k / self.rate
            self.plant.advance_to(self.time)
        self.last_count = frame.frame_count
        self.last_frame_time = time.monotonic()
        out = self.plant.read_outputs()
        if self.on_step is not None:
            self.on_step(frame, self.time, self.thrust, self.delta, out)
        self.last_reply = self._reply(out)
        c.replies += 1
        return self.last_reply

    def _restart(self, frame: ServoFrame) -> bool:
        """A lower frame count: SITL started again (True), or a late frame (False)."""
        fresh = _fresh(frame)
        far_behind = self.last_count - frame.frame_count > LATE_WINDOW
        silent = time.monotonic() - self.last_frame_time > RESTART_SILENCE_S
        return fresh and (far_behind or silent)

    def fresh_start(self, data: bytes) -> bool:
        """Whether a datagram is a valid frame of a SITL that has just started."""
        try:
            frame = parse_servo_packet(data)
        except PacketError:
            return False
        return _fresh(frame)

    def _reply_again(self) -> bytes:
        self.counters.replies += 1
        return self.last_reply

    def _apply(self, frame: ServoFrame) -> None:
        """The frame's servo outputs as (T, delta); an output that is off (PWM 0, as while SITL
        boots) or outside its calibrated range is neutral (hil.craft.calibration)."""
        cal = self.calibration
        steer = frame.pwm[cal.steering.channel - 1]
        throttle = frame.pwm[cal.throttle.channel - 1]
        self.thrust, self.delta = cal.pwm_to_command(steer, throttle)
        self.plant.set_inputs(self.thrust, self.delta)

    def _reply(self, out) -> bytes:
        """One JSON line as SIM_JSON.cpp parses it: no blanks, finite numbers (repr of a finite
        float is a valid JSON number)."""
        x, y, theta, u, v, r, x_dot, y_dot, u_dot, v_dot, _ = out  # the plant's own world velocities
        (g0, g1, g2), (a0, a1, a2) = imu_frd(u, v, r, u_dot, v_dot)
        return (f'\n{{"timestamp":{self.time!r},"imu":{{"gyro":[{g0!r},{g1!r},{g2!r}],'
                f'"accel_body":[{a0!r},{a1!r},{a2!r}]}},"position":[{y!r},{x!r},0.0],'
                f'"velocity":[{y_dot!r},{x_dot!r},0.0],"attitude":[0.0,0.0,{yaw_from_heading(theta)!r}]}}\n').encode()


def serve(physics: SitlPhysics, host: str, port: int, duration: float | None = None,
          stop=lambda: False, ready=None) -> Counters:
    """Answer SITL on UDP until `duration` seconds pass or `stop()` is true."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, port))
    sock.settimeout(0.2)
    if ready is not None:
        ready(sock.getsockname())
    t_end = None if duration is None else time.monotonic() + duration
    peer, c = None, physics.counters
    try:
        while not stop() and (t_end is None or time.monotonic() < t_end):
            try:
                data, addr = sock.recvfrom(65536)
            except TimeoutError:
                continue
            if peer is not None and addr != peer:
                gone = time.monotonic() - physics.last_frame_time > PEER_SILENCE_S
                if not (gone and physics.fresh_start(data)):
                    c.other_peers += 1
                    continue
                c.peer_changes += 1
            reply = physics.handle(data)
            if reply is not None:
                peer = addr
                sock.sendto(reply, addr)
    finally:
        sock.close()
    return physics.counters


def run_sitl_physics(scenario: Scenario, calibration: ActuatorCalibration, host: str, port: int,
                     out: Path, duration: float | None = None, stop=lambda: False, ready=None,
                     fmu_path: Path | None = None) -> Counters:
    """`acv sitl-physics`: serve SITL and log every frame (/acv/tick with the plant's state and
    the applied commands, /sitl/servo with the raw PWM); the log is finished however it ends."""
    fmu = fmu_path or plant_fmu_path(scenario)
    log = open_physics_log(scenario, calibration, fmu, out, "driven by SITL frames",
                           "physics backend of ArduPilot SITL (JSON)", sitl_outputs.SERVO_CHANNEL)
    physics = SitlPhysics(fmu, scenario, calibration)
    start_ns = log.spec.start_ns

    def on_step(frame: ServoFrame, t: float, thrust: float, delta: float, outputs) -> None:
        log_step(log, t, thrust, delta, outputs, physics.counters.frames)
        log.frame(sitl_outputs.SERVO_TOPIC, start_ns + round(t * 1e9), encode_servo_cdr(frame))

    physics.on_step = on_step
    status = "completed"
    try:
        status = served(lambda: serve(physics, host, port, duration=duration, stop=stop, ready=ready))
    finally:
        physics.close()
        c = physics.counters
        result = log.close({"status": status, "frames": c.frames, "replies": c.replies, "resends": c.resends,
                            "restarts": c.restarts, "late_frames": c.late_frames, "other_peers": c.other_peers,
                            "peer_changes": c.peer_changes, "refused": c.refused})
        c.log_error = result.get("error", "")
    return c
