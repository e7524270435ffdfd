"""The control process's real-time settings for a wall-clock run, and their undoing: SCHED_FIFO
(when allowed), the control loop pinned to one CPU (helpers keep the others), and a short GIL
switch interval. `realtime_settings()` restores what it changed when the run ends, however it
ends. Helper processes (the log writer) are started before it and run at normal priority."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field

FIFO_PRIORITY = 50
SWITCH_INTERVAL_S = 2e-4  # bounds how long another thread can hold the GIL


def control_cpu_split() -> tuple[int | None, set[int]]:
    """(the CPU for the control loop, the CPUs left for helpers): the last allowed CPU, when
    there are two or more."""
    if not hasattr(os, "sched_getaffinity"):
        return None, set()
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None, set()
    return cpus[-1], set(cpus[:-1])


@dataclass
class RealtimeSettings:
    description: str = "simulated clock: no pacing"
    control_cpu: int | None = None
    helper_cpus: set[int] = field(default_factory=set)
    fifo: bool = False


@contextlib.contextmanager
def realtime_settings(enabled: bool, priority: int = FIFO_PRIORITY, pin: bool = True) -> Iterator[RealtimeSettings]:
    """Apply the settings for a wall-clock loop (when `enabled`) and restore them afterwards;
    pin=False leaves the CPU to the kernel (a second real-time loop beside a pinned one)."""
    if not enabled:
        yield RealtimeSettings()
        return
    saved_switch = sys.getswitchinterval()
    saved_affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    saved_policy = os.sched_getscheduler(0) if hasattr(os, "sched_getscheduler") else None
    saved_param = os.sched_getparam(0) if hasattr(os, "sched_getparam") else None
    settings = RealtimeSettings(description="")
    try:
        if saved_policy is None:
            settings.description = "SCHED_FIFO unavailable on this platform: running under the normal scheduler"
        else:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                settings.fifo = True
                settings.description = f"SCHED_FIFO {priority}"
            except OSError as exc:
                settings.description = (f"SCHED_FIFO {priority} refused ({exc.strerror or exc}): running under "
                                        "the normal scheduler")
        settings.control_cpu, settings.helper_cpus = control_cpu_split() if pin else (None, set())
        if settings.control_cpu is not None:
            os.sched_setaffinity(0, {settings.control_cpu})
            settings.description += f", control loop on CPU {settings.control_cpu}"
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        yield settings
    finally:
        sys.setswitchinterval(saved_switch)
        if saved_policy is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, saved_policy, saved_param)
        if saved_affinity is not None:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(0, saved_affinity)
