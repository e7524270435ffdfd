"""The co-simulation: the plant FMU, the controller and the logger as tasks of the fixed-period
executive. Each control tick reads the plant's outputs, updates the controller and writes its
commands to the FMU (read -> update -> write); the plant task then advances the FMU one base
period; the logger task publishes the tick to the MCAP writer process."""

from __future__ import annotations

import json
import math
import subprocess
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import fmpy

from controller_runtime import __version__
from controller_runtime.errors import DivergenceError
from controller_runtime.executive import (
    Executive,
    SimulatedClock,
    Task,
    WallClock,
    pin_control_cpu,
    request_realtime_priority,
)
from controller_runtime.mcap_log import TICK_FIELDS, LogSpec, RunLog
from controller_runtime.plant_fmu import FmuError, PlantFMU
from controller_runtime.scenario import Scenario
from fmu_plant.build import ensure_fmu
from fmu_plant.variables import read_config

REFERENCE_PATH_POINTS = 400


@dataclass
class RunResult:
    log_path: Path
    status: str  # "completed", "diverged" or "interrupted"
    message: str
    ticks: int
    wall_s: float
    cycles: dict[str, float]
    tasks: dict[str, dict[str, float]]
    log: dict[str, Any]
    scheduler: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return {"completed": 0, "diverged": 3, "interrupted": 130}[self.status]


def default_log_path(scenario_name: str, kind: str = "") -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    suffix = f"-{kind}" if kind else ""
    return Path("logs") / f"{stamp}-{scenario_name}{suffix}.mcap"


def git_revision() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True, timeout=5,
                               cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    rev = out.stdout.strip() or "unknown"
    return rev + ("-dirty" if dirty and rev != "unknown" else "")


def run_metadata(scenario: Scenario, clock: str, scheduler: str, extra: dict[str, str] | None = None) -> dict[str, str]:
    cfg = read_config()
    meta = {"scenario": json.dumps(scenario.resolved()), "scenario_name": scenario.name,
            "acv_cosim_version": __version__, "fmpy_version": fmpy.__version__,
            "fmu_model_version": cfg["MODEL_VERSION"], "fmu_instantiation_token": cfg["INSTANTIATION_TOKEN"],
            "fmi_version": str(scenario.fmu.fmi), "git_revision": git_revision(), "clock": clock,
            "scheduler": scheduler, "tick_fields": ",".join(TICK_FIELDS)}
    meta.update(extra or {})
    return meta


def reference_path(scenario: Scenario) -> list[tuple[float, float]]:
    ref = scenario.build_reference()
    buf = [0.0] * 6
    points = []
    for i in range(REFERENCE_PATH_POINTS + 1):
        ref.sample(scenario.duration * i / REFERENCE_PATH_POINTS, buf)
        points.append((buf[0], buf[1]))
    return points


def check_state(k: int, t: float, out, limits) -> None:
    """Divergence of the plant: a non-finite or runaway state stops the run, naming tick and signal.
    (The fast path is one chained comparison, which NaN fails like any runaway value.)"""
    p, s = limits.max_position, limits.max_speed
    if (abs(out[0]) <= p and abs(out[1]) <= p and abs(out[3]) <= s and abs(out[4]) <= s
            and abs(out[5]) <= limits.max_yaw_rate and abs(out[2]) < math.inf):
        return
    for i, (name, bound) in enumerate((("x", limits.max_position), ("y", limits.max_position),
                                       ("theta", math.inf), ("u", limits.max_speed), ("v", limits.max_speed),
                                       ("r", limits.max_yaw_rate))):
        value = out[i]
        if not math.isfinite(value) or abs(value) > bound:
            raise DivergenceError(f"tick {k} (t = {t:.3f} s): plant state {name} = {value:.6g} "
                                  f"{'is not finite' if not math.isfinite(value) else f'beyond {bound:g}'}")


def check_command(k: int, t: float, thrust: float, delta: float, limits) -> None:
    if abs(thrust) <= limits.max_thrust and abs(delta) < math.inf:
        return
    for name, value, bound in (("thrust", thrust, limits.max_thrust), ("delta", delta, math.inf)):
        if not math.isfinite(value) or abs(value) > bound:
            raise DivergenceError(f"tick {k} (t = {t:.3f} s): command {name} = {value:.6g} "
                                  f"{'is not finite' if not math.isfinite(value) else f'beyond {bound:g}'}")


