"""Stops the autopilot the moment its physics process ends unasked. PX4 SITL without its
simulator is no autopilot any more, and worse: its simulator_mavlink receive thread (`sim_rcv`,
SCHED_FIFO 99 when PX4 runs as root) then spins on the closed socket, 100 % of a CPU until PX4 is
stopped (measured with `ps -eLo cls,rtprio,pcpu`), which starves every lower-priority real-time
loop on that CPU, ours and any other run's. A thread of the launcher's waits on the physics
process's sentinel (no polling) and kills the autopilot's process group at once."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
from multiprocessing.connection import wait


class PhysicsWatch:
    """Started before the bridge's real-time settings (its thread keeps the normal scheduler).
    `autopilot` is set once the autopilot runs; close() before stopping things in order."""

    def __init__(self, physics, name: str) -> None:
        self.physics, self.name = physics, name
        self.autopilot: subprocess.Popen | None = None
        self.message = ""  # set when the physics ended unasked: what happened, for the log and the user
        self._closing = False
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._watch, name="acv-physics-watch", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        ended = self.physics.sentinel in wait([self.physics.sentinel, self._wake_r])
        if not ended or self._closing:
            return
        proc, what = self.autopilot, "nothing to stop yet"
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)  # frozen without its clock: it would not stop on a signal
            what = (f"{self.name} killed at once (without its physics it flies on nothing, and PX4 then spins a "
                    "CPU at real-time priority)")
        # the sentinel fires when the child's pipes close, a moment before it can be reaped: wait for its exit code
        self.physics.join(timeout=2.0)
        self.message = f"the physics process ended unasked (exit code {self.physics.exitcode}): {what}"

    def close(self) -> str:
        """Stop watching (the launcher now stops things itself); what happened, '' if nothing."""
        self._closing = True
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"\0")
        self._thread.join(timeout=5)
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        return self.message
