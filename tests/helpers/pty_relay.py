"""Two pseudo-terminals joined as a serial wire of a given baud rate, for the serial-link tests.

A pseudo-terminal has no baud rate (the kernel moves its bytes as fast as they come; socat's PTYs
behave the same, and socat is not installed here), so this relay is the wire: what one end writes
comes out of the other at most baud / 10 bytes a second (8N1), with at most BURST_S of it at once,
and it counts the bytes each way."""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty

BURST_S = 0.02


class PtyRelay:
    def __init__(self, baud: int) -> None:
        self.rate = baud / 10.0
        self.masters, self.paths, self._slaves = [], [], []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)
            self.masters.append(master)
            self._slaves.append(slave)  # held open: the PTY stays while its peer opens and closes it
            self.paths.append(os.ttyname(slave))
        self.moved = [0, 0]  # bytes delivered: 0 -> 1 and 1 -> 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        pending = [bytearray(), bytearray()]  # waiting to be delivered to end i
        allowance = [0.0, 0.0]
        last = time.monotonic()
        while not self._stop.is_set():
            ready, _, _ = select.select(self.masters, [], [], 0.002)
            for i, fd in enumerate(self.masters):
                if fd in ready:
                    with contextlib.suppress(OSError):  # EIO while no peer holds that end
                        pending[1 - i] += os.read(fd, 4096)
            now = time.monotonic()
            for i, fd in enumerate(self.masters):
                allowance[i] = min(allowance[i] + self.rate * (now - last), self.rate * BURST_S)
                n = min(len(pending[i]), int(allowance[i]))
                if n:
                    try:
                        written = os.write(fd, pending[i][:n])
                    except OSError:
                        written = n  # no one reads that end: the bytes are lost, as on a wire
                    del pending[i][:written]
                    allowance[i] -= written
                    self.moved[1 - i] += written
            last = now

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (*self.masters, *self._slaves):
            with contextlib.suppress(OSError):
                os.close(fd)
