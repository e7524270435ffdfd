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

import contextlib
import fcntl
import json
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.log.messages import (
    FOXGLOVE_TOPICS,
    TICK_FIELDS,
    TICK_MSGDEF,
    TICK_SCHEMA,
    TICK_TOPIC,
    encode_tick,
    foxglove_schema,
    frame_transform,
    log_event,
    scene_line,
)
from controller_runtime.log.metrics import TickMetrics
from controller_runtime.log.tick_ring import WRITER_FAILED, TickRing, remove_orphaned_rings

TF_MAX_HZ = 50.0
FLUSH_EVERY_S = 0.5
CHUNK_SIZE = 256 * 1024
READY_TIMEOUT_S = 60.0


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


def json_metadata(values: dict[str, Any]) -> dict[str, str]:
    return {k: json.dumps(v, allow_nan=True) for k, v in values.items()}


class _Channels:
    def __init__(self, writer, spec: LogSpec) -> None:
        tick_schema = writer.register_schema(TICK_SCHEMA, "ros2msg", TICK_MSGDEF.encode())
        self.tick = writer.register_channel(TICK_TOPIC, "cdr", tick_schema)
        self.topics = {}
        for topic in FOXGLOVE_TOPICS:
            name, encoding, data = foxglove_schema(topic)
            self.topics[topic] = writer.register_channel(topic, encoding, writer.register_schema(name, encoding, data))
        for topic, name, encoding, definition in spec.extra_channels:
            sid = writer.register_schema(name, "ros2msg", definition.encode())
            self.topics[topic] = writer.register_channel(topic, encoding, sid)


def _progress(done: int, total: int) -> None:
    frac = min(1.0, done / total) if total else 1.0
    sys.stderr.write(f"\r[{'#' * int(30 * frac):<30}] {100 * frac:5.1f} %  {done}/{total} ticks")
    sys.stderr.flush()


class _Writer:
    """The writer process's state: the MCAP writer, the counters and the metrics."""

    def __init__(self, spec: LogSpec, stream) -> None:
        from mcap.writer import CompressionType, Writer

        self.spec, self.stream = spec, stream
        self.mcap = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.LZ4)
        self.mcap.start(profile="", library="acv-cosim")
        self.ch = _Channels(self.mcap, spec)
        self.mcap.add_metadata("acv.run", json_metadata(spec.metadata))
        for name, media_type, data in spec.attachments:
            self.mcap.add_attachment(spec.start_ns, spec.start_ns, name, media_type, data)
        if spec.reference_path:
            self.mcap.add_message(self.ch.topics["/acv/reference_path"], spec.start_ns,
                                  scene_line(spec.start_ns, spec.reference_path), spec.start_ns)
        self.mcap.flush()
        self.ticks = self.extra = 0
        self.next_tf_ns = 0
        self.tf_every_ns = round(1e9 / TF_MAX_HZ)
        self.metrics = TickMetrics()

    def ticks_out(self, rows) -> None:
        self.metrics.update(rows)
        add, tick_ch, tf_ch, start = self.mcap.add_message, self.ch.tick, self.ch.topics["/tf"], self.spec.start_ns
        for row in rows:
            ns = start + round(row[0] * 1e9)
            add(tick_ch, ns, encode_tick(row), ns, sequence=self.ticks)
            if ns >= self.next_tf_ns:  # /tf at most TF_MAX_HZ, whatever the tick rate
                add(tf_ch, ns, frame_transform(ns, row[1], row[2], row[3]), ns, sequence=self.ticks)
                self.next_tf_ns = ns + self.tf_every_ns
            self.ticks += 1

    def item_out(self, item) -> None:
        topic, ns, payload = item
        sequence = 0
        if topic == "/acv/log":
            payload = log_event(ns, *payload)
        else:
            self.extra += 1
            sequence = self.extra
        self.mcap.add_message(self.ch.topics[topic], ns, payload, ns, sequence=sequence)

    def finish(self, result: dict[str, Any]) -> dict[str, Any]:
        result = {**result, **self.metrics.result(), "log_ticks": self.ticks}
        self.mcap.add_metadata("acv.result", json_metadata(result))
        self.mcap.finish()
        return result


