"""A flag shared with a forked helper process, without a lock. A multiprocessing.Event takes a
semaphore shared by every process that reads or sets it: a helper killed (SIGKILL, the OOM
killer) while it polled its stop Event leaves that semaphore taken, and the launcher's next
`set()` blocks forever, with the log never finished (seen: `acv sitl --autopilot px4` hung after
its physics was killed). One byte of shared memory, written by one side and read by the other,
cannot be left locked."""

from __future__ import annotations

import ctypes
import time
from typing import Any


class SharedFlag:
    def __init__(self, ctx: Any) -> None:
        self._value = ctx.RawValue(ctypes.c_bool, False)

    def set(self) -> None:
        self._value.value = True

    def is_set(self) -> bool:
        return self._value.value

    def wait(self, timeout: float, poll_s: float = 0.005) -> bool:
        """True once set, False after `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while not self._value.value:
            if time.monotonic() >= deadline:
                return False
            time.sleep(poll_s)
        return True
