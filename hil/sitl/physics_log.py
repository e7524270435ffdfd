"""The log of a physics server run on its own (`acv sitl-physics`, `acv px4-physics`): /acv/tick
with the plant's state and the applied commands at each step, the autopilot's raw outputs on its
own channel, and how the run ended."""

from __future__ import annotations

import time
from pathlib import Path

from controller_runtime.log.messages import DELTA, THRUST, TICK_FIELDS
from controller_runtime.log.writer import LogSpec, LogWriteError, RunLog
from controller_runtime.runtime import run_metadata
from controller_runtime.runtime.realtime import control_cpu_split
from controller_runtime.runtime.stop_signals import stop_of
from controller_runtime.scenario import Scenario
from hil.craft.calibration import ActuatorCalibration

ZERO_ROW = [0.0] * len(TICK_FIELDS)


def open_physics_log(scenario: Scenario, calibration: ActuatorCalibration, fmu: Path, out: Path, clock: str,
                     role: str, channel: tuple, attachments: tuple[Path, ...] = (), **metadata) -> RunLog:
    """The log, with the scenario, the FMU and `attachments` attached; `channel` the raw outputs'."""
    spec = LogSpec(path=out, start_ns=time.time_ns(),
                   metadata=run_metadata(scenario, "sitl", clock, calibration=calibration.describe(), role=role,
                                         **metadata),
                   attachments=[(scenario.source_name or "scenario.toml", "application/toml", scenario.source.encode()),
                                (fmu.name, "application/zip", fmu.read_bytes()),
                                *((p.name, "text/plain", p.read_bytes()) for p in attachments)],
                   extra_channels=[channel], writer_cpus=control_cpu_split()[1])
    return RunLog(spec, realtime=True)


def log_step(log: RunLog, t: float, thrust: float, delta: float, outputs, step: int) -> None:
    """One /acv/tick of the plant's state and the commands applied; every 256 steps the writer's
    health checked (a run that cannot be recorded stops with LogWriteError, it does not fly on)."""
    row = log.row
    row[:] = ZERO_ROW
    row[0] = t
    row[1:7] = outputs[0:6]
    row[THRUST], row[DELTA] = thrust, delta
    log.push()
    if step % 256 == 0:
        log.check()


def served(serve_call) -> str:
    """How a logged physics server's run ended: 'completed'; the stop's status on Ctrl-C, SIGTERM
    or SIGHUP (a server's normal end); 'log_failed' when the log could not be written. The caller
    finishes the log whatever happens."""
    try:
        serve_call()
    except KeyboardInterrupt as exc:
        return stop_of(exc).status
    except LogWriteError:
        return "log_failed"
    return "completed"
