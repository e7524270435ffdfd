"""What the log's channels carry, and how each message is encoded.

- ``/acv/tick``: ros2msg ``acv_msgs/msg/Tick`` in CDR, one message per control tick (23 float64, TICK_FIELDS);
- ``/tf`` (``foxglove.FrameTransform``), ``/acv/reference_path`` and ``/acv/flown_path`` (the
  craft's path so far: ``foxglove.SceneUpdate``) and ``/acv/log`` (``foxglove.Log``): protobuf,
  with the schemas and encoders foxglove-sdk ships (the ones Foxglove's own panels are written
  against), imported where they are encoded: in the writer process, never on the control path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

TICK_FIELDS = ("t", "x", "y", "theta", "u", "v", "r", "x_d", "y_d", "u_d", "v_d", "x_e", "y_e", "e_u", "e_v",
               "s1", "s2", "heading_d", "e_heading", "thrust", "delta", "lateness_us", "compute_us")
TICK_TOPIC = "/acv/tick"
TICK_SCHEMA = "acv_msgs/msg/Tick"
TICK_MSGDEF = "\n".join(f"float64 {name}" for name in TICK_FIELDS) + "\n"
TICK_DTYPE = np.dtype([(name, "<f8") for name in TICK_FIELDS])
TICK_INDEX = {name: i for i, name in enumerate(TICK_FIELDS)}
# where the runtime's writers put what they fill themselves (the controller's fields: ClosedLoop.fill_row)
THRUST, DELTA, LATENESS, COMPUTE = (TICK_INDEX[k] for k in ("thrust", "delta", "lateness_us", "compute_us"))
CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation header, little endian
STALE = -1.0  # lateness_us of a HIL tick without fresh telemetry (the controller did not run)
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
FOXGLOVE_TOPICS = {"/tf": "FrameTransform", "/acv/reference_path": "SceneUpdate", "/acv/flown_path": "SceneUpdate",
                   "/acv/log": "Log"}
REFERENCE_COLOR, FLOWN_COLOR = (0.2, 0.6, 1.0), (1.0, 0.45, 0.1)


def encode_tick(row: np.ndarray | Sequence[float]) -> bytes:
    """CDR of acv_msgs/msg/Tick: the header, then the 23 float64 (8-aligned from offset 0)."""
    return CDR_LE + np.asarray(row, dtype="<f8").tobytes()


def foxglove_schema(topic: str) -> tuple[str, str, bytes]:
    """(name, encoding, data) of the official schema of a foxglove.* channel."""
    import foxglove.messages as fm

    schema = getattr(fm, FOXGLOVE_TOPICS[topic]).get_schema()
    return schema.name, schema.encoding, bytes(schema.data)


def _stamp(fm, ns: int):
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def frame_transform(ns: int, x: float, y: float, theta: float) -> bytes:
    """world (x east, y north, z up) -> acv (body: x forward, y left), yaw theta about z."""
    import foxglove.messages as fm

    return fm.FrameTransform(timestamp=_stamp(fm, ns), parent_frame_id="world", child_frame_id="acv",
                             translation=fm.Vector3(x=float(x), y=float(y), z=0.0),
                             rotation=fm.Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))
                             ).encode()


def scene_line(ns: int, points: Sequence[tuple[float, float]], entity: str = "reference",
               color: tuple[float, float, float] = REFERENCE_COLOR) -> bytes:
    """A path (the reference, or the flown one) as one line strip in the world frame; the same
    entity id replaces the previous one in Foxglove's 3D panel."""
    import foxglove.messages as fm

    line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip,
                            pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0),
                                         orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                            thickness=2.0, scale_invariant=True,
                            points=[fm.Point3(x=float(px), y=float(py), z=0.0) for px, py in points],
                            color=fm.Color(r=color[0], g=color[1], b=color[2], a=1.0))
    entity = fm.SceneEntity(timestamp=_stamp(fm, ns), frame_id="world", id=entity,
                            lifetime=fm.Duration(0, 0), lines=[line])
    return fm.SceneUpdate(entities=[entity]).encode()


def log_event(ns: int, level: str, message: str, name: str = "acv") -> bytes:
    import foxglove.messages as fm

    levels = {1: fm.LogLevel.Debug, 2: fm.LogLevel.Info, 3: fm.LogLevel.Warning, 4: fm.LogLevel.Error,
              5: fm.LogLevel.Fatal}
    return fm.Log(timestamp=_stamp(fm, ns), level=levels[LOG_LEVELS[level]], message=message, name=name).encode()


class FlownPath:
    """The craft's path so far in bounded memory: a point every `spacing` seconds of run time; past
    MAX_POINTS every other point is dropped and the spacing doubled, so a run of any length keeps
    at most MAX_POINTS, evenly spread over it."""

    MAX_POINTS = 500

    def __init__(self, spacing: float = 0.05) -> None:
        self.spacing, self.points, self._next = spacing, [], -math.inf

    def add(self, t: float, x: float, y: float) -> None:
        if t < self._next:
            return
        self.points.append((x, y))
        self._next = t + self.spacing
        if len(self.points) > self.MAX_POINTS:
            self.points = self.points[::2]
            self.spacing *= 2.0
