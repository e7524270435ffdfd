"""The MCAP log of a run, written off the control path by a writer process.

The control process publishes ticks into a shared-memory ring (log.tick_ring) and occasional
messages (events, MAVLink frames, servo frames) through a queue; the writer process encodes and
writes them (log.messages), keeps the run's metrics as the ticks pass (log.metrics), flushes a
chunk at least every FLUSH_EVERY_S and, at the end, writes the `acv.result` metadata. If the
control process dies, the writer drains what was published and finishes the file; if the disk
fails, it says so in the ring's header and the run stops.

Metadata `acv.run` (the resolved scenario, versions, clock) and `acv.result`: every value is a
JSON text. The log file is locked (flock) for as long as a run writes it."""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import multiprocessing as mp
import os
import queue
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.log.tick_ring import TICK_EPOCH, WRITER_FAILED, TickRing, remove_orphaned_rings
from controller_runtime.log.writer_process import writer_main

READY_TIMEOUT_S = 60.0
FRAME_BATCH = 64
FRAME_BATCH_S = 0.05


class LogWriteError(RuntimeError):
    """The log could not be written (disk full, file gone); what was written is kept."""


@dataclass
class LogSpec:
    """What the writer process needs besides the ticks."""

    path: Path
    start_ns: int  # wall-clock epoch of t = 0
    metadata: dict[str, Any] = field(default_factory=dict)  # acv.run; values are written as JSON
    attachments: list[tuple[str, str, bytes]] = field(default_factory=list)  # (name, media type, data)
    reference_path: Sequence[tuple[float, float]] = ()
    extra_channels: list[tuple[str, str, str, str]] = field(default_factory=list)  # topic, schema, encoding, def
    progress_total: int = 0  # > 0: draw a progress bar on a terminal's stderr, from the writer
    writer_cpus: set[int] = field(default_factory=set)  # CPUs for the writer process (empty: any)
    live: tuple[str, int] | None = None  # (host, port): served live over Foxglove's protocol (log.live)
    helpers: int = 0  # helper processes that send frames (RunLog.helper), each on a channel of its own


