"""A fixed-period executive in the style of embedded real-time code (ArduPilot's AP_Scheduler,
ros2_control's controller manager): a task table with rate dividers and time budgets, run
read -> update -> write each cycle against a simulated, a wall or a test clock.

Timekeeping as AP_Scheduler does it: a cycle that starts late by a period or more does not
replay the periods it missed; they are dropped, counted once each, and the run goes on at the
current period (one `skip`, reported to `on_skip`); a task runs at the first cycle at or after
its due cycle. Per-task budget overruns and whole-cycle overruns (all tasks together past the
period) are counted apart. Lateness goes into a fixed histogram, so memory does not grow with
the run. Everything the loop touches is allocated before it starts; the loop does no I/O.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

_now_ns = time.perf_counter_ns


@dataclass
class Task:
    """One entry of the task table: ``fn(cycle)`` is due every ``divider`` cycles; a run longer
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


class Clock(Protocol):
    realtime: bool

    def start(self, period_ns: int) -> None: ...

    def wait(self, deadline_ns: int) -> int:
        """Wait for the deadline (ns after start); return how late the cycle starts [ns]."""
        ...

    def now_ns(self) -> int: ...


class SimulatedClock:
    """As fast as possible: cycle k starts when cycle k-1 ends; lateness is zero by definition."""

    realtime = False

    def start(self, period_ns: int) -> None:
        pass

    def wait(self, deadline_ns: int) -> int:
        return 0

    def now_ns(self) -> int:
        return _now_ns()


class WallClock:
    """Paced on CLOCK_MONOTONIC: sleep until `spin_us` before the deadline, then spin (the
    sleep's wake-up slack is tens of microseconds; the spin removes it)."""

    realtime = True

    def __init__(self, spin_us: float = 200.0) -> None:
        self.spin_ns = int(spin_us * 1e3)
        self.t0 = 0

    def start(self, period_ns: int) -> None:
        self.t0 = _now_ns() + period_ns

    def wait(self, deadline_ns: int) -> int:
        deadline = self.t0 + deadline_ns
        remaining = deadline - _now_ns()
        if remaining > self.spin_ns:
            time.sleep((remaining - self.spin_ns) * 1e-9)
        while _now_ns() < deadline:
            pass
        return _now_ns() - deadline

    def now_ns(self) -> int:
        return _now_ns()


class LatencyHistogram:
    """Counts of lateness in fixed bins: 1 us up to 1 ms, 100 us up to 100 ms, 10 ms up to 10 s,
    then one overflow bin. Percentiles come out at the bin's upper edge; the maximum is exact."""

    EDGES_US = ((1_000, 1), (100_000, 100), (10_000_000, 10_000))

    def __init__(self) -> None:
        self.counts = np.zeros(1000 + 990 + 990 + 1, dtype=np.int64)
        self.max_ns = 0
        self.n = 0

    @staticmethod
    def index(late_ns: int) -> int:
        us = late_ns // 1000
        if us < 1_000:
            return max(us, 0)
        if us < 100_000:
            return 1000 + (us - 1_000) // 100
        if us < 10_000_000:
            return 1990 + (us - 100_000) // 10_000
        return 2980

    def add(self, late_ns: int) -> None:
        self.counts[self.index(late_ns)] += 1
        self.n += 1
        if late_ns > self.max_ns:
            self.max_ns = late_ns

    @staticmethod
    def upper_us(i: int) -> float:
        if i < 1000:
            return float(i + 1)
        if i < 1990:
            return 1_000.0 + (i - 999) * 100.0
        if i < 2980:
            return 100_000.0 + (i - 1989) * 10_000.0
        return math.inf

    def percentile_us(self, q: float) -> float:
        if self.n == 0:
            return 0.0
        rank = math.ceil(q / 100.0 * self.n)
        i = int(np.searchsorted(np.cumsum(self.counts), max(rank, 1)))
        return min(self.upper_us(i), self.max_ns / 1e3)


