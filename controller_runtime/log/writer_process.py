"""The log writer's process: it drains the ticks from the shared-memory ring and the other
messages from the queue, encodes them (log.messages) into the MCAP file, keeps the metrics
(log.metrics) as the ticks pass, flushes a chunk at least every FLUSH_EVERY_S, and at the end
writes `acv.result`. Started by log.writer.RunLog; runs at normal priority off the control CPU."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from controller_runtime.errors import UserError
from controller_runtime.log.live import STOP_S, LiveTee
from controller_runtime.log.mcap_bulk import TickBulk
from controller_runtime.log.messages import (
    CDR_LE,
    FLOWN_COLOR,
    FOXGLOVE_TOPICS,
    TICK_MSGDEF,
    TICK_SCHEMA,
    TICK_TOPIC,
    FlownPath,
    encode_tick,
    foxglove_schema,
    frame_transform,
    log_event,
    scene_line,
)
from controller_runtime.log.metrics import TickMetrics
from controller_runtime.log.tick_ring import TICK_EPOCH, WRITER_FAILED, TickRing

TF_MAX_HZ = 50.0
FLOWN_PATH_EVERY_S = 1.5  # /acv/flown_path: the path so far every 1.5 s of run time, and at the end
FLUSH_EVERY_S = 0.5
HELPER_GRACE_S = 2.0  # at the end, how long a helper process's last frames are waited for
CHUNK_SIZE = 256 * 1024
BATCH_ROWS = 8192  # ticks taken from the ring at a time: a writer behind a C loop never copies the whole ring
COMPRESSION = "zstd"  # bench/log_format.py: 14 % smaller than lz4 for 10 % more writer CPU


def json_metadata(values: dict[str, Any]) -> dict[str, str]:
    """Each value as a JSON text; NaN and infinities (a metric of a run without ticks) as null,
    since JSON has no such numbers and Foxglove's parser refuses them."""
    import json

    return {k: json.dumps(_finite(v), allow_nan=False) for k, v in values.items()}


def _finite(v: Any) -> Any:
    if isinstance(v, float):
        return v if v - v == 0.0 else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


class _Channels:
    def __init__(self, writer, spec) -> None:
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


def git_revision() -> str:
    """The checkout's commit (with -dirty for uncommitted changes), or "unknown" outside one."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=here)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=5, cwd=here).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    rev = out.stdout.strip() if out.returncode == 0 else ""
    return (rev + ("-dirty" if dirty else "")) if rev else "unknown"


class _Writer:
    """The writer process's state: the MCAP writer, the counters and the metrics."""

    def __init__(self, spec, stream, compression: str = COMPRESSION, chunk_size: int = CHUNK_SIZE) -> None:
        from mcap.writer import CompressionType, Writer

        self.spec, self.stream = spec, stream
        self.mcap = Writer(stream, chunk_size=chunk_size, compression=CompressionType[compression.upper()],
                           enable_data_crcs=True)  # DataEnd's CRC covers what lies outside the chunks
        self.live = None
        if spec.live is not None:  # every message also to a Foxglove server's channel of its topic
            self.live = self.mcap = LiveTee(self.mcap, *spec.live, name=f"acv {spec.path.name}")
        self.mcap.start(profile="", library="acv-cosim")
        self.ch = _Channels(self.mcap, spec)
        self.mcap.add_metadata("acv.run", json_metadata({**spec.metadata, "git_revision": git_revision()}))
        for name, media_type, data in spec.attachments:
            self.mcap.add_attachment(spec.start_ns, spec.start_ns, name, media_type, data)
        if spec.reference_path:
            self.mcap.add_message(self.ch.topics["/acv/reference_path"], spec.start_ns,
                                  scene_line(spec.start_ns, spec.reference_path), spec.start_ns)
        self.mcap.flush()
        self.ticks = self.extra = 0
        self.bulk = None if self.live else TickBulk.of(self.mcap)  # a live tee: one by one, each sent live too
        self.next_tf_ns = 0
        self.tf_every_ns = round(1e9 / TF_MAX_HZ)
        self.metrics = TickMetrics()
        self.flown, self.next_path_ns, self.last_ns = FlownPath(), 0, spec.start_ns

    def ticks_out(self, rows, epoch_ns: int = 0) -> None:
        self.metrics.update(rows)
        add, tf_ch = self.mcap.add_message, self.ch.topics["/tf"]
        start = self.spec.start_ns + epoch_ns
        # the batch's times at once (rint rounds half to even, as round() does); the ticks between
        # two other messages go in as one run (log.mcap_bulk), in the order one by one would give
        stamps = (start + np.rint(rows[:, 0] * 1e9).astype(np.int64)).tolist()
        t, x, y = rows[:, 0].tolist(), rows[:, 1].tolist(), rows[:, 2].tolist()
        flown, path_every, first, done = self.flown, round(FLOWN_PATH_EVERY_S * 1e9), self.ticks, 0
        for i, ns in enumerate(stamps):
            flown.add(t[i], x[i], y[i])
            tf, path = ns >= self.next_tf_ns, ns >= self.next_path_ns
            if tf or path:
                self._ticks_run(stamps, rows, done, i + 1, first)
                done = i + 1
            if tf:  # /tf at most TF_MAX_HZ, whatever the tick rate
                add(tf_ch, ns, frame_transform(ns, x[i], y[i], rows[i, 3]), ns, sequence=first + i)
                self.next_tf_ns = ns + self.tf_every_ns
            if path:
                self.path_out(ns)
                self.next_path_ns = ns + path_every
        self._ticks_run(stamps, rows, done, len(stamps), first)
        self.ticks = first + len(stamps)
        if stamps:
            self.last_ns = stamps[-1]

    def _ticks_run(self, stamps: list[int], rows, a: int, b: int, first: int) -> None:
        """Rows a..b-1 as /acv/tick messages (encode_tick's bytes)."""
        if self.bulk is not None:
            self.bulk.add(self.ch.tick, stamps[a:b], rows[a:b], CDR_LE, first + a)
            return
        for i in range(a, b):
            self.mcap.add_message(self.ch.tick, stamps[i], encode_tick(rows[i]), stamps[i], sequence=first + i)

    def path_out(self, ns: int) -> None:
        self.mcap.add_message(self.ch.topics["/acv/flown_path"], ns,
                              scene_line(ns, self.flown.points, "flown", FLOWN_COLOR), ns)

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
        if self.ticks:
            self.path_out(self.last_ns)  # the whole path, at the last tick
        result = {**result, **self.metrics.result(), "log_ticks": self.ticks}
        if self.live is not None:
            result.update(self.live.report())
        self.mcap.add_metadata("acv.result", json_metadata(result))
        self.mcap.finish()
        return result


