"""Run metrics computed as the ticks stream by, in memory that does not grow with the run:
what `acv sim` prints, what the log's `acv.result` metadata holds, and what `acv replay`
prints again from a log of any length.

Settling time of a signal: the time of the first tick after which |signal| stays below
SETTLE_THRESHOLD to the end (inf if the last tick is above it). HIL ticks without fresh
telemetry (lateness_us = -1) are counted, not measured."""

from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from controller_runtime.log.messages import STALE, TICK_DTYPE

SETTLE_THRESHOLD = 1e-3


class _Settling:
    """Time of the first tick after the last one at or above the threshold."""

    __slots__ = ("first_t", "last_above_seen", "value")

    def __init__(self) -> None:
        self.first_t: float | None = None
        self.last_above_seen = False  # the newest tick so far was above: its successor settles
        self.value = math.inf

    def update(self, t: np.ndarray, signal: np.ndarray) -> None:
        if self.first_t is None:
            self.first_t = float(t[0])
            self.value = self.first_t
        if self.last_above_seen:  # the previous batch ended above: this batch's first tick is the candidate
            self.value = float(t[0])
            self.last_above_seen = False
        above = np.flatnonzero(np.abs(signal) >= SETTLE_THRESHOLD)
        if above.size:
            last = int(above[-1])
            if last + 1 < t.size:
                self.value = float(t[last + 1])
            else:
                self.value, self.last_above_seen = math.inf, True


class TickMetrics:
    """Streaming RMS, maxima, settling times and peak commands over batches of ticks."""

    def __init__(self) -> None:
        self.ticks = 0
        self.stale = 0
        self.t_first = self.t_last = math.nan
        self.dt = 0.0
        self._sums = {"pos2": 0.0, "vel2": 0.0, "compute": 0.0}
        self._max = {"pos": 0.0, "vel": 0.0, "thrust": 0.0, "delta": 0.0, "lateness": 0.0, "compute": 0.0}
        self._final_pos = math.nan
        self._initial = (math.nan, math.nan)
        self._settling = {"position": _Settling(), "velocity": _Settling(), "surfaces": _Settling(), "s2": _Settling()}

    def update(self, rows: np.ndarray) -> None:
        """rows: float64 array of shape (n, len(TICK_FIELDS)) or a TICK_DTYPE array."""
        if rows.dtype != TICK_DTYPE:
            rows = np.ascontiguousarray(rows, dtype="<f8").view(TICK_DTYPE).reshape(-1)
        if rows.size == 0:
            return
        fresh = rows["lateness_us"] != STALE
        self.stale += int(rows.size - np.count_nonzero(fresh))
        rows = rows[fresh]
        if rows.size == 0:
            return
        t = rows["t"]
        if self.ticks == 0:
            self.t_first = float(t[0])
            self._initial = (float(np.hypot(rows["x"][0] - rows["x_d"][0], rows["y"][0] - rows["y_d"][0])),
                             float(np.hypot(rows["e_u"][0], rows["e_v"][0])))
            self.dt = float(t[1] - t[0]) if t.size > 1 else 0.0
        elif self.ticks == 1:
            self.dt = float(t[0]) - self.t_first
        self.t_last = float(t[-1])
        self.ticks += int(rows.size)
        # the measured state's error (x_e, y_e are the controller's, of a predicted state over a link)
        pos = np.hypot(rows["x"] - rows["x_d"], rows["y"] - rows["y_d"])
        vel = np.hypot(rows["e_u"], rows["e_v"])
        surf = np.maximum(np.abs(rows["s1"]), np.abs(rows["s2"]))
        s, m = self._sums, self._max
        s["pos2"] += float(np.dot(pos, pos))
        s["vel2"] += float(np.dot(vel, vel))
        s["compute"] += float(rows["compute_us"].sum())
        for key, values in (("pos", pos), ("vel", vel), ("thrust", np.abs(rows["thrust"])),
                            ("delta", np.abs(rows["delta"])), ("lateness", rows["lateness_us"]),
                            ("compute", rows["compute_us"])):
            m[key] = max(m[key], float(values.max()))
        self._final_pos = float(pos[-1])
        for name, signal in (("position", pos), ("velocity", vel), ("surfaces", surf), ("s2", rows["s2"])):
            self._settling[name].update(t, signal)

    def result(self) -> dict[str, Any]:
        if self.ticks == 0:
            return {"ticks": 0, "stale_ticks": self.stale}
        s, m, n = self._sums, self._max, self.ticks
        return {
            "ticks": n,
            "stale_ticks": self.stale,
            "duration_s": self.t_last - self.t_first + self.dt,
            "rms_position_error_m": math.sqrt(s["pos2"] / n),
            "max_position_error_m": m["pos"],
            "rms_velocity_error_mps": math.sqrt(s["vel2"] / n),
            "max_velocity_error_mps": m["vel"],
            "final_position_error_m": self._final_pos,
            "initial_position_error_m": self._initial[0],
            "initial_velocity_error_mps": self._initial[1],
            "settling_position_s": self._settling["position"].value,
            "settling_velocity_s": self._settling["velocity"].value,
            "settling_surfaces_s": self._settling["surfaces"].value,
            "settling_s2_s": self._settling["s2"].value,  # S2 alone: in vehicle mode the yaw-rate surface
            "peak_thrust_N": m["thrust"],
            "peak_rudder_rad": m["delta"],
            "lateness_max_us": m["lateness"],
            "compute_mean_us": s["compute"] / n,
            "compute_max_us": m["compute"],
        }


def run_metrics(ticks: np.ndarray) -> dict[str, Any]:
    """The metrics of a whole array of ticks at once (tests, and short logs)."""
    metrics = TickMetrics()
    metrics.update(ticks)
    return metrics.result()


class MetricsSink:
    """A log that keeps only the metrics: the same `row` / `push` / `event` / `close` as the
    MCAP log, for runs whose ticks need not be stored (sweeps). Rows are batched in a fixed
    buffer and folded into the metrics a batch at a time."""

    BATCH = 4096

    def __init__(self) -> None:
        from controller_runtime.log.messages import TICK_FIELDS

        self.row = [0.0] * len(TICK_FIELDS)
        self._buf = np.zeros((self.BATCH, len(TICK_FIELDS)))
        self._counts = (ctypes.c_int64 * 2)()  # rows in the batch, and 0: a ring that is never read from
        self.metrics = TickMetrics()

    def push(self) -> None:
        n = self._counts[0]
        self._buf[n] = self.row
        self._counts[0] = n = n + 1
        if n == self.BATCH:
            self._flush()

    def native_target(self) -> tuple[int, int, int]:
        """Where a producer in C writes rows (runtime.native_loop): the batch."""
        return self._buf.ctypes.data, self.BATCH, ctypes.addressof(self._counts)

    def native_full(self) -> None:
        self._flush()

    def _flush(self) -> None:
        n = self._counts[0]
        if n:
            self.metrics.update(self._buf[:n])
            self._counts[0] = 0

    def event(self, t: float | None, level: str, message: str) -> None:
        pass

    def check(self) -> None:
        pass

    def close(self, result: dict[str, Any] | None = None) -> dict[str, Any]:
        self._flush()
        return {**(result or {}), **self.metrics.result()}