def run_cosim(scenario: Scenario, out: Path | None = None, realtime: bool = False, progress: bool = False,
              fmu_path: Path | None = None) -> RunResult:
    """Run the closed loop; the log is always finished, whatever ends the run."""
    fmu_path = fmu_path or ensure_fmu(scenario.fmu.fmi)
    log_path = Path(out) if out else default_log_path(scenario.name)
    scheduler = request_realtime_priority() if realtime else "simulated clock: no pacing"
    control_cpu, helper_cpus = pin_control_cpu() if realtime else (None, set())
    if control_cpu is not None:
        scheduler += f", control loop on CPU {control_cpu}, log writer on CPUs {sorted(helper_cpus)}"
    clock = WallClock() if realtime else SimulatedClock()
    controller = scenario.build_controller()
    reference = scenario.build_reference()
    dist = scenario.disturbance
    limits = scenario.divergence
    divider = scenario.divider
    base_dt = 1.0 / scenario.plant_rate
    cycles = scenario.ticks * divider
    plant = PlantFMU(fmu_path, scenario.plant_parameters())
    spec = LogSpec(path=log_path, start_ns=time.time_ns(), tick_period_s=1.0 / scenario.rate,
                   metadata=run_metadata(scenario, "wall" if realtime else "simulated", scheduler),
                   attachments=[(scenario.source_name or f"{scenario.name}.toml", "application/toml",
                                 scenario.source.encode()),
                                (fmu_path.name, "application/zip", fmu_path.read_bytes())],
                   reference_path=reference_path(scenario), progress_total=scenario.ticks if progress else 0,
                   writer_cpus=helper_cpus)
    log = RunLog(spec, realtime=realtime)
    if realtime and not scheduler.startswith("SCHED_FIFO"):
        log.event(0.0, "warning", scheduler)

    state = [0.0] * 6
    ref_buf = [0.0] * 6
    row = log.row
    outputs = plant.read_outputs()
    has_dist = dist.active()
    executive: Executive
    lateness = None

    def control(k: int) -> None:  # read -> update -> write
        t = k * base_dt
        state[:] = outputs[0:6]
        reference.sample(t, ref_buf)
        thrust, delta, d = controller.step(t, state, ref_buf)
        check_command(k // divider, t, thrust, delta, limits)
        if has_dist:
            plant.set_inputs(thrust, delta, dist.F_wu.at(t), dist.F_wv.at(t), dist.M_wr.at(t))
        else:
            plant.set_inputs(thrust, delta)
        row[0] = t
        row[1:7] = state
        row[7], row[8], row[9], row[10] = d.x_d, d.y_d, d.u_d, d.v_d
        row[11], row[12], row[13], row[14] = d.x_e, d.y_e, d.e_u, d.e_v
        row[15], row[16], row[17], row[18] = d.s1, d.s2, thrust, delta

    control_task = Task("controller", control, divider=divider, budget_us=1e6 / scenario.rate)

    def logger(k: int) -> None:
        row[19] = lateness[k] * 1e-3
        row[20] = control_task.last_compute_ns * 1e-3
        log.push()

    def plant_step(k: int) -> None:
        plant.advance_to((k + 1) * base_dt)
        plant.read_outputs()
        check_state(k // divider, (k + 1) * base_dt, outputs, limits)

    tasks = [control_task, Task("logger", logger, divider=divider, budget_us=50.0),
             Task("plant", plant_step, divider=1, budget_us=1e6 * base_dt)]
    executive = Executive(base_dt, tasks, clock, max_cycles=cycles)
    lateness = executive.stats.lateness_ns
    status, message = "completed", ""
    t0 = time.perf_counter()
    try:
        check_state(0, 0.0, outputs, limits)
        executive.run(cycles)
    except KeyboardInterrupt:
        status, message = "interrupted", "interrupted by the user (Ctrl-C); the log is finished"
    except DivergenceError as exc:
        status, message = "diverged", f"diverged: {exc}"
    except FmuError as exc:
        status = "diverged"
        message = f"diverged: tick {(executive.stats.cycles - 1) // divider}: the plant FMU stopped: {exc}"
    except ArithmeticError as exc:  # OverflowError in the controller's powers of a runaway error
        status = "diverged"
        message = f"diverged: tick {(executive.stats.cycles - 1) // divider}: controller arithmetic failed ({exc})"
    finally:
        wall = time.perf_counter() - t0
        if status != "completed":
            t_end = max(0, executive.stats.cycles - 1) * base_dt
            log.event(t_end, "error" if status == "diverged" else "warning", message)
        log_result = log.close()
        plant.close()
    return RunResult(log_path=log_path, status=status, message=message, ticks=control_task.runs, wall_s=wall,
                     cycles=executive.stats.report(), tasks={t.name: t.report() for t in tasks}, log=log_result,
                     scheduler=scheduler)