def _helper_reader(channel, into: queue.SimpleQueue) -> None:
    """One helper's frames into the writer's own queue, until its end (None). A helper killed in
    the middle of a put leaves a partial message that blocks this thread, never the writer."""
    with contextlib.suppress(Exception):  # a broken channel ends its frames, not the log
        for frames in iter(channel.get, None):
            into.put(frames)
    into.put(None)


def _drain_helpers(w, frames: queue.SimpleQueue, still_open: int) -> int:
    """The helpers' frames received so far, written; how many helpers have not ended."""
    while True:
        try:
            batch = frames.get_nowait()
        except queue.Empty:
            return still_open
        if batch is None:
            still_open -= 1
        else:
            for frame in batch:
                w.item_out(frame)


def _finish_helpers(w, frames: queue.SimpleQueue, still_open: int) -> None:
    """At the end: each helper's last frames, HELPER_GRACE_S at most (a killed one never ends)."""
    deadline = time.monotonic() + HELPER_GRACE_S
    while still_open and time.monotonic() < deadline:
        still_open = _drain_helpers(w, frames, still_open)
        time.sleep(0.01)


def writer_main(spec, fd: int, ring_name: str, width: int, capacity: int, events: mp.Queue,
                done: mp.Queue, parent_pid: int, helpers: list | tuple = ()) -> None:
    """Body of the writer process: drain ticks and events into the MCAP file until told to stop."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # the control process's to handle: it tells
        signal.signal(sig, signal.SIG_IGN)  # us to finish (or dies, and we finish what it published)
    if hasattr(os, "sched_setscheduler"):  # a helper runs at normal priority, never the loop's
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    if spec.writer_cpus:  # keep off the control loop's core
        os.sched_setaffinity(0, spec.writer_cpus)
    ring = TickRing(width, capacity, name=ring_name)
    stream = os.fdopen(fd, "wb", buffering=1 << 16)
    try:
        w = _Writer(spec, stream)
    except UserError as exc:  # --foxglove's address cannot be served
        done.put({"error": str(exc)})
        ring.release()
        return
    except (OSError, ValueError) as exc:
        done.put({"error": f"cannot write the log {spec.path}: {getattr(exc, 'strerror', None) or exc}"})
        ring.release()
        return
    helper_frames: queue.SimpleQueue = queue.SimpleQueue()
    readers = [threading.Thread(target=_helper_reader, args=(c, helper_frames), daemon=True) for c in helpers]
    for reader in readers:
        reader.start()
    done.put("ready")  # the control loop starts only now, not while this process is starting
    result: dict[str, Any] = {}
    show_progress = spec.progress_total > 0 and sys.stderr.isatty()
    last_flush = time.monotonic()
    orphaned = stop_requested = False
    helpers_open = len(helpers)
    try:
        while True:
            rows = ring.pop_all(BATCH_ROWS)
            w.ticks_out(rows, int(ring.header[TICK_EPOCH]))
            while not stop_requested:
                try:
                    item = events.get_nowait()
                except queue.Empty:
                    break
                if item is None:  # the control process is done: everything it sent came before this
                    stop_requested = True
                elif item[0] == "__result__":
                    result = item[1]
                elif item[0] == "__frames__":
                    for frame in item[1]:
                        w.item_out(frame)
                else:
                    w.item_out(item)
            helpers_open = _drain_helpers(w, helper_frames, helpers_open)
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
                _finish_helpers(w, helper_frames, helpers_open)
                break
            if not len(rows):
                time.sleep(0.002)
        final = w.finish({**result, "orphaned": orphaned} if orphaned else result)
        stream.close()  # the file is whole on disk before any viewer is waited on
        if w.live is not None and not w.live.close():
            final["live_stop"] = f"a viewer kept the server from stopping for {STOP_S:g} s: left behind"
    except OSError as exc:  # disk full, file system gone: say so, keep what is on disk
        ring.header[2] = WRITER_FAILED
        done.put({"error": f"writing the log {spec.path} failed: {exc.strerror or exc}", "log_ticks": w.ticks})
        ring.release()
        return
    if show_progress:
        _progress(w.ticks, spec.progress_total)
        sys.stderr.write("\n")
    del rows
    ring.release(unlink=ring.owner or orphaned)  # its owner died (a crash, SIGKILL): nobody else would
    done.put(final)


