"""ArduPilot Rover SITL as `acv sitl` flies it (hil.sitl.flight): what sim_vehicle.py does for its
users, for our plant. The physics answers SITL's JSON backend on UDP 9002 (hil.ardupilot.json_physics);
SITL runs in a scratch directory with ArduPilot's default Rover parameters and hovercraft.parm,
boots at a higher speedup until the vehicle is ready and returns to 1 before the run. It stops on
SIGTERM while its physics still answers (SIGKILL if it lingers); its console output is saved
beside the log, and /sitl/servo holds every servo frame it sent."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import ClassVar

from controller_runtime.errors import UserError
from controller_runtime.log import sitl_outputs, sitl_plant
from hil.ardupilot.json_physics import SitlPhysics, encode_servo_cdr, serve
from hil.bridge.preflight import Refused
from hil.sitl.flight import Autopilot, PhysicsFlags
from hil.sitl.parent_death import dying_with_parent

PHYSICS_PORT = 9002
MAVLINK_PORT = 5760
HOVERCRAFT_PARM = Path(__file__).resolve().parent / "hovercraft.parm"
SITL_STOP_S = 10.0
PORT_WAIT_S = 30.0


def default_ardupilot(explicit: str | None = None) -> Path:
    """ArduPilot's Rover SITL binary: --ardupilot, $ACV_ARDUPILOT, or ../shared/ardupilot-sitl/ardurover."""
    if explicit:
        return Path(explicit)
    checkout = Path(__file__).resolve().parents[2]
    for candidate in (os.environ.get("ACV_ARDUPILOT"), "../shared/ardupilot-sitl/ardurover",
                      checkout.parent / "shared" / "ardupilot-sitl" / "ardurover"):
        if candidate and Path(candidate).is_file():
            return Path(candidate).resolve()
    raise UserError("give --ardupilot PATH (ArduPilot's SITL binary, ardurover) or set ACV_ARDUPILOT")


def sitl_command(binary: Path, speedup: float, parm_files: list[Path]) -> list[str]:
    return [str(binary), "--model", "JSON:127.0.0.1", "--speedup", f"{speedup:g}", "-I0",
            "--defaults", ",".join(str(p) for p in parm_files)]


def read_parm_file(path: Path) -> dict[str, float]:
    """An ArduPilot parameter file's NAME VALUE rows (blank lines and # comments skipped)."""
    rows = [line.split() for line in Path(path).read_text().splitlines() if line.strip() and not line.startswith("#")]
    return {name: float(value) for name, value in rows}


def default_parm_files(binary: Path, extra: list[Path]) -> list[Path]:
    """ArduPilot's default Rover SITL parameters (rover.parm beside the binary, when there),
    then ours, then the user's."""
    beside = binary.resolve().parent / "rover.parm"
    return [p for p in (beside,) if p.is_file()] + [HOVERCRAFT_PARM, *extra]


class ArduPilotSitl(Autopilot):
    name, label, process_name = "ardupilot", "SITL", "acv-ap-physics"
    console_suffix = ".sitl.txt"
    attachment = HOVERCRAFT_PARM
    channels: ClassVar[list[tuple]] = [sitl_outputs.SERVO_CHANNEL]
    url = f"tcp:127.0.0.1:{MAVLINK_PORT}"
    tcp_port = MAVLINK_PORT

    def __init__(self, binary: Path, boot_speedup: float = 10.0, extra_parms: tuple[Path, ...] = ()) -> None:
        self.binary = Path(binary).resolve()
        self.boot_speedup = boot_speedup
        self.parms = default_parm_files(self.binary, list(extra_parms))

    @property
    def path(self) -> Path:
        return self.binary

    def check(self) -> None:
        if not (self.binary.is_file() and os.access(self.binary, os.X_OK)):
            raise UserError(f"--ardupilot {self.binary} is not an executable ArduPilot SITL binary (ardurover)")
        if not 1 <= self.boot_speedup <= 100:
            raise UserError(f"--speedup must be in [1, 100], got {self.boot_speedup}")

    def metadata(self) -> dict:
        return {"sitl_parameters": [p.name for p in self.parms]}

    def serve(self, fmu, scenario, calibration, frames, flags: PhysicsFlags):
        physics = SitlPhysics(fmu, scenario, calibration)

        def on_step(frame, t: float, thrust: float, delta: float, out) -> None:
            ns = time.time_ns()
            frames.frame(sitl_outputs.SERVO_TOPIC, ns, encode_servo_cdr(frame))
            frames.frame(sitl_plant.TOPIC, ns, sitl_plant.encode(t, out, thrust, delta))

        physics.on_step = on_step
        try:
            return serve(physics, "127.0.0.1", PHYSICS_PORT, stop=flags.stop.is_set,
                         ready=lambda address: flags.ready.set())
        finally:
            physics.close()

    def start(self, work: Path, console: Path, say) -> subprocess.Popen:
        say(f"SITL: {self.binary.name} in {work}, booting at speedup {self.boot_speedup:g}")
        with open(console, "wb") as sink:
            return subprocess.Popen(dying_with_parent(sitl_command(self.binary, self.boot_speedup, self.parms)),
                                    cwd=work, stdout=sink, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True)

    def wait_connected(self, proc: subprocess.Popen, flags: PhysicsFlags, say) -> None:
        """Until SITL's MAVLink port answers (it opens once SITL runs on its physics)."""
        deadline = time.monotonic() + PORT_WAIT_S
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise Refused(f"SITL exited at start (exit status {proc.returncode}); see its output")
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", MAVLINK_PORT), timeout=0.5):
                return
            time.sleep(0.1)
        raise Refused(f"SITL did not open its MAVLink port {MAVLINK_PORT} within {PORT_WAIT_S:g} s")

    def after_ready(self, link, say) -> None:
        """SIM_SPEEDUP back to 1 for the wall-clock run."""
        if self.boot_speedup == 1:
            return
        value = link.set_param("SIM_SPEEDUP", 1.0)
        if value != 1.0:
            raise Refused(f"SITL did not take SIM_SPEEDUP = 1 (it reports {value})")
        say("SITL: speedup 1 for the run")

    def stop(self, proc: subprocess.Popen | None) -> None:
        """SIGTERM while the physics still answers (SITL ignores signals once its physics is gone)."""
        if proc is None or proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=SITL_STOP_S)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