def _writer_main(spec: LogSpec, fd: int, ring_name: str, width: int, capacity: int, events: mp.Queue,
                 done: mp.Queue, parent_pid: int) -> None:
    """Body of the writer process: drain ticks and events into the MCAP file until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the control process's to handle
    if hasattr(os, "sched_setscheduler"):  # a helper runs at normal priority, never the loop's
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    if spec.writer_cpus:  # keep off the control loop's core
        os.sched_setaffinity(0, spec.writer_cpus)
    ring = TickRing(width, capacity, name=ring_name)
    stream = os.fdopen(fd, "wb", buffering=1 << 16)
    try:
        w = _Writer(spec, stream)
    except (OSError, ValueError) as exc:
        done.put({"error": f"cannot write the log {spec.path}: {getattr(exc, 'strerror', None) or exc}"})
        ring.release()
        return
    done.put("ready")  # the control loop starts only now, not while this process is starting
    result: dict[str, Any] = {}
    show_progress = spec.progress_total > 0 and sys.stderr.isatty()
    last_flush = time.monotonic()
    orphaned = stop_requested = False
    try:
        while True:
            rows = ring.pop_all()
            w.ticks_out(rows)
            while not stop_requested:
                try:
                    item = events.get_nowait()
                except queue.Empty:
                    break
                if item is None:  # the control process is done: everything it sent came before this
                    stop_requested = True
                elif item[0] == "__result__":
                    result = item[1]
                else:
                    w.item_out(item)
            now = time.monotonic()
            if now - last_flush >= FLUSH_EVERY_S:
                w.mcap.flush()
                stream.flush()
                last_flush = now
                if show_progress:
                    _progress(w.ticks, spec.progress_total)
            if os.getppid() != parent_pid:
                orphaned = True  # the control process died: keep what it published, then finish
            if (stop_requested or orphaned) and not len(rows) and not ring.pending():
                break
            if not len(rows):
                time.sleep(0.002)
        final = w.finish({**result, "orphaned": orphaned} if orphaned else result)
        stream.close()
    except OSError as exc:  # disk full, file system gone: say so, keep what is on disk
        ring.header[2] = WRITER_FAILED
        done.put({"error": f"writing the log {spec.path} failed: {exc.strerror or exc}", "log_ticks": w.ticks})
        ring.release()
        return
    if show_progress:
        _progress(w.ticks, spec.progress_total)
        sys.stderr.write("\n")
    del rows
    ring.release()
    done.put(final)


def open_log_file(path: Path) -> int:
    """The log's file descriptor, created and locked for this run; refused (UserError) when the
    path cannot be written or another run is writing it."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"cannot write the log {path}: it is a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    except OSError as exc:
        raise UserError(f"cannot write the log {path}: {exc.strerror or exc}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise UserError(f"the log {path} is being written by another run: choose another --out") from None
    os.ftruncate(fd, 0)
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
        self.proc = ctx.Process(target=_writer_main, name="acv-log-writer", daemon=False,
                                args=(spec, fd, self.ring.name, self.width, self.ring.capacity, self._events,
                                      self._done, os.getpid()))
        self.stalls = 0  # pushes that waited for the writer (simulated clock)
        self.dropped = 0  # rows lost because the writer fell a whole ring behind (wall clock)
        self.result: dict | None = None
        try:
            self.proc.start()
            os.close(fd)  # the writer holds its own copy (and the lock with it)
            fd = -1
            self._wait_ready()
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
        self.stalls += 1
        while not ring.push(self.row):
            self.check()
            time.sleep(0.0005)

    def check(self) -> None:
        """LogWriteError if the writer failed or died (what it wrote is kept)."""
        if self.ring.header[2] == WRITER_FAILED or not self.proc.is_alive():
            raise LogWriteError(f"the log writer stopped: {self.spec.path} holds what it wrote so far")

    def event(self, t: float, level: str, message: str) -> None:
        ns = self.spec.start_ns + round(t * 1e9)
        self._events.put(("/acv/log", ns, (level, message)))

    def frame(self, topic: str, ns: int, payload: bytes) -> None:
        self._events.put((topic, ns, payload))

    def close(self, result: dict[str, Any] | None = None, timeout: float = 60.0) -> dict:
        """Send the run's result, tell the writer to finish, wait for it; its counts and metrics."""
        if self.result is not None:
            return self.result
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
