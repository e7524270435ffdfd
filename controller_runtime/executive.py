"""A fixed-period executive in the style of embedded real-time code (ArduPilot's AP_Scheduler,
ros2_control's controller manager): a task table with rate dividers and time budgets, run
read -> update -> write each cycle against a simulated or a wall clock, with lateness, compute
time, overruns and missed cycles counted and reported, never hidden.

Everything the loop touches is allocated before it starts; the loop itself does no I/O.
"""

from __future__ import annotations

import gc
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

_now_ns = time.perf_counter_ns


@dataclass
class Task:
    """One entry of the task table: ``fn(cycle)`` runs every ``divider`` cycles; a run longer
    than ``budget_us`` counts as an overrun."""

    name: str
    fn: Callable[[int], None]
    divider: int = 1
    budget_us: float = math.inf
    runs: int = 0
    overruns: int = 0
    compute_ns_total: int = 0
    compute_ns_max: int = 0
    last_compute_ns: int = 0

    def report(self) -> dict[str, float]:
        mean = self.compute_ns_total / self.runs / 1e3 if self.runs else 0.0
        return {"runs": self.runs, "overruns": self.overruns, "compute_mean_us": mean,
                "compute_max_us": self.compute_ns_max / 1e3, "budget_us": self.budget_us}


class SimulatedClock:
    """As fast as possible: cycle k starts when cycle k-1 ends; lateness is zero by definition."""

    realtime = False

    def start(self, period_ns: int) -> None:
        self.period_ns = period_ns

    def wait(self, cycle: int) -> int:
        return 0


class WallClock:
    """Paced on CLOCK_MONOTONIC: sleep until `spin_us` before the deadline, then spin (the
    sleep's wake-up slack is tens of microseconds; the spin removes it)."""

    realtime = True

    def __init__(self, spin_us: float = 200.0) -> None:
        self.spin_ns = int(spin_us * 1e3)
        self.scheduler_note = ""

    def start(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.t0 = _now_ns() + period_ns

    def wait(self, cycle: int) -> int:
        deadline = self.t0 + cycle * self.period_ns
        remaining = deadline - _now_ns()
        if remaining > self.spin_ns:
            time.sleep((remaining - self.spin_ns) * 1e-9)
        while _now_ns() < deadline:
            pass
        return _now_ns() - deadline


def request_realtime_priority(priority: int = 50) -> str:
    """Ask for SCHED_FIFO; returns what was obtained, for the run's report and log."""
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO unavailable on this platform: running under the normal scheduler"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        return f"SCHED_FIFO {priority} refused ({exc.strerror or exc}): running under the normal scheduler"
    return f"SCHED_FIFO {priority}"


def pin_control_cpu() -> tuple[int | None, set[int]]:
    """Pin this process to the last allowed CPU; returns it and the CPUs left for helpers."""
    if not hasattr(os, "sched_getaffinity"):
        return None, set()
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None, set()
    os.sched_setaffinity(0, {cpus[-1]})
    return cpus[-1], set(cpus[:-1])


@dataclass
class CycleStats:
    """Lateness of every cycle start (preallocated), and the cycles missed entirely."""

    period_ns: int
    capacity: int
    lateness_ns: np.ndarray = field(init=False)
    cycles: int = 0
    missed: int = 0

    def __post_init__(self) -> None:
        self.lateness_ns = np.zeros(self.capacity, dtype=np.int64)
        self.lateness_ns.fill(0)  # touch every page now, not on the loop's first pass

    def report(self) -> dict[str, float]:
        lat = self.lateness_ns[: min(self.cycles, self.capacity)] / 1e3
        if lat.size == 0:
            return {"cycles": 0, "missed_cycles": 0, "lateness_p50_us": 0.0, "lateness_p99_us": 0.0,
                    "lateness_max_us": 0.0}
        return {"cycles": self.cycles, "missed_cycles": self.missed,
                "lateness_p50_us": float(np.percentile(lat, 50)), "lateness_p99_us": float(np.percentile(lat, 99)),
                "lateness_max_us": float(lat.max())}


class Executive:
    """Runs the task table at a fixed period until `cycles` are done or `stop()` is called."""

    def __init__(self, period_s: float, tasks: list[Task], clock: SimulatedClock | WallClock,
                 max_cycles: int) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period must be > 0 s, got {period_s}")
        self.period_ns = round(period_s * 1e9)
        self.tasks = tasks
        self.clock = clock
        self.stats = CycleStats(self.period_ns, max_cycles)
        self._stop = False

    def stop(self) -> None:
        self._stop = True

    def run(self, cycles: int) -> int:
        """Run up to `cycles` cycles; returns how many ran. Exceptions from tasks propagate
        (after the cycle counters are updated) so the caller can finish its log."""
        gc_was_enabled = gc.isenabled()
        gc.freeze()  # everything allocated so far is never scanned again
        gc.disable()  # no collector pauses inside the loop; what the loop allocates is freed by refcount
        if self.clock.realtime:
            sys.setswitchinterval(2e-4)  # bound how long another thread can hold the GIL
        self.clock.start(self.period_ns)
        try:
            return self._loop(cycles)
        finally:
            if gc_was_enabled:
                gc.enable()
            gc.unfreeze()

    def _loop(self, cycles: int) -> int:
        tasks = self.tasks
        clock = self.clock
        stats = self.stats
        lateness = stats.lateness_ns
        period = self.period_ns
        cap = stats.capacity
        k = 0
        while k < cycles and not self._stop:
            late = clock.wait(k)
            if k < cap:
                lateness[k] = late
            if late > period:
                stats.missed += late // period
            stats.cycles = k + 1
            for task in tasks:
                if k % task.divider:
                    continue
                t0 = _now_ns()
                task.fn(k)
                dt = _now_ns() - t0
                task.runs += 1
                task.last_compute_ns = dt
                task.compute_ns_total += dt
                if dt > task.compute_ns_max:
                    task.compute_ns_max = dt
                if dt > task.budget_us * 1e3:
                    task.overruns += 1
            k += 1
        return k
