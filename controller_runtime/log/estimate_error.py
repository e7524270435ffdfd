"""What the autopilot's estimate got wrong, tick by tick, on an `acv sitl` log: the state each tick
gave the controller (x, y, theta, u, v, r, as the autopilot reported it) less the plant's true
state on `/sitl/plant` at the tick's log time. Its age, noise and bias are all in it (EKF2's
GNSS-driven position error, its velocity noise), so that `runtime.link_emulation.fly` can replay
it on the simulated clock: a controller's response to that estimator, deterministic and in
seconds, in place of one SITL flight per try."""

from __future__ import annotations

import math

import numpy as np

from controller_runtime.errors import UserError
from controller_runtime.log import sitl_plant
from controller_runtime.log.messages import STALE
from controller_runtime.log.reader import RunRecord


def estimate_error(record: RunRecord, rate: float) -> np.ndarray:
    """A row of (x, y, theta, u, v, r) errors per control tick k = round(t * rate), from 0 to the
    log's last tick; ticks without fresh telemetry (and any the run skipped) take the error of
    the tick before. The heading's error is wrapped to [-pi, pi)."""
    plant = sitl_plant.table(record.messages.get(sitl_plant.TOPIC, []))
    fresh = record.ticks["lateness_us"] != STALE
    ticks, log_ns = record.ticks[fresh], record.tick_log_ns[fresh]
    if len(plant) < 2 or not ticks.size:
        raise UserError(f"{record.path}: the estimate's error needs an `acv sitl` log (ticks and /sitl/plant)")
    truth = sitl_plant.state_at(plant, log_ns)
    err = np.column_stack([ticks[name] for name in sitl_plant.FIELDS[1:7]]) - truth  # x, y, theta, u, v, r
    err[:, 2] = np.remainder(err[:, 2] + math.pi, 2.0 * math.pi) - math.pi
    k = np.round(ticks["t"] * rate).astype(np.int64)
    rows, seen = np.zeros((int(k.max()) + 1, 6)), np.zeros(int(k.max()) + 1, dtype=bool)
    rows[k], seen[k] = err, True
    return rows[np.maximum.accumulate(np.where(seen, np.arange(len(rows)), 0))]  # each tick the last fresh one