@dataclass
class CycleStats:
    cycles: int = 0  # cycles that ran
    missed: int = 0  # periods dropped by skips, each counted once
    skips: int = 0  # late starts that dropped periods
    cycle_overruns: int = 0  # cycles whose tasks together took longer than the period
    last_lateness_ns: int = 0  # lateness of the newest cycle's start (the stall, after a skip)

    def __post_init__(self) -> None:
        self.histogram = LatencyHistogram()

    def report(self) -> dict[str, float]:
        h = self.histogram
        return {"cycles": self.cycles, "missed_cycles": self.missed, "skips": self.skips,
                "cycle_overruns": self.cycle_overruns, "lateness_p50_us": h.percentile_us(50),
                "lateness_p99_us": h.percentile_us(99), "lateness_max_us": h.max_ns / 1e3}


class Executive:
    """Runs the task table at a fixed period until `cycles` are done or `stop()` is called."""

    def __init__(self, period_s: float, tasks: list[Task], clock: Clock,
                 on_skip: Callable[[int, int, int], None] | None = None) -> None:
        """`native`, set by the caller, takes the simulated clock's cycles (runtime.native_loop)."""
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period must be > 0 s, got {period_s}")
        self.period_ns = max(1, round(period_s * 1e9))
        self.tasks = tasks
        self.clock = clock
        self.on_skip = on_skip  # (cycle run, periods dropped, lateness ns)
        self.stats = CycleStats()
        self.cycle = 0  # the cycle running now (its time is cycle * period)
        self._stop = False
        self.native = None

    def stop(self) -> None:
        self._stop = True

    def run(self, cycles: int) -> int:
        """Run cycles 0 .. cycles-1 (fewer after a stop); returns the cycles that ran. Exceptions
        from tasks propagate, after the counters are updated, so the caller can finish its log."""
        gc_was_enabled = gc.isenabled()
        gc.freeze()  # everything allocated so far is never scanned again
        gc.disable()  # no collector pauses inside the loop; what the loop allocates is freed by refcount
        self.clock.start(self.period_ns)
        try:
            if self.native is not None and not self.clock.realtime:
                return self.native.run(self, cycles)
            return self._loop(cycles)
        finally:
            if gc_was_enabled:
                gc.enable()
            gc.unfreeze()

    def _loop(self, cycles: int, k: int = 0) -> int:
        """Cycles k .. cycles-1; a task is due at its divider's next multiple from k."""
        tasks, clock, stats, period = self.tasks, self.clock, self.stats, self.period_ns
        hist = stats.histogram
        realtime = clock.realtime
        due = [-(-k // t.divider) * t.divider for t in tasks]
        budgets = [t.budget_us * 1e3 for t in tasks]
        while k < cycles and not self._stop:
            late = clock.wait(k * period)
            if late >= period:  # started a period or more late: drop the missed periods
                missed = min(late // period, cycles - 1 - k)
                if missed > 0:
                    k += missed
                    stats.missed += missed
                    stats.skips += 1
                    if self.on_skip is not None:
                        self.on_skip(k, missed, late)
            if realtime:
                hist.add(late)
            stats.last_lateness_ns = late
            self.cycle = k
            start = t0 = _now_ns()
            for i, task in enumerate(tasks):
                if k < due[i]:
                    continue
                due[i] = (k // task.divider + 1) * task.divider
                task.fn(k)
                t1 = _now_ns()  # one clock read per task: its end is the next one's start
                dt = t1 - t0
                t0 = t1
                task.runs += 1
                task.last_compute_ns = dt
                task.compute_ns_total += dt
                if dt > task.compute_ns_max:
                    task.compute_ns_max = dt
                if dt > budgets[i]:
                    task.overruns += 1
            if t0 - start > period:
                stats.cycle_overruns += 1
            stats.cycles += 1
            k += 1
        return stats.cycles
