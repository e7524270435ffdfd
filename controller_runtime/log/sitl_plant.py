"""/sitl/plant: the plant's true state in an `acv sitl` log, one CDR message per physics step,
(t, x, y, theta, u, v, r, thrust, delta) as float64: written by the SITL physics processes
(hil/ardupilot/sitl.py, hil/px4/sitl.py), read by the link delays (log/link_delays.py), the
benches and the tests."""

from __future__ import annotations

import struct
from collections.abc import Iterable

import numpy as np

from controller_runtime.log.messages import CDR_LE

TOPIC = "/sitl/plant"
SCHEMA = "acv_msgs/msg/SitlPlant"
FIELDS = ("t", "x", "y", "theta", "u", "v", "r", "thrust", "delta")
MSGDEF = "".join(f"float64 {name}\n" for name in FIELDS)
_MESSAGE = struct.Struct("<4s9d")  # the CDR little-endian header, then the fields


def encode(t: float, state, thrust: float, delta: float) -> bytes:
    """One message: the plant time, state[0:6] = (x, y, theta, u, v, r), the commands applied."""
    return _MESSAGE.pack(CDR_LE, t, *state[0:6], thrust, delta)


def decode(data: bytes) -> tuple[float, ...]:
    """The fields of one message, in FIELDS' order."""
    if len(data) != _MESSAGE.size:
        raise ValueError(f"{TOPIC}: a message of {len(data)} bytes, expected {_MESSAGE.size}")
    return _MESSAGE.unpack(data)[1:]


def table(messages: Iterable[tuple[int, bytes]]) -> np.ndarray:
    """(log ns, *FIELDS) a row per (log ns, data) message, as floats."""
    rows = [(ns, *decode(data)) for ns, data in messages]
    return np.array(rows, dtype=float).reshape(len(rows), 1 + len(FIELDS))


def state_at(plant: np.ndarray, log_ns: np.ndarray) -> np.ndarray:
    """The plant's true (x, y, theta, u, v, r) at each of `log_ns`, interpolated in a `table`."""
    return np.column_stack([np.interp(log_ns, plant[:, 0], plant[:, 2 + i]) for i in range(6)])
