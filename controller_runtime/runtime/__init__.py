"""The fixed-rate runtime: the executive (task table, clocks, skip policy, accounting), the
real-time process settings, the plant FMU driven through fmpy, the one closed loop, the
co-simulation run, and the replay checks that rerun the loop against a log."""

import importlib

from controller_runtime.runtime.closed_loop import ClosedLoop, check_command, check_state
from controller_runtime.runtime.cosim import EXIT_CODES, RunResult, run_cosim
from controller_runtime.runtime.executive import Executive, SimulatedClock, Task, WallClock
from controller_runtime.runtime.metadata import default_log_path, reference_path, run_metadata
from controller_runtime.runtime.plant_fmu import FmuError, PlantFMU
from controller_runtime.runtime.realtime import control_cpu_split, realtime_settings

_REPLAY_CHECKS = ("Divergence", "resimulate", "scenario_of", "verify")


def __getattr__(name: str):
    """The replay checks load on first use: a run does not pay for the log reader's imports."""
    if name in _REPLAY_CHECKS:
        checks = importlib.import_module("controller_runtime.runtime.replay_checks")
        globals().update({n: getattr(checks, n) for n in _REPLAY_CHECKS})
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = ["EXIT_CODES", "ClosedLoop", "Divergence", "Executive", "FmuError", "PlantFMU", "RunResult",
           "SimulatedClock", "Task", "WallClock", "check_command", "check_state", "control_cpu_split",
           "default_log_path", "realtime_settings", "reference_path", "resimulate", "run_cosim", "run_metadata",
           "scenario_of", "verify"]
