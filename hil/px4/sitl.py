"""`acv sitl --autopilot px4`: PX4 SITL booted on our physics (hil.px4_physics), as `acv sitl`
does for ArduPilot. PX4 runs from a scratch rootfs: a writable copy of the shared etc/ with our
airframe (hil/px4/22100_acv_hovercraft) added, and a bin/ of links to the one px4 binary for
each px4-* command its start-up script calls. Nothing is written into the shared folder.

PX4 connects to the physics on TCP 4560 + its instance number as soon as it has started simulator_mavlink, then
boots in lockstep with it; its ground-station link sends to UDP 14550, where the bridge listens.
It stops on SIGINT (then SIGTERM, then SIGKILL), while its physics still answers."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

from hil.parent_death import die_with_parent, dying_with_parent
from hil.physics_watch import PhysicsWatch
from hil.preflight import Refused
from hil.shared_flag import SharedFlag

AIRFRAME = Path(__file__).resolve().parent / "px4" / "22100_acv_hovercraft"
MODEL = "acv_hovercraft"
GCS_URL = "udpin:127.0.0.1:14550"  # PX4's ground-station link sends here
STOP_S = 10.0
PHYSICS_NAME = "acv-px4-physics"


def default_px4(explicit: str | None = None) -> Path:
    """The PX4 SITL folder (bin/px4 and etc/): --px4, $ACV_PX4, or ../shared/px4-sitl."""
    from controller_runtime.errors import UserError

    checkout = Path(__file__).resolve().parents[1]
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


CONTROLS_MSGDEF = "float64 t\nuint8 mode\nfloat32[] controls\n"


def encode_controls_cdr(t: float, mode: int, controls: tuple[float, ...]) -> bytes:
    """CDR (little endian) of CONTROLS_MSGDEF, for the log's /sitl/controls channel."""
    import struct

    n = len(controls)
    return struct.pack(f"<4sdB3xI{n}f", b"\x00\x01\x00\x00", t, mode, n, *controls)


def _physics_main(fmu: Path, scenario, calibration, log, port, stop, last, ready, connections, report) -> None:
    """The physics process (named acv-px4-physics, as `ps` and `pgrep` show it): PX4 served at
    1x the wall clock, each step logged with the wall clock."""
    from controller_runtime.log import sitl_plant
    from controller_runtime.runtime import stop_signals
    from hil.px4_physics import Px4Physics
    from hil.px4_simulator import serve

    die_with_parent()  # a killed launcher takes its physics with it
    stop_signals.ignore_in_helper()  # the launcher stops us, after PX4
    with contextlib.suppress(OSError):
        Path("/proc/self/comm").write_text(PHYSICS_NAME)
    physics = Px4Physics(fmu, scenario, calibration)
    c = physics.counters
    frames = log.helper(0)  # a channel of its own: a crash here cannot break the log

    def on_step(t: float, thrust: float, delta: float, out) -> None:
        frames.frame(sitl_plant.TOPIC, time.time_ns(), sitl_plant.encode(t, out, thrust, delta))
        connections.value = c.connections  # one writer: shared memory without a lock, for the launcher

    physics.on_step = on_step
    physics.on_controls = lambda t, mode, controls: frames.frame("/sitl/controls", time.time_ns(),
                                                                 encode_controls_cdr(t, mode, controls))
    try:
        serve(physics, "127.0.0.1", port, speed=1.0, stop=stop.is_set, ready=lambda address: ready.set(),
              last=last.is_set)
    finally:
        frames.close()
        report.send({k: v for k, v in vars(c).items()})


def run_px4_sitl(scenario, px4: Path, config, out: Path | None, say=print):
    """Inside a private network namespace: our physics, PX4 and the bridge, stopped in order."""
    import multiprocessing as mp
    import tempfile

    from fmu_plant.build import ensure_fmu
    from hil.bridge import HilBridge
    from hil.calibration import calibration_of
    from hil.sitl_launcher import open_sitl_log

    config.url = GCS_URL
    bridge = HilBridge(scenario, config, out, say)
    fmu = ensure_fmu(scenario.fmu.fmi)
    log = open_sitl_log(scenario, config, bridge, fmu, autopilot="px4", sitl=str(px4),
                        attachment=AIRFRAME, channels=[("/sitl/controls", "acv_msgs/msg/Px4Controls", "cdr",
                                                        CONTROLS_MSGDEF)])
    from hil.px4_simulator import PORT

    instance = free_instance()
    ctx = mp.get_context("fork")
    stop, last, ready = SharedFlag(ctx), SharedFlag(ctx), SharedFlag(ctx)  # no lock a killed physics could keep
    connections = ctx.Value("i", 0, lock=False)
    report_in, report_out = ctx.Pipe(duplex=False)
    physics = ctx.Process(target=_physics_main, name="acv-px4-physics",
                          args=(fmu, scenario, calibration_of(scenario), log, PORT + instance, stop, last, ready,
                                connections, report_out))
    work = Path(tempfile.mkdtemp(prefix="acv-px4-"))
    console = bridge.out.with_name(bridge.out.stem + ".px4.txt")
    proc, result, counters, watch = None, None, {}, None
    try:
        physics.start()
        report_out.close()  # the child's end only: a child killed mid-report is an EOF here, never a wait
        watch = PhysicsWatch(physics, "PX4")
        if not ready.wait(30):
            raise Refused("the physics backend did not start")
        say(f"PX4: {px4 / 'bin' / 'px4'} (instance {instance}) in {work}, airframe {AIRFRAME.name}, on acv's "
            f"physics (TCP {PORT + instance})")
        proc = watch.autopilot = start_px4(px4, work, console, instance)
        wait_connected(connections, proc)
        say("PX4: connected to its simulator, booting in lockstep")
        result = bridge.run(log=log)
    finally:
        lost = watch.close() if watch is not None else ""
        if lost:
            say(f"physics: {lost}")
            log.event(None, "error", lost)
        last.set()
        stop_px4(proc)
        stop.set()
        if physics.pid is not None:
            with contextlib.suppress(EOFError, OSError):  # killed before or while it reported
                if report_in.poll(10 if physics.is_alive() else 0):
                    counters = report_in.recv()
            physics.join(timeout=5)
            if physics.is_alive():
                physics.kill()
        notes = counters.pop("notes", [])
        final = log.close({**getattr(bridge, "control_result", {}), "sitl_console": console.name,
                           **{f"physics_{k}": v for k, v in counters.items()}, "physics_notes": "; ".join(notes)})
        shutil.rmtree(work, ignore_errors=True)
    for note in notes:
        say(f"physics: {note}")
    result.result = final
    say(f"PX4 console: {console.resolve()}")
    return result
