"""A single-producer, single-consumer ring of float64 rows in shared memory: the control loop
writes a row with one slice assignment and bumps a counter; the log writer, in another
process, drains it. No lock, no pickling, no system call on the producer's side."""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import mmap
import os

import numpy as np

_serial = itertools.count()

SHM_DIR = "/dev/shm"  # POSIX shared memory as files: no multiprocessing resource tracker, a helper process
# that a signal to the whole process group kills and that then prints tracebacks of its own
_HEADER = 4  # int64 slots: rows written, rows read, writer state, tick epoch
WRITER_FAILED = 1  # header[2]: the consumer could not write what it drained
TICK_EPOCH = 3  # header[3]: ns from the log's start to t = 0 of the ticks (a HIL loop starts after its preflight)


class TickRing:
    """`capacity` rows of `width` float64. Create in the producer; attach by name in the consumer."""

    def __init__(self, width: int, capacity: int = 1 << 16, name: str | None = None) -> None:
        size = _HEADER * 8 + capacity * width * 8
        self.owner = name is None
        if self.owner:  # a name that says whose it is, so a killed run's segment can be found and removed
            name = f"acv_ring_{os.getpid()}_{next(_serial)}"
        self._name = name
        self.path = os.path.join(SHM_DIR if os.path.isdir(SHM_DIR) else "/tmp", name)
        fd = os.open(self.path, (os.O_RDWR | os.O_CREAT | os.O_EXCL) if self.owner else os.O_RDWR, 0o600)
        try:
            if self.owner:
                os.ftruncate(fd, size)
            self._map = mmap.mmap(fd, size)
        finally:
            os.close(fd)
        self._buf = buf = memoryview(self._map)
        self.width, self.capacity = width, capacity
        self.header = np.ndarray((_HEADER,), dtype=np.int64, buffer=buf)
        self.rows = np.ndarray((capacity, width), dtype=np.float64, buffer=buf, offset=_HEADER * 8)
        # ctypes views for the producer: element and slice stores from Python floats and lists
        # cost a fraction of NumPy's per-call overhead
        self._counts = (ctypes.c_int64 * _HEADER).from_buffer(self._map)
        self._flat = (ctypes.c_double * (capacity * width)).from_buffer(self._map, _HEADER * 8)
        if self.owner:
            self.header[:] = 0

    @property
    def name(self) -> str:
        return self._name

    # -- producer -----------------------------------------------------------------------------
    def push(self, row: list[float]) -> bool:
        """Append one row; False when the consumer is a full ring behind (nothing written)."""
        counts = self._counts
        written = counts[0]
        if written - counts[1] >= self.capacity:
            return False
        start = (written % self.capacity) * self.width
        self._flat[start:start + self.width] = row
        counts[0] = written + 1  # published after the row is in place
        return True

    def native_target(self) -> tuple[int, int, int]:
        """(address of the rows, capacity, address of [written, read]) for a producer in C."""
        return ctypes.addressof(self._flat), self.capacity, ctypes.addressof(self._counts)

    # -- consumer -----------------------------------------------------------------------------
    def pop_all(self, limit: int | None = None) -> np.ndarray:
        """Copy of the rows written since the last call (possibly none, at most `limit`), oldest first."""
        written, read = int(self.header[0]), int(self.header[1])
        if limit is not None:
            written = min(written, read + limit)
        out = self.rows[np.arange(read, written) % self.capacity]
        self.header[1] = written
        return out

    def pending(self) -> int:
        """Rows written and not yet popped."""
        return int(self.header[0] - self.header[1])

    def release(self, unlink: bool | None = None) -> None:
        """Unmap the ring; remove its name where `unlink` (default: where this process made it)."""
        del self.header, self.rows, self._counts, self._flat
        with contextlib.suppress(BufferError):
            self._buf.release()
        with contextlib.suppress(BufferError):  # a view still held elsewhere: the mapping goes with it
            self._map.close()
        if self.owner if unlink is None else unlink:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)


def remove_orphaned_rings(shm_dir: str = SHM_DIR) -> list[str]:
    """Unlink the rings of runs that died without releasing them (their pid is gone); returns
    the names removed. Rings of live processes are left alone."""
    removed = []
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return removed
    for name in names:
        parts = name.split("_")
        if len(parts) != 4 or parts[:2] != ["acv", "ring"] or not parts[2].isdigit():
            continue
        try:
            os.kill(int(parts[2]), 0)
            continue  # its owner still runs
        except ProcessLookupError:
            pass
        except PermissionError:
            continue  # someone else's live process
        try:
            os.unlink(os.path.join(shm_dir, name))
            removed.append(name)
        except OSError:
            pass
    return removed
