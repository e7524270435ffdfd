"""The NMPC's planner beside the control task on the wall clock, as flight stacks run slow work
beside the fast loop (PX4's work queues, ArduPilot's slower threads).

It is a process, not a thread: CasADi's solver holds the GIL for the whole solve (26-123 ms on
average, the built-in scenarios), so a thread would stop the control task as surely as solving in
it. The process runs under the normal scheduler at nice 19, off the control loop's CPU. Each
control tick writes the state and the command it flies into a state box; the planner solves once an interval
from the newest state (control.nmpc.NMPC.plan, the plan starting plan_budget later) and writes the
plan into a slot. Neither side waits for the other:

- the slot is double-buffered with a sequence number: the planner fills the buffer the control
  task is not pointed at, then publishes it; the control task copies the published one and keeps
  it only if the sequence did not move meanwhile (a torn copy is dropped, the last plan kept);
- the state box is a sequence lock: a read that overlaps a write is dropped and read again on the
  planner's next poll.

The plan's first solve, from the initial state, is done before the run starts. Counters (solves,
overruns of the budget, solve times) live beside the slot and are read when the run ends."""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import signal
import time
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from controller_runtime.control.nmpc import Plan
from controller_runtime.runtime.realtime import control_cpu_split

COUNTERS = ("solves", "failures", "iterations_max", "rescues", "solve_ns_total", "solve_ns_max", "overruns", "ready",
            "failed")
STATE = 1 + 1 + 6 + 2  # seq, t, x, command
POLL_S = 5e-4
NICE = 19  # the lowest priority: the planner takes what the control task, the autopilot and its physics leave
START_TIMEOUT_S = 120.0


def counters_of(shm: shared_memory.SharedMemory) -> np.ndarray:
    """The counters of a slot's memory, wherever its plans' size is not known yet."""
    return np.ndarray((len(COUNTERS),), dtype=np.float64, buffer=shm.buf, offset=2 * 8)


class PlanSlot:
    """[seq, published buffer] + two buffers of [t, ready, X, U] + the counters, in shared memory."""

    HEAD = 2 + len(COUNTERS)  # seq, published buffer, then the counters: the same for every n

    def __init__(self, n: int, shm: shared_memory.SharedMemory) -> None:
        self.n, self.shm = n, shm
        size = self.buffer_words(n)
        whole = np.ndarray((self.words(n),), dtype=np.float64, buffer=shm.buf)
        self.head, self.counters = whole[:2], counters_of(shm)
        body = whole[self.HEAD:self.HEAD + 2 * size]
        self.buffers = (body[:size], body[size:])
        self.state = whole[self.HEAD + 2 * size:]
        self._seen, self._plan = -1.0, None

    @staticmethod
    def buffer_words(n: int) -> int:
        """One plan: t, ready, X (6 x n+1), U (2 x n)."""
        return 2 + 6 * (n + 1) + 2 * n

    @classmethod
    def words(cls, n: int) -> int:
        return cls.HEAD + 2 * cls.buffer_words(n) + STATE

    def publish(self, plan: Plan) -> None:
        """The planner's side: fill the other buffer, then point at it."""
        w = 1 - int(self.head[1])
        b = self.buffers[w]
        b[0], b[1] = plan.t, plan.ready
        b[2:2 + 6 * (self.n + 1)] = plan.X.ravel()
        b[2 + 6 * (self.n + 1):] = plan.U.ravel()
        self.head[1] = w
        self.head[0] += 1.0

    def latest(self, now: float) -> Plan | None:
        """The control task's side: the newest whole plan, never waiting (the last one when the
        copy was torn); `now` is when it was first seen, for the late count."""
        seq = float(self.head[0])
        if seq == self._seen:
            return self._plan
        b = self.buffers[int(self.head[1])].copy()
        if float(self.head[0]) != seq:  # published again while copying: that buffer may be half new
            return self._plan
        k = 2 + 6 * (self.n + 1)
        plan = Plan(float(b[0]), float(b[1]), b[2:k].reshape(6, self.n + 1), b[k:].reshape(2, self.n))
        plan.arrived = now
        self._seen, self._plan = seq, plan
        return plan

    def write_state(self, t: float, x, command) -> None:
        s = self.state
        s[0] += 1.0  # odd: being written
        s[1] = t
        s[2:8] = x
        s[8], s[9] = command
        s[0] += 1.0

    def read_state(self) -> tuple[float, np.ndarray, tuple[float, float]] | None:
        s = self.state
        seq = float(s[0])
        if seq % 2.0:
            return None
        t, x, cmd = float(s[1]), s[2:8].copy(), (float(s[8]), float(s[9]))
        return (t, x, cmd) if float(s[0]) == seq and seq > 0 else None


