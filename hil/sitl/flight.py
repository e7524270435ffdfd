"""One SITL flight, for every autopilot: the plant's physics in a process of its own, the autopilot
booted on it, the bridge flying it, and everything stopped in order however the run ends (the
end, Ctrl-C, an error, the physics killed). An autopilot takes part through `Autopilot`: how to
serve its physics, start it, know it is connected, and stop it. ArduPilot (hil.ardupilot) and PX4
(hil.px4) implement it; a third autopilot is one more folder beside them.

The order of the stop: the bridge's own (neutral, released, disarmed); the physics watch closed;
the link emulator closed; the autopilot stopped while its physics still answers (neither SITL
stops once its clock is gone); then the physics, which reports its counters; then the log, with
the bridge's result, the counters and the console's name. One MCAP holds /acv/tick,
/mavlink/rx|tx, /sitl/plant (the plant's true state), the autopilot's own channels and /acv/log."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import shutil
import subprocess
import tempfile
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from controller_runtime.errors import UserError
from controller_runtime.log import mavlink_frames, sitl_plant
from controller_runtime.log.writer import LogSpec, RunLog
from controller_runtime.runtime import reference_path, run_metadata, stop_signals
from controller_runtime.runtime.plants import plant_fmu_path
from controller_runtime.runtime.realtime import control_cpu_split
from controller_runtime.scenario import Scenario
from hil.bridge.bridge import BridgeConfig, BridgeResult, HilBridge
from hil.bridge.preflight import Refused
from hil.craft.calibration import ActuatorCalibration, calibration_of
from hil.sitl.link_emulator import Impairment, LinkEmulator
from hil.sitl.parent_death import die_with_parent
from hil.sitl.physics_watch import PhysicsWatch
from hil.sitl.shared_flag import SharedFlag

EMULATED_PORT = 5770  # --emulate-link: the bridge connects here, the emulator to the autopilot's TCP port
READY_S = 30.0  # the physics process has this long to listen


@dataclass
class PhysicsFlags:
    """What the launcher and the physics process share, without a lock (hil.sitl.shared_flag):
    stop (serve no more), last (the autopilot is being stopped: its disconnect is the end), ready
    (listening), and `connections`, the autopilot's connections so far (one writer: the physics)."""

    stop: SharedFlag
    last: SharedFlag
    ready: SharedFlag
    connections: Any


class Autopilot(ABC):
    """One autopilot's SITL, as the flight routine drives it."""

    name: str  # the log's `autopilot`: ardupilot, px4
    label: str  # how messages name it
    process_name: str  # the physics process's name, as ps and pgrep show it (15 characters at most)
    console_suffix: str  # its console's file, beside the log
    attachment: Path  # its configuration, attached to the log
    channels: ClassVar[list[tuple]]  # its physics's own log channels (LogSpec.extra_channels)
    url: str  # where the bridge connects
    tcp_port: int | None = None  # its MAVLink TCP port, where a link can be emulated (None: not TCP)

    def check(self) -> None:
        """Refuse what cannot run, before anything starts."""
        return None

    def metadata(self) -> dict[str, Any]:
        """What the log's metadata says of it, besides `sitl` (its path)."""
        return {}

    @property
    @abstractmethod
    def path(self) -> Path:
        """The SITL binary or folder that runs."""

    @abstractmethod
    def serve(self, fmu: Path, scenario: Scenario, calibration: ActuatorCalibration, frames, flags: PhysicsFlags):
        """In the physics process: serve the plant until `flags.stop`, each step logged on the
        helper channel `frames`; returns the physics's counters (a dataclass)."""

    @abstractmethod
    def start(self, work: Path, console: Path, say) -> subprocess.Popen:
        """Start the autopilot in `work`, its output to `console`; the physics is listening."""

    @abstractmethod
    def wait_connected(self, proc: subprocess.Popen, flags: PhysicsFlags, say) -> None:
        """Until the autopilot is up on its physics; Refused if it exits or takes too long."""

    def after_ready(self, link, say) -> None:
        """Once the vehicle is ready, before the bridge arms it."""
        return None

    @abstractmethod
    def stop(self, proc: subprocess.Popen | None) -> None:
        """Stop the autopilot, while its physics still answers."""


def open_sitl_log(scenario: Scenario, config: BridgeConfig, bridge: HilBridge, fmu: Path, autopilot: Autopilot,
                  **metadata) -> RunLog:
    """The one MCAP of an `acv sitl` run; the scenario, the FMU and the autopilot's configuration attached."""
    spec = LogSpec(path=bridge.out, start_ns=time.time_ns(),
                   metadata=run_metadata(scenario, "wall", "wall clock", link=config.url, autopilot=autopilot.name,
                                         method=config.method, dry_run=False, calibration=bridge.cal.describe(),
                                         command_bound=[bridge.cal.T_max, bridge.cal.delta_max],
                                         sitl=str(autopilot.path), **autopilot.metadata(), **metadata),
                   attachments=[(scenario.source_name or "scenario.toml", "application/toml", scenario.source.encode()),
                                (fmu.name, "application/zip", fmu.read_bytes()),
                                (autopilot.attachment.name, "text/plain", autopilot.attachment.read_bytes())],
                   extra_channels=[*mavlink_frames.CHANNELS, (sitl_plant.TOPIC, sitl_plant.SCHEMA, "cdr",
                                                              sitl_plant.MSGDEF), *autopilot.channels],
                   reference_path=reference_path(scenario, config.duration), writer_cpus=control_cpu_split()[1],
                   live=config.live, helpers=1)
    return RunLog(spec, realtime=True)


