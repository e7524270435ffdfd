"""The TCP server PX4's `simulator_mavlink` connects to (port 4560), around the core in
hil.px4.physics: each step's sensors sent, PX4's messages taken, the plant advanced and paced at
`speed` times the wall clock; and `acv px4-physics`, that server with a log of every step.

PX4 connects; we send. A PX4 that disconnects is counted and waited for again; the next one
gets a fresh plant. A send waits SEND_TIMEOUT_S at most for PX4 to read (a frozen PX4 is gone)."""

from __future__ import annotations

import select
import socket
import time
from pathlib import Path

from controller_runtime.log import sitl_outputs
from controller_runtime.runtime.plants import plant_fmu_path
from hil.mavlink.dialect import mavlink
from hil.px4.airframe import AIRFRAME
from hil.px4.physics import STEP_US, WAIT_S, Px4Physics
from hil.px4.sensors import RECEIVERS
from hil.sitl.physics_log import log_step, open_physics_log, served

PORT = 4560
SEND_TIMEOUT_S = 5.0  # PX4 has read nothing this long: it is gone


def _pace(t0: float, k: int, speed: float) -> None:
    """Sleep until step k is due at `speed` times the wall clock (0: as fast as possible)."""
    if speed > 0:
        delay = t0 + k * STEP_US * 1e-6 / speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def _send_all(conn: socket.socket, data: bytes) -> None:
    """All of `data` on a non-blocking socket, waiting SEND_TIMEOUT_S at most for PX4 to read."""
    view = memoryview(data)
    while view:
        try:
            view = view[conn.send(view):]
        except BlockingIOError:
            if not select.select([], [conn], [], SEND_TIMEOUT_S)[1]:
                raise TimeoutError(f"PX4 read nothing for {SEND_TIMEOUT_S:g} s") from None


def _serve_connection(physics: Px4Physics, conn, speed: float, stop, t_end: float | None, last) -> bool:
    """Drive one connected PX4 until it disconnects (False) or we are told to stop (True); once
    `last()` is true, PX4 is being stopped and its disconnect is the end (True)."""
    parser = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_USER1)
    parser.robust_parsing = True
    c = physics.counters
    physics.start()
    t0, k0 = time.monotonic(), physics.k
    while not stop() and (t_end is None or time.monotonic() < t_end):
        try:
            _send_all(conn, b"".join(m.pack(parser) for m in physics.sensors()))
            wait_until = time.monotonic() + WAIT_S
            while True:
                try:
                    data = conn.recv(65536)
                except BlockingIOError:
                    data = None
                if data == b"":
                    raise ConnectionResetError("PX4 closed the connection")
                for msg in (parser.parse_buffer(data) or []) if data else []:
                    physics.take(msg)
                if not physics.lagging():
                    break
                if time.monotonic() > wait_until:
                    physics.quiet = True
                    break
                c.waits += 1
                time.sleep(0.0005)
        except OSError as exc:
            if last():
                return True
            c.disconnects += 1
            c.note(f"PX4 disconnected at t = {physics.time_us / 1e6:.2f} s ({exc}); waiting for it to connect again")
            return False
        physics.step()
        _pace(t0, physics.k - k0, speed)
    return True


def serve(physics: Px4Physics, host: str = "127.0.0.1", port: int = PORT, speed: float = 1.0,
          duration: float | None = None, stop=lambda: False, ready=None, last=lambda: False):
    """Listen for PX4 on TCP and drive it until `duration` seconds pass or `stop()` is true; a
    PX4 that disconnects is waited for again, unless `last()` (it is being stopped). Returns the
    counters."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((host, port))
    server.listen(1)
    server.settimeout(0.2)
    if ready is not None:
        ready(server.getsockname())
    t_end = None if duration is None else time.monotonic() + duration
    try:
        while not stop() and (t_end is None or time.monotonic() < t_end):
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn.setblocking(False)
            try:
                if _serve_connection(physics, conn, speed, stop, t_end, last):
                    break
            finally:
                conn.close()
    finally:
        server.close()
        physics.close()
    return physics.counters


def run_px4_physics(scenario, calibration, host: str, port: int, out: Path, duration: float | None = None,
                    speed: float = 1.0, seed: int = 1, stop=lambda: False, ready=None, fmu_path: Path | None = None,
                    gnss: str = "sbas"):
    """`acv px4-physics`: serve PX4 and log every step (/acv/tick with the plant's state and the
    applied commands, /sitl/controls with PX4's raw controls); the log is finished however it ends."""
    fmu = fmu_path or plant_fmu_path(scenario)
    log = open_physics_log(scenario, calibration, fmu, out, "driven by PX4's HIL_SENSOR clock",
                           "simulator of PX4 SITL (simulator_mavlink)", sitl_outputs.CONTROLS_CHANNEL,
                           attachments=(AIRFRAME,), seed=seed, gnss=gnss)
    physics = Px4Physics(fmu, scenario, calibration, seed=seed, noise=RECEIVERS[gnss].noise)
    c, start_ns = physics.counters, log.spec.start_ns
    physics.on_step = lambda t, thrust, delta, outputs: log_step(log, t, thrust, delta, outputs, c.steps)
    physics.on_controls = lambda t, mode, controls: log.frame(sitl_outputs.CONTROLS_TOPIC, start_ns + round(t * 1e9),
                                                              sitl_outputs.encode_controls(t, mode, controls))
    status = "completed"
    try:
        status = served(lambda: serve(physics, host, port, speed=speed, duration=duration, stop=stop, ready=ready))
    finally:
        physics.close()
        counts = {k: v for k, v in vars(c).items() if k != "notes"}
        result = log.close({"status": status, **counts, "notes": "; ".join(c.notes)})
    return c, result
