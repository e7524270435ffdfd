"""The co-simulation run (`acv sim`, and each run of `acv sweep`): the plant FMU, the controller
and the logger as tasks of the fixed-period executive. Each control tick reads the plant's
outputs, updates the controller and writes its commands to the FMU (read -> update -> write);
the plant task advances the FMU one base period; the logger task publishes the tick. The log
is always finished, whatever ends the run, and carries the run's result (`acv.result`)."""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller_runtime.errors import DivergenceError
from controller_runtime.exit_status import RUN_STATUS, ExitStatus
from controller_runtime.log.messages import COMPUTE, LATENESS
from controller_runtime.log.metrics import MetricsSink
from controller_runtime.log.writer import LogSpec, LogWriteError, RunLog
from controller_runtime.runtime.closed_loop import ClosedLoop, check_state
from controller_runtime.runtime.executive import Executive, SimulatedClock, Task, WallClock
from controller_runtime.runtime.metadata import default_log_path, reference_path, run_metadata
from controller_runtime.runtime.native_loop import native_cycles
from controller_runtime.runtime.planner import PlannerProcess, planner_for
from controller_runtime.runtime.plant_fmu import FmuError, PlantFMU
from controller_runtime.runtime.plants import open_plant, plant_fmu_path
from controller_runtime.runtime.realtime import control_cpu_split, realtime_settings
from controller_runtime.runtime.stop_signals import stop_of
from controller_runtime.scenario import Scenario

EXIT_CODES = {s: RUN_STATUS[s] for s in ("completed", "failed", "diverged", "plant_failed", "log_failed",
                                         "interrupted", "terminated", "hung_up")}  # what acv sim ends with
MAX_SKIP_EVENTS = 1000


@dataclass
class RunResult:
    log_path: Path | None
    status: str  # completed, diverged, log_failed, interrupted / terminated / hung_up (a stop signal)
    message: str
    ticks: int
    wall_s: float
    result: dict[str, Any] = field(default_factory=dict)  # acv.result: timing, counts, tracking metrics
    scheduler: str = ""

    @property
    def exit_code(self) -> ExitStatus:
        return EXIT_CODES[self.status]


def _spec(scenario: Scenario, fmu_path: Path, log_path: Path, realtime: bool, progress: bool,
          writer_cpus: set[int], live: tuple[str, int] | None = None) -> LogSpec:
    return LogSpec(path=log_path, start_ns=time.time_ns(),
                   metadata=run_metadata(scenario, "wall" if realtime else "simulated",
                                         "wall clock" if realtime else "simulated clock: no pacing"),
                   attachments=[(scenario.source_name or f"{scenario.name}.toml", "application/toml",
                                 scenario.source.encode()),
                                (fmu_path.name, "application/zip", fmu_path.read_bytes())],
                   reference_path=reference_path(scenario), progress_total=scenario.ticks if progress else 0,
                   writer_cpus=writer_cpus, live=live)