def open_log_file(path: Path) -> int:
    """The log's file descriptor, created and locked for this run; refused (UserError) when the
    path cannot be written or another run is writing it."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"cannot write the log {path}: it is a directory")
    if path.exists() and not path.is_file():
        raise UserError(f"cannot write the log {path}: it is not a regular file (a device, a pipe or a socket): an "
                        "MCAP log is a file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    except (FileExistsError, NotADirectoryError) as exc:
        raise UserError(f"cannot write the log {path}: {exc.filename} is not a directory") from None
    except OSError as exc:
        raise UserError(f"cannot write the log {path}: {exc.strerror or exc}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise UserError(f"the log {path} is being written by another run: choose another --out") from None
    try:
        os.ftruncate(fd, 0)
    except OSError as exc:
        os.close(fd)
        raise UserError(f"cannot write the log {path}: {exc.strerror or exc}") from None
    return fd


class RunLog:
    """The control process's handle on the log: `push` is the hot path (a row into shared
    memory); `event` and `frame` are for occasional messages; `close` returns the result."""

    def __init__(self, spec: LogSpec, realtime: bool) -> None:
        self.spec, self.realtime = spec, realtime
        self.width = len(TICK_FIELDS)
        fd = open_log_file(spec.path)
        remove_orphaned_rings()
        self.ring = TickRing(self.width)
        self.row = [0.0] * self.width  # filled by the control task, copied into the ring by push()
        ctx = mp.get_context("fork")
        self._events, self._done = ctx.Queue(), ctx.Queue()
        self._helpers = [ctx.Queue() for _ in range(spec.helpers)]
        self.proc = ctx.Process(target=writer_main, name="acv-log-writer", daemon=False,
                                args=(spec, fd, self.ring.name, self.width, self.ring.capacity, self._events,
                                      self._done, os.getpid(), self._helpers))
        self._frames = FrameBatch(lambda frames: self._events.put(("__frames__", frames)))
        self.stalls = 0  # pushes that waited for the writer (simulated clock)
        self.dropped = 0  # rows lost because the writer fell a whole ring behind (wall clock)
        self.result: dict | None = None
        try:
            self.proc.start()
            os.close(fd)  # the writer holds its own copy (and the lock with it)
            fd = -1
            if realtime:  # a paced loop starts with its writer running; as fast as possible, the
                self._wait_ready()  # writer's start overlaps the run (the ring holds 65536 rows)
            self._owner = os.getpid()
            atexit.register(self._close_at_exit)
        except BaseException:  # Ctrl-C or an error while the writer starts: leave nothing behind
            if fd >= 0:
                os.close(fd)
            self._abandon()
            raise

    def _abandon(self) -> None:
        if self.proc.pid is not None:
            if self.proc.is_alive():
                self.proc.kill()
            self.proc.join(timeout=5)
        with contextlib.suppress(Exception):
            self.ring.release()

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + READY_TIMEOUT_S
        while True:
            try:
                ready = self._done.get(timeout=0.1)
                break
            except queue.Empty:
                if not self.proc.is_alive() or time.monotonic() > deadline:
                    ready = {"error": f"the log writer did not start (exit code {self.proc.exitcode})"}
                    break
        if ready != "ready":
            self.result = ready
            raise UserError(ready["error"])

    def push(self) -> None:
        """Publish `self.row`. As fast as possible, a full ring waits for the writer; on the
        wall clock it never waits: the row is dropped and counted."""
        ring = self.ring
        if ring.push(self.row):
            return
        if self.realtime:
            self.dropped += 1
            self.check()
            return
        self.native_full()
        ring.push(self.row)

    def native_target(self) -> tuple[int, int, int]:
        """Where a producer in C writes rows (runtime.native_loop): the ring itself."""
        return self.ring.native_target()

    def native_full(self) -> None:
        """The ring is full (simulated clock): wait until the writer has made room."""
        ring = self.ring
        self.stalls += 1
        while ring.pending() >= ring.capacity:
            self.check()
            time.sleep(0.0005)

    def check(self) -> None:
        """LogWriteError if the writer failed or died (what it wrote is kept)."""
        if self.ring.header[2] == WRITER_FAILED or not self.proc.is_alive():
            raise LogWriteError(f"the log writer stopped: {self.spec.path} holds what it wrote so far")

    def start_ticks_now(self) -> None:
        """Ticks' t = 0 is now (their log time is the log's start + this offset + t)."""
        self.ring.header[TICK_EPOCH] = time.time_ns() - self.spec.start_ns

    def tick_ns(self, t: float) -> int:
        return self.spec.start_ns + int(self.ring.header[TICK_EPOCH]) + round(t * 1e9)

    def event(self, t: float | None, level: str, message: str) -> None:
        """A foxglove.Log event at tick time t (None: now, on the wall clock)."""
        ns = time.time_ns() if t is None else self.tick_ns(t)
        self.flush_frames()  # what came before the event stays before it
        self._events.put(("/acv/log", ns, (level, message)))

    def frame(self, topic: str, ns: int, payload: bytes) -> None:
        """A message of an extra channel (MAVLink frames, servo frames), batched (FrameBatch)."""
        self._frames.frame(topic, ns, payload)

    def flush_frames(self) -> None:
        self._frames.flush()

    def helper(self, index: int) -> HelperFrames:
        """The frame channel of helper process `index` (< spec.helpers), for use in that process:
        a helper killed in the middle of a send breaks its own channel, never the log's."""
        return HelperFrames(self._helpers[index])


    def _close_at_exit(self) -> None:
        """An exit that never closed the log (an error between opening it and the run): the file is
        finished, saying so, instead of the exit waiting on the writer (a non-daemon child) for ever."""
        if self.result is None and os.getpid() == self._owner:
            self.close({"status": "failed", "message": "the process ended without closing its log"}, timeout=10.0)

    def close(self, result: dict[str, Any] | None = None, timeout: float = 60.0) -> dict:
        """Send the run's result, tell the writer to finish, wait for it; its counts and metrics."""
        if self.result is not None:
            return self.result
        atexit.unregister(self._close_at_exit)
        self.flush_frames()
        self._events.put(("__result__", dict(result or {})))
        self._events.put(None)  # the writer stops at this sentinel, after every row and event sent before it
        deadline = time.monotonic() + timeout
        while self.result is None:
            try:
                got = self._done.get(timeout=0.1)
                self.result = None if got == "ready" else got
            except queue.Empty:
                if not self.proc.is_alive() or time.monotonic() > deadline:
                    self.result = {"error": f"the log writer ended without finishing (exit code {self.proc.exitcode})"}
        self.result["dropped"] = self.dropped
        self.result["stalls"] = self.stalls
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
        self.ring.release()
        return self.result


class FrameBatch:
    """Frames batched into one `put` per FRAME_BATCH frames or FRAME_BATCH_S seconds (a queue put
    costs tens of microseconds)."""

    def __init__(self, put) -> None:
        self.put = put
        self._frames: list[tuple[str, int, bytes]] = []
        self._since = time.monotonic()

    def frame(self, topic: str, ns: int, payload: bytes) -> None:
        self._frames.append((topic, ns, payload))
        now = time.monotonic()
        if len(self._frames) >= FRAME_BATCH or now - self._since >= FRAME_BATCH_S:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        if self._frames:
            self.put(self._frames)
            self._frames = []
        self._since = time.monotonic() if now is None else now


class HelperFrames(FrameBatch):
    """`frame` and `close` for a helper process (a SITL physics backend), on its own channel."""

    def __init__(self, channel) -> None:
        super().__init__(channel.put)
        self.channel = channel

    def close(self) -> None:
        """The rest, then the end of this channel (the writer waits for it, HELPER_GRACE_S at most)."""
        self.flush()
        self.channel.put(None)
        self.channel.close()
        self.channel.join_thread()
