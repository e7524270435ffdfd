"""`acv sitl`: what ArduPilot's sim_vehicle.py does for its users, for our plant, in one command.

It starts the physics backend (hil.sitl_physics, a process of its own), starts ArduPilot SITL in
a scratch directory with ArduPilot's default Rover parameters and hil/ardupilot/hovercraft.parm,
boots it at a higher speedup until the vehicle is ready and returns it to 1 before the run,
flies the bridge (hil.bridge), and stops everything in order on the end, on Ctrl-C and on any
error: the bridge's neutral/release/disarm, then SITL (SIGTERM while its physics still answers;
SIGKILL if it lingers), then the physics. One MCAP holds /acv/tick, /sitl/servo, /sitl/plant,
/mavlink/rx, /mavlink/tx and /acv/log; SITL's console output is saved beside it.

SITL listens on 0.0.0.0, so `acv sitl` runs it inside a private network namespace of its own
(`unshare --net`, as root); where one cannot be made it says why and starts nothing."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from controller_runtime.errors import UserError
from controller_runtime.log import sitl_plant
from controller_runtime.log.writer import LogSpec, RunLog
from controller_runtime.runtime import reference_path, run_metadata, stop_signals
from controller_runtime.runtime.realtime import control_cpu_split
from controller_runtime.scenario import Scenario
from hil.bridge import BridgeConfig, BridgeResult, HilBridge
from hil.calibration import ActuatorCalibration
from hil.link_emulator import Impairment, LinkEmulator
from hil.mavlink import FRAME_MSGDEF, FRAME_SCHEMA
from hil.parent_death import die_with_parent, dying_with_parent
from hil.preflight import Refused
from hil.shared_flag import SharedFlag
from hil.sitl_physics import SERVO_MSGDEF, SitlPhysics, encode_servo_cdr, serve

NETNS_ENV = "ACV_SITL_NETNS"
TEMP_ROOT_ENV = "ACV_SITL_TEMP"  # the folder every temporary file of one run in the namespace lives in
PHYSICS_PORT = 9002
MAVLINK_PORT = 5760
EMULATED_PORT = 5770  # --emulate-link: the bridge connects here, the emulator to MAVLINK_PORT
HOVERCRAFT_PARM = Path(__file__).resolve().parent / "ardupilot" / "hovercraft.parm"
SITL_STOP_S = 10.0


def in_private_netns() -> bool:
    return os.environ.get(NETNS_ENV) == "1"


def rerun_in_private_netns(argv: list[str]) -> int:
    """This command again, inside a new network namespace with loopback up; Refused where
    none can be made (no unshare or ip, or not allowed)."""
    return run_in_private_netns([sys.executable, "-m", "controller_runtime.cli", *argv])


def run_in_private_netns(command: list[str]) -> int:
    """`command` inside a new network namespace with loopback up, waited for (a Ctrl-C reaches
    it too: its orderly stop is awaited); its exit status. Refused where none can be made."""
    unshare, ip = shutil.which("unshare"), shutil.which("ip")
    if not unshare or not ip:
        raise Refused("acv sitl runs SITL in a private network namespace (it listens on 0.0.0.0) and needs "
                      "`unshare` and `ip` (util-linux, iproute2) for that; start the three processes by hand instead")
    probe = subprocess.run([unshare, "--net", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        why = probe.stderr.strip() or f"exit status {probe.returncode}"
        raise Refused(f"acv sitl will not start SITL outside a private network namespace (it listens on 0.0.0.0), "
                      f"and none can be made here: {why} (run as root)")
    cmd = [unshare, "--net", "--", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *command]
    # every temporary file of the run in one folder, removed here whatever the child did; the child
    # gets SIGTERM if we are killed (its orderly stop: neutral, disarmed, the log closed, the folder gone)
    temp = os.environ.get(TEMP_ROOT_ENV) or tempfile.mkdtemp(prefix="acv-sitl-")
    child = subprocess.Popen(dying_with_parent(cmd, signal.SIGTERM), env={**os.environ, NETNS_ENV: "1",
                                                                          TEMP_ROOT_ENV: temp})
    try:
        while True:
            try:
                return child.wait()
            except KeyboardInterrupt:  # a terminal's Ctrl-C reached the child too, a `kill` only us: pass it on,
                stop_signals.forward_to(child.pid)  # then wait for the child's orderly stop
                continue
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def _physics_main(fmu: Path, scenario: Scenario, calibration: ActuatorCalibration, log: RunLog, stop,
                  ready) -> None:
    """The physics backend's process: SITL's frames answered, each logged with the wall clock."""
    die_with_parent()  # a killed launcher takes its physics with it
    stop_signals.ignore_in_helper()  # the launcher stops us, after SITL
    physics = SitlPhysics(fmu, scenario, calibration)
    frames = log.helper(0)  # a channel of its own: a crash here cannot break the log

    def on_step(frame, t: float, thrust: float, delta: float, out) -> None:
        ns = time.time_ns()
        frames.frame("/sitl/servo", ns, encode_servo_cdr(frame))
        frames.frame(sitl_plant.TOPIC, ns, sitl_plant.encode(t, out, thrust, delta))

    physics.on_step = on_step
    try:
        serve(physics, "127.0.0.1", PHYSICS_PORT, stop=stop.is_set, ready=lambda address: ready.set())
    finally:
        physics.close()
        frames.close()  # this process's last batch, before it exits


def _wait_for_port(port: int, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise Refused(f"SITL exited at start (exit status {proc.returncode}); see its output")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return
        time.sleep(0.1)
    raise Refused(f"SITL did not open its MAVLink port {port} within {timeout:g} s")


def _stop_sitl(proc: subprocess.Popen | None) -> None:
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


def _normal_speed(link, boot_speedup: float, say) -> None:
    """Once the vehicle is ready: SIM_SPEEDUP back to 1 for the wall-clock run."""
    if boot_speedup == 1:
        return
    value = link.set_param("SIM_SPEEDUP", 1.0)
    if value != 1.0:
        raise Refused(f"SITL did not take SIM_SPEEDUP = 1 (it reports {value})")
    say("SITL: speedup 1 for the run")


def open_sitl_log(scenario: Scenario, config: BridgeConfig, bridge: HilBridge, fmu: Path, autopilot: str, sitl: str,
                  attachment: Path, channels: list, **metadata) -> RunLog:
    """The one MCAP of an `acv sitl` run: the bridge's ticks, /mavlink/rx|tx, /sitl/plant (the
    plant's true state) and the autopilot's own `channels`; the scenario, the FMU and the
    autopilot's configuration file (`attachment`) attached."""
    spec = LogSpec(path=bridge.out, start_ns=time.time_ns(),
                   metadata=run_metadata(scenario, "wall", "wall clock", link=config.url, autopilot=autopilot,
                                         method=config.method, dry_run=False, calibration=bridge.cal.describe(),
                                         command_bound=[bridge.cal.T_max, bridge.cal.delta_max], sitl=sitl,
                                         **metadata),
                   attachments=[(scenario.source_name or "scenario.toml", "application/toml", scenario.source.encode()),
                                (fmu.name, "application/zip", fmu.read_bytes()),
                                (attachment.name, "text/plain", attachment.read_bytes())],
                   extra_channels=[("/mavlink/rx", FRAME_SCHEMA, "cdr", FRAME_MSGDEF),
                                   ("/mavlink/tx", FRAME_SCHEMA, "cdr", FRAME_MSGDEF),
                                   (sitl_plant.TOPIC, sitl_plant.SCHEMA, "cdr", sitl_plant.MSGDEF), *channels],
                   reference_path=reference_path(scenario, config.duration), writer_cpus=control_cpu_split()[1],
                   live=config.live, helpers=1)
    return RunLog(spec, realtime=True)


