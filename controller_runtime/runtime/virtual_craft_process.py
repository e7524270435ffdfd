"""The virtual craft of a wall-clock run computed beside its start-up (docs/vehicle_controller.md,
the virtual craft): where a scenario's controller feeds one forward and no earlier run left it on
disk, a process of its own flies it into the disk cache (control.virtual_craft) while the HIL
bridge connects and checks the vehicle; the bridge builds its closed loop from the cache once the
process is done, before it arms. A process, not a thread: CasADi's solver holds the GIL."""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable
from typing import Any

from controller_runtime.control.virtual_craft import NotKept, only_kept
from controller_runtime.runtime.closed_loop import ClosedLoop

Bound = tuple[float, float] | None  # the (T_max, delta_max) of the link that carries the commands
TIMEOUT_S = 600.0  # the longest a virtual craft may take; the schema's longest run takes a few minutes


def closed_loop_or_craft(scenario: Any, bound: Bound) -> tuple[ClosedLoop | None, CraftProcess | None]:
    """The scenario's closed loop at once where nothing is left to compute; else None and the
    process computing its virtual craft (started)."""
    with only_kept():
        try:
            return ClosedLoop(scenario, bound=bound), None
        except NotKept:
            return None, CraftProcess(scenario, bound)


def _compute(scenario: Any, bound: Bound) -> None:
    ClosedLoop(scenario, bound=bound)  # builds the controller, which flies the craft and stores it on disk


class CraftProcess:
    """One virtual craft being computed; `wait` until it is on disk, `close` whatever happened."""

    def __init__(self, scenario: Any, bound: Bound) -> None:
        self.started = time.monotonic()
        self.process = mp.get_context("spawn").Process(target=_compute, args=(scenario, bound),
                                                       name="acv-virtual-craft", daemon=True)
        self.process.start()

    def done(self) -> bool:
        return not self.process.is_alive()

    def wait(self, idle: Callable[[float, Callable[[], bool]], object]) -> tuple[float, float]:
        """Until the craft is on disk; `idle(seconds, until)` runs meanwhile (a link's pump). The
        seconds it took since the start, and how many of them were waited for here; RuntimeError
        where the process failed."""
        waiting, deadline = time.monotonic(), self.started + TIMEOUT_S
        while not self.done():
            if time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"the virtual craft was not computed within {TIMEOUT_S:g} s")
            idle(0.5, self.done)
        self.process.join()
        if self.process.exitcode != 0:
            raise RuntimeError(f"computing the virtual craft failed (its process's exit code {self.process.exitcode})")
        now = time.monotonic()
        return now - self.started, now - waiting

    def close(self) -> None:
        if self.process.is_alive():
            self.process.terminate()
        self.process.join(5.0)
