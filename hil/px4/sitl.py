"""PX4 SITL as `acv sitl --autopilot px4` flies it (hil.sitl.flight), on our physics (hil.px4.physics,
served by hil.px4.simulator). PX4 runs from a scratch rootfs: a writable copy of the shared etc/
with our airframe (hil.px4.airframe) added, and a bin/ of links to the one px4 binary for each
px4-* command its start-up script calls. Nothing is written into the shared folder.

PX4 connects to the physics on TCP 4560 + its instance number as soon as it has started
simulator_mavlink, then boots in lockstep with it; its ground-station link sends to UDP 14550,
where the bridge listens. It stops on SIGINT (then SIGTERM, then SIGKILL), while its physics
still answers; /sitl/controls holds every HIL_ACTUATOR_CONTROLS it sent."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import ClassVar

from controller_runtime.errors import UserError
from controller_runtime.log import sitl_outputs, sitl_plant
from hil.bridge.preflight import Refused
from hil.px4.airframe import AIRFRAME, MODEL
from hil.px4.physics import Px4Physics
from hil.px4.sensors import RECEIVERS
from hil.px4.simulator import PORT, serve
from hil.sitl.flight import Autopilot, PhysicsFlags
from hil.sitl.parent_death import dying_with_parent

GCS_URL = "udpin:127.0.0.1:14550"  # PX4's ground-station link sends here
STOP_S = 10.0
PHYSICS_NAME = "acv-px4-physics"


def default_px4(explicit: str | None = None) -> Path:
    """The PX4 SITL folder (bin/px4 and etc/): --px4, $ACV_PX4, or ../shared/px4-sitl."""
    checkout = Path(__file__).resolve().parents[2]
    for candidate in (explicit, os.environ.get("ACV_PX4"), "../shared/px4-sitl",
                      checkout.parent / "shared" / "px4-sitl"):
        if candidate and (Path(candidate) / "bin" / "px4").is_file():
            return Path(candidate).resolve()
        if explicit:
            raise UserError(f"--px4 {explicit} is not a PX4 SITL folder (no bin/px4 in it)")
    raise UserError("give --px4 PATH (a PX4 SITL build: bin/px4 and etc/) or set ACV_PX4")


def make_rootfs(px4: Path, work: Path, params: dict[str, float] | None = None) -> dict[str, str]:
    """The scratch rootfs in `work`; returns the environment PX4 starts with (`params` set at
    boot, through PX4_PARAM_NAME: rcS's own way)."""
    (work / "bin").mkdir(parents=True, exist_ok=True)
    shutil.copytree(px4 / "etc", work / "etc", symlinks=True)
    shutil.copy(AIRFRAME, work / "etc" / "init.d-posix" / "airframes" / AIRFRAME.name)
    binary = px4 / "bin" / "px4"
    for entry in (px4 / "bin").iterdir():
        (work / "bin" / entry.name).symlink_to(entry if entry.name.endswith(".sh") else binary)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PX4_", "ACV_SITL"))}
    return {**env, "PATH": f"{work / 'bin'}:{os.environ.get('PATH', '')}", "PX4_SIM_MODEL": MODEL,
            **{f"PX4_PARAM_{k}": f"{v:g}" for k, v in (params or {}).items()}}


def free_instance(limit: int = 10) -> int:
    """A PX4 instance number no running PX4 holds. Each PX4 serves its shell on the Unix socket
    /tmp/px4-sock-N, whatever the network namespace, and refuses to start where one answers; a
    socket nobody answers on is left from a killed PX4 and is removed."""
    for n in range(limit):
        path = Path(f"/tmp/px4-sock-{n}")
        if not path.exists():
            return n
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
            try:
                probe.connect(str(path))
            except OSError:
                path.unlink(missing_ok=True)
                return n
    raise Refused(f"PX4 instances 0..{limit - 1} are all running here (/tmp/px4-sock-N answer): stop one")


def start_px4(px4: Path, work: Path, console: Path, instance: int,
              params: dict[str, float] | None = None) -> subprocess.Popen:
    """PX4 instance `instance` (its simulator port is 4560 + instance) in the scratch rootfs."""
    binary = px4 / "bin" / "px4"
    if not os.access(binary, os.X_OK):
        raise Refused(f"{binary} is not executable")
    env = make_rootfs(px4, work, params)
    with open(console, "wb") as sink:
        return subprocess.Popen(dying_with_parent([str(binary), "-d", "-i", str(instance)]), cwd=work, env=env,
                                stdout=sink, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)


def wait_connected(counters, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until PX4 has connected to the physics (`counters.connections` shared across processes)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise Refused(f"PX4 exited at start (exit status {proc.returncode}); see its console")
        if counters.value > 0:
            return
        time.sleep(0.1)
    raise Refused(f"PX4 did not connect to its simulator within {timeout:g} s; see its console")


def stop_px4(proc: subprocess.Popen | None) -> None:
    if proc is None:
        return
    for sig, wait in ((signal.SIGINT, STOP_S), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=wait)


class Px4Sitl(Autopilot):
    name, label, process_name = "px4", "PX4", PHYSICS_NAME
    console_suffix = ".px4.txt"
    attachment = AIRFRAME
    channels: ClassVar[list[tuple]] = [sitl_outputs.CONTROLS_CHANNEL]
    url = GCS_URL

    def __init__(self, px4: Path, seed: int = 1, gnss: str = "sbas") -> None:
        self.px4 = Path(px4)
        self.seed = seed  # of the simulated sensors' noise and biases (hil/px4/sensors.py)
        self.gnss = gnss  # the simulated receiver, a name of RECEIVERS
        self.instance: int | None = None

    def metadata(self) -> dict:
        return {"sensor_seed": self.seed, "gnss": self.gnss}

    @property
    def path(self) -> Path:
        return self.px4

    def check(self) -> None:
        self.instance = free_instance()  # its simulator port is PORT + instance

    def serve(self, fmu, scenario, calibration, frames, flags: PhysicsFlags):
        """PX4 served at 1x the wall clock, each step logged with the wall clock."""
        physics = Px4Physics(fmu, scenario, calibration, seed=self.seed, noise=RECEIVERS[self.gnss].noise)
        c = physics.counters

        def on_step(t: float, thrust: float, delta: float, out) -> None:
            frames.frame(sitl_plant.TOPIC, time.time_ns(), sitl_plant.encode(t, out, thrust, delta))
            flags.connections.value = c.connections  # one writer: shared memory without a lock, for the launcher

        physics.on_step = on_step
        physics.on_controls = lambda t, mode, controls: frames.frame(
            sitl_outputs.CONTROLS_TOPIC, time.time_ns(), sitl_outputs.encode_controls(t, mode, controls))
        return serve(physics, "127.0.0.1", PORT + self.instance, speed=1.0, stop=flags.stop.is_set,
                     ready=lambda address: flags.ready.set(), last=flags.last.is_set)

    def start(self, work: Path, console: Path, say) -> subprocess.Popen:
        say(f"PX4: {self.px4 / 'bin' / 'px4'} (instance {self.instance}) in {work}, airframe {AIRFRAME.name}, on "
            f"acv's physics (TCP {PORT + self.instance}), GNSS {self.gnss}")
        return start_px4(self.px4, work, console, self.instance, dict(RECEIVERS[self.gnss].ekf2))

    def wait_connected(self, proc: subprocess.Popen, flags: PhysicsFlags, say) -> None:
        wait_connected(flags.connections, proc)
        say("PX4: connected to its simulator, booting in lockstep")

    def stop(self, proc: subprocess.Popen | None) -> None:
        stop_px4(proc)
