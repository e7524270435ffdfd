"""How old the state was when it reached the controller, and how late its commands reached the
plant, measured on an `acv sitl` log: each tick's state against the plant's true state on
`/sitl/plant` at the tick's log time minus a lag, each command against what the plant applied at
the tick's time plus a lag; for each signal the lag (0..300 ms, in 5 ms steps) that leaves the
smallest error once each field's steady offset is taken out (per axis: a GNSS's bias is its own on
north and on east, and one offset for both would leave it to the lag to explain). These are the
`state_age` and `command_delay`
of the vehicle controller's prediction (docs/vehicle_controller.md, the delay predictor).

Streams, in bounded memory: the plant's last seconds in a window, the ticks not yet matched in
a queue, and per signal and lag three running sums.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from controller_runtime.log import sitl_plant
from controller_runtime.log.reader import Other

LAGS_NS = np.arange(0, 305, 5) * 1_000_000
WINDOW_NS = 4_000_000_000  # the plant's past kept: the largest lag plus the writer's reordering (2 s)
SETTLE_NS = 2_500_000_000  # a tick is matched once the plant is known this far past it
BATCH_NS = 1_000_000_000  # and ticks are matched a second's worth at a time
SKIP_S = 2.0  # the first seconds (the craft at rest, the arming) tell nothing
# signal -> (its fields, the same in the tick and on /sitl/plant; an angle?), then the commands
STATE = {"position": (("x", "y"), False), "heading": (("theta",), True), "velocity": (("u", "v"), False),
         "yaw_rate": (("r",), False)}
COMMANDS = {"rudder": "delta", "thrust": "thrust"}


class LinkDelays:
    """Feed it every non-tick message (`other`) and every batch of ticks (`ticks`); `lines()`
    says what it found, or nothing when the log has no /sitl/plant."""

    def __init__(self, topics: dict) -> None:
        self.topics = topics  # the stream's: topic -> (schema name, encoding, data, message encoding)
        self.fields: list[str] | None = None
        self.plant: deque[tuple[int, np.ndarray]] = deque()
        self.pending: deque[tuple[int, np.ndarray]] = deque()
        self.t0: float | None = None
        n = len(LAGS_NS)
        # per signal and field: count, sum, sum of squares at each lag
        fields = {**{name: len(f) for name, (f, _) in STATE.items()}, **dict.fromkeys(COMMANDS, 1)}
        self.sums = {name: np.zeros((k, 3, n)) for name, k in fields.items()}

    # -- feeding ------------------------------------------------------------------------------
    def other(self, item: Other) -> None:
        if item.topic != sitl_plant.TOPIC:
            return
        if self.fields is None:
            schema = self.topics.get(sitl_plant.TOPIC, ("", "", b"", ""))[2]
            self.fields = [line.split()[1] for line in bytes(schema).decode().splitlines()
                           if line.startswith("float64 ")]
        values = np.frombuffer(item.data[4:], dtype="<f8")
        if values.size != len(self.fields):
            return
        self.plant.append((item.log_ns, values))
        while self.plant and self.plant[-1][0] - self.plant[0][0] > WINDOW_NS:
            self.plant.popleft()
        self._match()

    def ticks(self, rows: np.ndarray, log_ns: np.ndarray) -> None:
        if sitl_plant.TOPIC not in self.topics:  # channels come first in a log: not a SITL log, nothing to do
            return
        for row, ns in zip(rows, log_ns, strict=True):
            if self.t0 is None:
                self.t0 = float(row["t"])
            if row["lateness_us"] >= 0 and row["t"] - self.t0 >= SKIP_S:  # fresh telemetry only
                self.pending.append((int(ns), row))
        while len(self.pending) > 20_000:  # the plant's record stopped: nothing to match against
            self.pending.popleft()

    # -- matching -----------------------------------------------------------------------------
    def finish(self) -> None:
        """Match what is left, as far as the plant's record reaches."""
        self._match(settle=LAGS_NS[-1], batch=0)

    def _match(self, settle: int = SETTLE_NS, batch: int = BATCH_NS) -> None:
        if not self.plant or self.fields is None or not self.pending:
            return
        newest = self.plant[-1][0]
        if self.pending[0][0] + settle + batch > newest:
            return
        ready = []
        while self.pending and self.pending[0][0] + settle <= newest:
            ready.append(self.pending.popleft())
        ns = np.array([r[0] for r in ready], dtype=np.float64)
        rows = np.array([r[1] for r in ready])
        order = np.argsort([p[0] for p in self.plant], kind="stable")
        p_ns = np.array([self.plant[i][0] for i in order], dtype=np.float64)
        p = np.array([self.plant[i][1] for i in order])
        col = {name: p[:, i] for i, name in enumerate(self.fields)}
        for name, (fields, angle) in STATE.items():
            truth = [np.unwrap(col[f]) if angle else col[f] for f in fields]
            for j, lag in enumerate(LAGS_NS):
                err = [rows[f] - np.interp(ns - lag, p_ns, tr) for f, tr in zip(fields, truth, strict=True)]
                if angle:
                    err = [np.angle(np.exp(1j * e)) for e in err]
                for i, e in enumerate(err):
                    self._add(name, i, j, e)
        for name, field in COMMANDS.items():
            for j, lag in enumerate(LAGS_NS):
                self._add(name, 0, j, rows[field] - np.interp(ns + lag, p_ns, col[field]))

    def _add(self, name: str, field: int, j: int, err: np.ndarray) -> None:
        s = self.sums[name][field]
        s[0, j] += err.size
        s[1, j] += float(err.sum())
        s[2, j] += float(np.dot(err, err))

    # -- results ------------------------------------------------------------------------------
    def result(self) -> dict[str, tuple[float, float, float]]:
        """signal -> (lag [s], its first field's offset, the RMS error left at that lag once each
        field's offset is out)."""
        out = {}
        for name, sums in self.sums.items():
            n, total, squares = sums[:, 0], sums[:, 1], sums[:, 2]
            if n[0, 0] < 50:
                continue
            mean = total / n
            spread = np.sqrt(np.maximum(squares / n - mean**2, 0.0).mean(axis=0))
            j = int(np.argmin(spread))
            out[name] = (float(LAGS_NS[j]) * 1e-9, float(mean[0, j]), float(spread[j]))
        return out

    def lines(self) -> list[str]:
        found = self.result()
        if set(found) != {*STATE, *COMMANDS}:
            return []
        ms = {name: round(lag * 1e3) for name, (lag, _, _) in found.items()}
        age = ", ".join(f"{name.replace('_', ' ')} {ms[name]} ms" for name in STATE)
        delay = found["rudder"][0]
        keys = ", ".join(f"{name} = {found[name][0]:g}" for name in STATE)
        return ["link delays (each tick's state against the plant's true state on /sitl/plant):",
                f"  state age: {age}",
                f"  commands: rudder {ms['rudder']} ms, thrust {ms['thrust']} ms after acv hil sent them",
                f"  steady offsets (measured - true): heading {found['heading'][1]:+.3g} rad, "
                f"yaw rate {found['yaw_rate'][1]:+.3g} rad/s",
                f"  as scenario keys: [controller] command_delay = {delay:g}; "
                f"[controller.state_age] {keys}"]