def run_cosim(scenario: Scenario, out: Path | None = None, realtime: bool = False, progress: bool = False,
              fmu_path: Path | None = None, log: bool = True, live: tuple[str, int] | None = None) -> RunResult:
    """Run the closed loop. With log=False nothing is written: the metrics are kept in memory.
    With live = (host, port) the log's writer also serves it over Foxglove's protocol (log.live)."""
    fmu_path = fmu_path or plant_fmu_path(scenario)
    log_path = Path(out) if out else default_log_path(scenario.name)
    plant = open_plant(scenario, fmu_path)
    try:
        sink = RunLog(_spec(scenario, fmu_path, log_path, realtime, progress, control_cpu_split()[1], live),
                      realtime=realtime) if log else MetricsSink()
    except BaseException:
        plant.close()
        raise
    status, message, executive, loop, wall, rt_note, planner = "completed", "", None, None, 0.0, "", None
    try:
        planner = planner_for(scenario, list(plant.read_outputs()[0:6])) if realtime else None
        if planner is not None:  # the NMPC's solves beside the loop, its first plan out before the loop starts
            planner.wait_ready()
        with realtime_settings(realtime) as rt:
            rt_note = rt.description
            if realtime and not rt.fifo:
                sink.event(0.0, "warning", rt.description)
            executive, loop = _executive(scenario, plant, sink, realtime, planner)
            t0 = time.perf_counter()
            try:
                check_state(0, 0.0, plant.read_outputs(), scenario.divergence)
                executive.run(scenario.ticks * scenario.divider)
            finally:
                wall = time.perf_counter() - t0
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP (runtime.stop_signals)
        stop = stop_of(exc)
        status, message = stop.status, f"{stop.description}; the log is finished"
    except DivergenceError as exc:
        status, message = "diverged", f"diverged: {exc}{_after_skips(executive)}"
    except FmuError as exc:  # the FMU's failure, in its own words
        tick = (executive.cycle // scenario.divider) if executive else 0
        status, message = "plant_failed", f"the plant FMU failed at tick {tick}: {exc}"
    except LogWriteError as exc:
        status, message = "log_failed", str(exc)
    except Exception as exc:  # a bug: the run still ends, the log finished and its writer gone, the error named
        where = traceback.extract_tb(exc.__traceback__)[-1]
        status, message = "failed", (f"{type(exc).__name__}: {exc} (at {Path(where.filename).name}:{where.lineno}); "
                                     "the log is finished")
    finally:
        plant.close()
        if planner is not None:
            planner.close()
    base_dt = 1.0 / scenario.plant_rate
    ticks = next(t.runs for t in executive.tasks if t.name == "controller") if executive else 0
    if status != "completed" and status != "log_failed":
        t_end = executive.cycle * base_dt if executive else 0.0
        sink.event(t_end, "error" if status in ("diverged", "failed", "plant_failed") else "warning", message)
    stats = executive.stats.report() if executive else {}
    control_result = {"status": status, "message": message, "ticks": ticks, "wall_s": wall, "scheduler": rt_note,
                      "tick_loop": executive.tick_loop if executive else "",
                      **stats, "overruns": {t.name: t.overruns for t in executive.tasks} if executive else {}}
    if executive:
        control_result.update(loop.controller.report())  # the NMPC's solves: count, failures, time
    result = sink.close(control_result)
    if result.get("error") and status in ("completed", "log_failed"):  # the writer's own words: disk full, ...
        status = "log_failed"
        message = f"{result['error']}; what reached the disk before is kept (acv replay {log_path} reads it)"
    return RunResult(log_path=log_path if log else None, status=status, message=message, ticks=ticks, wall_s=wall,
                     result=result, scheduler=rt_note)


def _after_skips(executive: Executive | None) -> str:
    """What a wall-clock run's dropped periods had to do with a divergence: the plant went on
    under a held command over each missed deadline, which a stiff controller may not survive."""
    stats = executive.stats if executive else None
    if not stats or not stats.skips:
        return ""
    periods, starts = "s" if stats.missed > 1 else "", "s" if stats.skips > 1 else ""
    return (f"; before it the wall clock dropped {stats.missed} period{periods} in {stats.skips} late start{starts} "
            f"(the worst {stats.histogram.max_ns / 1e6:.1f} ms late), the command held over each: the machine did "
            "not keep the loop's deadlines")


def _executive(scenario: Scenario, plant: PlantFMU, sink, realtime: bool,
               planner: PlannerProcess | None = None) -> tuple[Executive, ClosedLoop]:
    loop = ClosedLoop(scenario)
    if planner is not None:
        loop.controller.planner = planner
    signals = scenario.disturbance.signals()
    has_dist = scenario.disturbance.active()
    divider = scenario.divider
    base_dt = 1.0 / scenario.plant_rate
    limits = scenario.divergence
    outputs = plant.read_outputs()
    row = sink.row
    f_wu, f_wv, m_wr = signals

    def control(k: int) -> None:  # read -> update -> write
        t = k * base_dt
        thrust, delta, d = loop.command(k // divider, t, outputs[0:6])
        if has_dist:
            plant.set_inputs(thrust, delta, f_wu.at(t), f_wv.at(t), m_wr.at(t))
        else:
            plant.set_inputs(thrust, delta)
        loop.fill_row(row, t, d, thrust, delta)

    control_task = Task("controller", control, divider=divider, budget_us=1e6 / scenario.rate)

    def logger(k: int) -> None:
        row[LATENESS] = executive.stats.last_lateness_ns * 1e-3
        row[COMPUTE] = control_task.last_compute_ns * 1e-3
        sink.push()
        if k & 0x3FF == 0:
            sink.check()

    def plant_step(k: int) -> None:
        plant.advance_to((k + 1) * base_dt)
        plant.read_outputs()
        check_state(k // divider, (k + 1) * base_dt, outputs, limits)

    skips_logged = [0]

    def on_skip(k: int, missed: int, late_ns: int) -> None:
        if skips_logged[0] < MAX_SKIP_EVENTS:
            sink.event(k * base_dt, "warning", f"cycle {k} started {late_ns / 1e6:.3f} ms late: {missed} "
                                               f"period{'s' if missed > 1 else ''} dropped")
        skips_logged[0] += 1

    tasks = [control_task, Task("logger", logger, divider=divider, budget_us=50.0),
             Task("plant", plant_step, divider=1, budget_us=1e6 * base_dt)]
    plan_period = getattr(loop.controller, "plan_period", None)
    if plan_period and planner is None:  # the NMPC on the simulated clock: its solve a task before the control tick

        def plan(k: int) -> None:
            loop.plan(k // divider, k * base_dt, outputs[0:6])

        tasks.insert(0, Task(loop.controller.name, plan, divider=round(plan_period * scenario.plant_rate),
                             budget_us=1e6 * plan_period))
    executive = Executive(base_dt, tasks, WallClock() if realtime else SimulatedClock(), on_skip=on_skip)
    executive.tick_loop = "Python: the wall clock"
    if not realtime:
        executive.native, why = native_cycles(loop, plant, sink, tasks, scenario, executive.period_ns)
        executive.tick_loop = "C (controller_runtime/native)" if executive.native else f"Python: {why}"
    return executive, loop
