"""The MCAP log of a run, written off the control path by a writer process.

Channels (every schema one that Foxglove and the mcap Python decoders read with no project code):
- ``/acv/tick``: one message per control tick, ros2msg ``acv_msgs/msg/Tick`` in CDR (21 float64);
- ``/tf``: ``foxglove.FrameTransform`` world -> acv, JSON, at most 50 Hz;
- ``/acv/reference_path``: ``foxglove.SceneUpdate`` with the reference as a line, JSON, once;
- ``/acv/log``: ``foxglove.Log`` events, JSON.
Metadata ``acv.run`` holds the resolved scenario and versions; the scenario file and the FMU are
attachments. The writer flushes a chunk at least every 0.5 s, so a killed run loses at most
that; if the control process dies the writer drains what it had published and finishes the file.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from controller_runtime.tick_ring import TickRing

TICK_FIELDS = ("t", "x", "y", "theta", "u", "v", "r", "x_d", "y_d", "u_d", "v_d", "x_e", "y_e", "e_u", "e_v",
               "s1", "s2", "thrust", "delta", "lateness_us", "compute_us")
TICK_TOPIC = "/acv/tick"
TICK_SCHEMA = "acv_msgs/msg/Tick"
TICK_MSGDEF = "\n".join(f"float64 {name}" for name in TICK_FIELDS) + "\n"
CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation header, little endian
TF_MAX_HZ = 50.0
FLUSH_EVERY_S = 0.5
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}

_NUM = {"type": "number"}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                                          "nsec": {"type": "integer", "minimum": 0}},
         "required": ["sec", "nsec"]}
_VEC3 = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}, "required": ["x", "y", "z"]}
_QUAT = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM},
         "required": ["x", "y", "z", "w"]}
_COLOR = {"type": "object", "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM},
          "required": ["r", "g", "b", "a"]}
FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform", "type": "object",
    "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
                   "translation": _VEC3, "rotation": _QUAT},
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}
LOG_SCHEMA = {
    "title": "foxglove.Log", "type": "object",
    "properties": {"timestamp": _TIME, "level": {"type": "integer", "minimum": 0, "maximum": 5},
                   "message": {"type": "string"}, "name": {"type": "string"}, "file": {"type": "string"},
                   "line": {"type": "integer", "minimum": 0}},
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}
_LINE = {"type": "object",
         "properties": {"type": {"type": "integer", "minimum": 0, "maximum": 2},
                        "pose": {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT},
                                 "required": ["position", "orientation"]},
                        "thickness": _NUM, "scale_invariant": {"type": "boolean"},
                        "points": {"type": "array", "items": _VEC3}, "color": _COLOR,
                        "colors": {"type": "array", "items": _COLOR},
                        "indices": {"type": "array", "items": {"type": "integer"}}},
         "required": ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"]}
_ARRAY = {"type": "array"}
SCENE_UPDATE_SCHEMA = {
    "title": "foxglove.SceneUpdate", "type": "object",
    "properties": {
        "deletions": _ARRAY,
        "entities": {"type": "array", "items": {
            "type": "object",
            "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
                           "lifetime": _TIME, "frame_locked": {"type": "boolean"}, "metadata": _ARRAY,
                           "arrows": _ARRAY, "cubes": _ARRAY, "spheres": _ARRAY, "cylinders": _ARRAY,
                           "lines": {"type": "array", "items": _LINE}, "triangles": _ARRAY, "texts": _ARRAY,
                           "models": _ARRAY},
            "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
                         "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"]}},
    },
    "required": ["deletions", "entities"],
}


def encode_tick(row: np.ndarray) -> bytes:
    """CDR of acv_msgs/msg/Tick: the header, then the 21 float64 (8-aligned from offset 0)."""
    return CDR_LE + row.astype("<f8", copy=False).tobytes()


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def frame_transform(ns: int, x: float, y: float, theta: float) -> dict:
    """world (x east, y north, z up) -> acv (body: x forward, y left), yaw theta about z."""
    return {"timestamp": _stamp(ns), "parent_frame_id": "world", "child_frame_id": "acv",
            "translation": {"x": x, "y": y, "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}}


def scene_line(ns: int, points: Sequence[tuple[float, float]]) -> dict:
    line = {"type": 0, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "thickness": 2.0, "scale_invariant": True,
            "points": [{"x": px, "y": py, "z": 0.0} for px, py in points],
            "color": {"r": 0.2, "g": 0.6, "b": 1.0, "a": 1.0}, "colors": [], "indices": []}
    entity = {"timestamp": _stamp(ns), "frame_id": "world", "id": "reference", "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
              "lines": [line], "triangles": [], "texts": [], "models": []}
    return {"deletions": [], "entities": [entity]}


def log_event(ns: int, level: str, message: str, name: str = "acv") -> dict:
    return {"timestamp": _stamp(ns), "level": LOG_LEVELS[level], "message": message, "name": name, "file": "",
            "line": 0}


@dataclass
class LogSpec:
    """What the writer process needs besides the ticks."""

    path: Path
    start_ns: int  # wall-clock epoch of t = 0
    tick_period_s: float
    metadata: dict[str, str] = field(default_factory=dict)
    attachments: list[tuple[str, str, bytes]] = field(default_factory=list)  # (name, media type, data)
    reference_path: list[tuple[float, float]] = field(default_factory=list)
    extra_channels: list[tuple[str, str, str, str]] = field(default_factory=list)  # topic, schema, encoding, def
    progress_total: int = 0  # > 0: draw a progress bar on a terminal's stderr, from this process
    writer_cpus: set[int] = field(default_factory=set)  # CPUs for the writer process (empty: any)


class _Channels:
    def __init__(self, writer, spec: LogSpec) -> None:
        tick_schema = writer.register_schema(TICK_SCHEMA, "ros2msg", TICK_MSGDEF.encode())
        self.tick = writer.register_channel(TICK_TOPIC, "cdr", tick_schema)
        json_schemas = {"/tf": FRAME_TRANSFORM_SCHEMA, "/acv/reference_path": SCENE_UPDATE_SCHEMA,
                        "/acv/log": LOG_SCHEMA}
        self.json = {}
        for topic, schema in json_schemas.items():
            sid = writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            self.json[topic] = writer.register_channel(topic, "json", sid)
        self.extra = {}
        for topic, name, encoding, definition in spec.extra_channels:
            sid = writer.register_schema(name, "ros2msg", definition.encode())
            self.extra[topic] = writer.register_channel(topic, encoding, sid)


def _progress(done: int, total: int) -> None:
    frac = min(1.0, done / total) if total else 1.0
    bar = "#" * int(30 * frac)
    sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f} %  {done}/{total} ticks")
    sys.stderr.flush()


def _writer_main(spec: LogSpec, ring_name: str, width: int, capacity: int, events: mp.Queue, done: mp.Queue,
                 parent_pid: int) -> None:
    """Body of the writer process: drain ticks and events into the MCAP file until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the control process's to handle
    if spec.writer_cpus:  # keep off the control loop's core
        os.sched_setaffinity(0, spec.writer_cpus)
    ring = TickRing(width, capacity, name=ring_name)
    stream = open(spec.path, "wb")  # noqa: SIM115 - closed below, after finish()
    writer = Writer(stream, chunk_size=256 * 1024, compression=CompressionType.LZ4)
    writer.start(profile="", library="acv-cosim")
    ch = _Channels(writer, spec)
    writer.add_metadata("acv.run", spec.metadata)
    for name, media_type, data in spec.attachments:
        writer.add_attachment(spec.start_ns, spec.start_ns, name, media_type, data)
    if spec.reference_path:
        data = json.dumps(scene_line(spec.start_ns, spec.reference_path)).encode()
        writer.add_message(ch.json["/acv/reference_path"], spec.start_ns, data, spec.start_ns)
    writer.flush()
    done.put("ready")  # the control loop starts only now, not while this process is starting
    tf_every = max(1, math.ceil(1.0 / (TF_MAX_HZ * spec.tick_period_s)))
    ticks = extra = 0
    last_flush = time.monotonic()
    show_progress = spec.progress_total > 0 and sys.stderr.isatty()
    orphaned = stop_requested = False
    while True:
        rows = ring.pop_all()
        for row in rows:
            ns = spec.start_ns + round(row[0] * 1e9)
            writer.add_message(ch.tick, ns, encode_tick(row), ns, sequence=ticks)
            if ticks % tf_every == 0:
                tf = json.dumps(frame_transform(ns, row[1], row[2], row[3])).encode()
                writer.add_message(ch.json["/tf"], ns, tf, ns, sequence=ticks)
            ticks += 1
        while not stop_requested:
            try:
                item = events.get_nowait()
            except queue.Empty:
                break
            if item is None:  # the control process is done: everything it sent came before this
                stop_requested = True
                break
            topic, ns, payload = item
            if topic in ch.extra:
                writer.add_message(ch.extra[topic], ns, payload, ns, sequence=extra)
                extra += 1
            else:
                writer.add_message(ch.json[topic], ns, payload, ns)
        now = time.monotonic()
        if now - last_flush >= FLUSH_EVERY_S:
            writer.flush()
            last_flush = now
            if show_progress:
                _progress(ticks, spec.progress_total)
        if os.getppid() != parent_pid:
            orphaned = True  # the control process died: keep what it published, then finish
        if (stop_requested or orphaned) and not len(rows) and not ring.pending():
            break
        if not len(rows):
            time.sleep(0.005)
    writer.finish()
    stream.close()
    if show_progress:
        _progress(ticks, spec.progress_total)
        sys.stderr.write("\n")
    del rows
    ring.release()
    done.put({"ticks": ticks, "extra": extra, "orphaned": orphaned})