def run_sitl(scenario: Scenario, binary: Path, config: BridgeConfig, out: Path, boot_speedup: float = 10.0,
             extra_parms: tuple[Path, ...] = (), say=print, emulate: Impairment | None = None) -> BridgeResult:
    """Inside a private network namespace: physics, SITL and the bridge, stopped in order."""
    from fmu_plant.build import ensure_fmu
    from hil.calibration import calibration_of

    binary = Path(binary).resolve()
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        raise UserError(f"--ardupilot {binary} is not an executable ArduPilot SITL binary (ardurover)")
    if not 1 <= boot_speedup <= 100:
        raise UserError(f"--speedup must be in [1, 100], got {boot_speedup}")
    config.url = f"tcp:127.0.0.1:{EMULATED_PORT if emulate else MAVLINK_PORT}"
    bridge = HilBridge(scenario, config, out, say)
    fmu = ensure_fmu(scenario.fmu.fmi)
    parms = default_parm_files(binary, list(extra_parms))
    log = open_sitl_log(scenario, config, bridge, fmu, autopilot="ardupilot", sitl=str(binary),
                        attachment=HOVERCRAFT_PARM, channels=[("/sitl/servo", "acv_msgs/msg/SitlServo", "cdr",
                                                               SERVO_MSGDEF)],
                        sitl_parameters=[p.name for p in parms], emulate_link=emulate.text if emulate else "")
    ctx = mp.get_context("fork")
    stop, ready = SharedFlag(ctx), SharedFlag(ctx)  # no lock a killed physics process could keep
    physics = ctx.Process(target=_physics_main, name="acv-sitl-physics",
                          args=(fmu, scenario, calibration_of(scenario), log, stop, ready))
    workdir = Path(tempfile.mkdtemp(prefix="acv-sitl-"))
    console = bridge.out.with_name(bridge.out.stem + ".sitl.txt")
    sitl: subprocess.Popen | None = None
    result: BridgeResult | None = None
    emulator: LinkEmulator | None = None
    try:
        physics.start()
        if not ready.wait(30):
            raise Refused("the physics backend did not start")
        say(f"SITL: {binary.name} in {workdir}, booting at speedup {boot_speedup:g}")
        with open(console, "wb") as sink:
            sitl = subprocess.Popen(dying_with_parent(sitl_command(binary, boot_speedup, parms)), cwd=workdir,
                                    stdout=sink, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True)
        _wait_for_port(MAVLINK_PORT, sitl)
        if emulate:
            emulator = LinkEmulator(emulate, EMULATED_PORT, MAVLINK_PORT)
            say(f"link: SITL <-> acv hil through an emulated link: {emulate.text}")
        result = bridge.run(log=log, after_ready=lambda link: _normal_speed(link, boot_speedup, say))
    finally:
        if emulator is not None:
            emulator.close()
            bridge.control_result = {**getattr(bridge, "control_result", {}), **emulator.report()}
        _stop_sitl(sitl)
        stop.set()
        if physics.pid is not None:
            physics.join(timeout=5)
            if physics.is_alive():
                physics.kill()
        final = log.close({**getattr(bridge, "control_result", {}), "sitl_console": console.name})
        shutil.rmtree(workdir, ignore_errors=True)
    result.result = final
    say(f"SITL console: {console.resolve()}")
    return result