def _serve(scenario: Any, name: str, helper_cpus: set[int]) -> None:
    """The planner process: build the NMPC, plan from each new interval's state, publish."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run's stop comes from the parent
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.nice(NICE)
        if helper_cpus:
            os.sched_setaffinity(0, helper_cpus)
    shm = shared_memory.SharedMemory(name=name)
    c, slot = counters_of(shm), None
    try:
        ctrl = scenario.build_controller()
        slot = PlanSlot(ctrl.n, shm)
        budget_ns = ctrl.params.plan_budget * 1e9
        due = -math.inf
        while c[COUNTERS.index("failed")] == 0.0:
            got = slot.read_state()
            if got is None or got[0] < due - 1e-9:
                if c[COUNTERS.index("ready")] < 0:  # the parent asked it to stop
                    break
                time.sleep(POLL_S)
                continue
            t, x, command = got
            ctrl.command = command  # what is flown now: the prediction over the budget starts from it
            t0 = time.perf_counter_ns()
            ctrl.plan(t, x)
            spent = time.perf_counter_ns() - t0
            slot.publish(ctrl.pending)
            for key, value in (("solves", ctrl.solves), ("failures", ctrl.failures), ("rescues", ctrl.rescues),
                               ("iterations_max", ctrl.iterations_max), ("solve_ns_total", ctrl.solve_ns_total),
                               ("solve_ns_max", ctrl.solve_ns_max)):
                c[COUNTERS.index(key)] = value
            c[COUNTERS.index("overruns")] += spent > budget_ns
            if c[COUNTERS.index("ready")] == 0.0:
                c[COUNTERS.index("ready")] = 1.0  # the first plan, from the initial state, is out
            due = t + ctrl.params.interval
    except BaseException:
        c[COUNTERS.index("failed")] = 1.0
        raise
    finally:
        c = slot = None  # no view of the memory may outlive it
        shm.close()


def planner_for(scenario: Any, initial_state) -> PlannerProcess | None:
    """The planner process of a wall-clock run whose controller plans (the NMPC), started; None
    for the others."""
    return PlannerProcess(scenario, initial_state) if scenario.controller_type == "nmpc" else None


class PlannerProcess:
    """The planner of one wall-clock run: started as early as the run knows its scenario (its
    solver is built meanwhile), waited for (`wait_ready`: its first plan solved) before the loop,
    closed after it. `latest(t)`, `was_late(plan)` and `publish_state` are the control task's."""

    def __init__(self, scenario: Any, initial_state, command=(0.0, 0.0)) -> None:
        n = scenario.config.controller.intervals
        self.shm = shared_memory.SharedMemory(create=True, size=8 * PlanSlot.words(n))
        np.ndarray((PlanSlot.words(n),), dtype=np.float64, buffer=self.shm.buf)[:] = 0.0
        self.slot = PlanSlot(n, self.shm)
        self.slot.write_state(0.0, initial_state, command)
        self._final: dict[str, float] | None = None
        ctx = mp.get_context("spawn")
        self.process = ctx.Process(target=_serve, args=(scenario, self.shm.name, control_cpu_split()[1]),
                                   name="acv-planner", daemon=True)
        self.process.start()
        self.started = time.monotonic()

    def wait_ready(self) -> None:
        """Until the first plan, from the initial state, is out (the solver built meanwhile)."""
        c = self.slot.counters
        while c[COUNTERS.index("ready")] != 1.0:
            if (c[COUNTERS.index("failed")] or not self.process.is_alive()
                    or time.monotonic() > self.started + START_TIMEOUT_S):
                self.close()
                raise RuntimeError("the NMPC's planner process did not start (its error is printed above)")
            time.sleep(0.01)

    def publish_state(self, t: float, x, command) -> None:
        self.slot.write_state(t, x, command)

    def latest(self, now: float) -> Plan | None:
        return self.slot.latest(now)

    def was_late(self, plan: Plan) -> bool:
        """Seen by the control task after the time it was due to be flown (a control period of slack)."""
        return plan.arrived > plan.ready + 1e-3

    def counts(self) -> dict[str, float]:
        if self._final is not None:
            return self._final
        return {k: float(v) for k, v in zip(COUNTERS, self.slot.counters, strict=True)}

    def close(self) -> None:
        if self._final is not None:
            return
        self.slot.counters[COUNTERS.index("ready")] = -1.0  # stop
        self._final = {k: float(v) for k, v in zip(COUNTERS, self.slot.counters, strict=True)}
        self.process.join(timeout=5.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5.0)
        self.slot = None  # its arrays view the memory unlinked below
        with contextlib.suppress(Exception):
            self.shm.close()
        with contextlib.suppress(FileNotFoundError):
            self.shm.unlink()