class RunLog:
    """The control process's handle on the log: `push` is the hot path (a row into shared
    memory); `event` and `frame` are for occasional messages."""

    def __init__(self, spec: LogSpec, realtime: bool) -> None:
        self.spec = spec
        self.realtime = realtime
        self.width = len(TICK_FIELDS)
        self.ring = TickRing(self.width)
        self.row = [0.0] * self.width  # filled by the control task, copied into the ring by push()
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        self._events = ctx.Queue()
        self._done = ctx.Queue()
        spec.path.parent.mkdir(parents=True, exist_ok=True)
        self.proc = ctx.Process(target=_writer_main, name="acv-log-writer", daemon=False,
                                args=(spec, self.ring.name, self.width, self.ring.capacity, self._events,
                                      self._done, os.getpid()))
        self.proc.start()
        self._ready = False
        if realtime:  # on the wall clock, start the loop only once the writer's start-up burst is over
            self._wait_ready()
        self.stalls = 0  # pushes that waited for the writer (simulated clock)
        self.dropped = 0  # rows lost because the writer fell a whole ring behind (wall clock)
        self.result: dict | None = None

    def _wait_ready(self) -> None:
        try:
            ready = self._done.get(timeout=60)
        except queue.Empty:
            ready = None
        if ready != "ready":
            self.proc.terminate()
            self.ring.release()
            raise RuntimeError(f"the log writer did not start (exit code {self.proc.exitcode})")
        self._ready = True

    def push(self) -> None:
        """Publish `self.row`. As fast as possible, a full ring waits for the writer; on the
        wall clock it never waits: the row is dropped and counted."""
        ring = self.ring
        if ring.push(self.row):
            return
        if self.realtime:
            self.dropped += 1
            return
        self.stalls += 1
        while not ring.push(self.row):
            if not self.proc.is_alive():
                raise RuntimeError(f"the log writer process died (exit code {self.proc.exitcode})")
            time.sleep(0.0005)

    def event(self, t: float, level: str, message: str) -> None:
        ns = self.spec.start_ns + round(t * 1e9)
        self._events.put(("/acv/log", ns, json.dumps(log_event(ns, level, message)).encode()))

    def frame(self, topic: str, ns: int, payload: bytes) -> None:
        self._events.put((topic, ns, payload))

    def close(self, timeout: float = 60.0) -> dict:
        """Tell the writer to finish, wait for it, and return its counts."""
        if self.result is not None:
            return self.result
        self._events.put(None)  # the writer stops at this sentinel, after every row and event sent before it
        deadline = time.monotonic() + timeout
        while self.result is None:
            try:
                self.result = self._done.get(timeout=0.1)
                if self.result == "ready":
                    self.result = None
                    continue
            except queue.Empty:
                if not self.proc.is_alive() or time.monotonic() > deadline:
                    self.result = {"ticks": -1, "extra": -1, "orphaned": False,
                                   "error": f"the log writer ended without finishing (exit code {self.proc.exitcode})"}
        self.result["dropped"] = self.dropped
        self.result["stalls"] = self.stalls
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.terminate()
        self.ring.release()
        return self.result