def _physics_main(autopilot: Autopilot, fmu: Path, scenario: Scenario, calibration: ActuatorCalibration,
                  log: RunLog, flags: PhysicsFlags, report) -> None:
    """The physics process: die with the launcher, leave the stop to it, serve, report the counters."""
    die_with_parent()  # a killed launcher takes its physics with it
    stop_signals.ignore_in_helper()  # the launcher stops us, after the autopilot
    with contextlib.suppress(OSError):
        Path("/proc/self/comm").write_text(autopilot.process_name)
    frames = log.helper(0)  # a channel of its own: a crash here cannot break the log
    counters: dict[str, Any] = {}
    try:
        counters = vars(autopilot.serve(fmu, scenario, calibration, frames, flags))
    finally:
        frames.close()  # this process's last batch, before it exits
        report.send(counters)


def physics_summary(counters: dict[str, Any]) -> dict[str, Any]:
    """The physics's counters as the log's result keeps them: `physics_<name>`, lists and tables in words."""
    out: dict[str, Any] = {}
    for name, value in counters.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k} {v}" for k, v in value.items())
        elif isinstance(value, list):
            value = "; ".join(map(str, value))
        out[f"physics_{name}"] = value
    return out


@dataclass
class _Run:
    """What a flight holds while it runs, for its orderly stop."""

    proc: subprocess.Popen | None = None
    watch: PhysicsWatch | None = None
    emulator: LinkEmulator | None = None
    counters: dict[str, Any] = field(default_factory=dict)


def fly(autopilot: Autopilot, scenario: Scenario, config: BridgeConfig, out: Path | None = None, say=print,
        emulate: Impairment | None = None) -> BridgeResult:
    """Inside a private network namespace (hil.sitl.netns): physics, autopilot and bridge, stopped in order."""
    autopilot.check()
    if emulate is not None and autopilot.tcp_port is None:
        raise UserError(f"--emulate-link needs a MAVLink link over TCP, and {autopilot.label}'s is not")
    config.url = f"tcp:127.0.0.1:{EMULATED_PORT}" if emulate else autopilot.url
    bridge = HilBridge(scenario, config, out, say)
    fmu = plant_fmu_path(scenario)
    ctx = mp.get_context("fork")
    flags = PhysicsFlags(SharedFlag(ctx), SharedFlag(ctx), SharedFlag(ctx), ctx.Value("i", 0, lock=False))
    report_in, report_out = ctx.Pipe(duplex=False)
    console = bridge.out.with_name(bridge.out.stem + autopilot.console_suffix)
    log = open_sitl_log(scenario, config, bridge, fmu, autopilot, emulate_link=emulate.text if emulate else "")
    physics = ctx.Process(target=_physics_main, name=autopilot.process_name,
                          args=(autopilot, fmu, scenario, calibration_of(scenario), log, flags, report_out))
    run, result, final, work = _Run(), None, {}, None
    try:  # from here on, whatever fails, the orderly stop runs and the log is closed
        work = Path(tempfile.mkdtemp(prefix=f"acv-{autopilot.name}-"))
        physics.start()
        report_out.close()  # the child's end only: a child killed mid-report is an EOF here, never a wait
        run.watch = PhysicsWatch(physics, autopilot.label)
        if not flags.ready.wait(READY_S):
            raise Refused("the physics backend did not start")
        run.proc = run.watch.autopilot = autopilot.start(work, console, say)
        autopilot.wait_connected(run.proc, flags, say)
        if emulate:
            run.emulator = LinkEmulator(emulate, EMULATED_PORT, autopilot.tcp_port)
            say(f"link: {autopilot.label} <-> acv hil through an emulated link: {emulate.text}")
        result = bridge.run(log=log, after_ready=lambda link: autopilot.after_ready(link, say))
    finally:
        final = _stop(autopilot, run, physics, flags, report_in, log, bridge, console, say)
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    result.result = final
    say(f"{autopilot.label} console: {console.resolve()}")
    return result


def _stop(autopilot: Autopilot, run: _Run, physics, flags: PhysicsFlags, report_in, log: RunLog,
          bridge: HilBridge, console: Path, say) -> dict[str, Any]:
    """The orderly stop of the module docstring, after the bridge's own; the log's final result."""
    lost = run.watch.close() if run.watch is not None else ""
    if lost:
        say(f"physics: {lost}")
        log.event(None, "error", lost)
    flags.last.set()
    emulated = {}
    if run.emulator is not None:
        run.emulator.close()
        emulated = run.emulator.report()
    autopilot.stop(run.proc)
    flags.stop.set()
    if physics.pid is not None:
        with contextlib.suppress(EOFError, OSError):  # killed before or while it reported
            if report_in.poll(10 if physics.is_alive() else 0):
                run.counters = report_in.recv()
        physics.join(timeout=5)
        if physics.is_alive():
            physics.kill()
    for note in run.counters.get("notes", []):
        say(f"physics: {note}")
    return log.close({**getattr(bridge, "control_result", {}), **emulated, "sitl_console": console.name,
                      **physics_summary(run.counters)})
