"""The fixed-rate runtime: the executive (task table, clocks, skip policy, accounting), the
real-time process settings, the plant FMU driven through fmpy, the one closed loop, the
co-simulation run, and the replay checks that rerun the loop against a log."""

from controller_runtime.runtime.closed_loop import ClosedLoop, check_command, check_state
from controller_runtime.runtime.cosim import EXIT_CODES, RunResult, run_cosim
from controller_runtime.runtime.executive import Executive, SimulatedClock, Task, WallClock
from controller_runtime.runtime.metadata import default_log_path, reference_path, run_metadata
from controller_runtime.runtime.plant_fmu import FmuError, PlantFMU
from controller_runtime.runtime.realtime import control_cpu_split, realtime_settings
from controller_runtime.runtime.verify import Divergence, resimulate, scenario_of, verify

__all__ = ["EXIT_CODES", "ClosedLoop", "Divergence", "Executive", "FmuError", "PlantFMU", "RunResult",
           "SimulatedClock", "Task", "WallClock", "check_command", "check_state", "control_cpu_split",
           "default_log_path", "realtime_settings", "reference_path", "resimulate", "run_cosim", "run_metadata",
           "scenario_of", "verify"]
