"""`acv replay --verify` and `--resimulate`: whether a log can be trusted.

--verify feeds the logged states, tick by tick, to the closed loop's control tick
(runtime.closed_loop) rebuilt from the log's own resolved scenario: every command must come out
bit for bit. It streams through the log, so a log of any length verifies in constant memory.
--resimulate reruns the whole closed loop with the FMU from the logged initial state."""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller_runtime.control import STATE_NAMES
from controller_runtime.errors import UserError
from controller_runtime.log.messages import STALE
from controller_runtime.log.reader import LogStream, Ticks, as_table
from controller_runtime.runtime.closed_loop import ClosedLoop
from controller_runtime.scenario import Scenario, parse_scenario, with_overrides


@dataclass
class Divergence:
    tick: int
    t: float
    field: str
    logged: float
    recomputed: float

    def __str__(self) -> str:
        return (f"tick {self.tick} (t = {self.t:.6f} s): {self.field} logged {self.logged!r}, "
                f"recomputed {self.recomputed!r}")


def scenario_of(meta: dict[str, Any], path: Path) -> Scenario:
    """The scenario a log was recorded with, from its acv.run metadata."""
    resolved = meta.get("scenario")
    if not isinstance(resolved, dict) or not resolved:
        raise UserError(f"{path} has no acv.run metadata with a scenario: not an acv log")
    return parse_scenario(resolved)


def command_bound(meta: dict[str, Any]) -> tuple[float, float] | None:
    bound = meta.get("command_bound")
    return (float(bound[0]), float(bound[1])) if bound else None


def verify(stream: LogStream) -> tuple[int, Divergence | None, str]:
    """Returns (ticks checked, first divergence or None, why it stopped early or ''). HIL ticks
    without fresh telemetry (lateness_us = -1: the controller did not run, the command was
    neutral) are skipped. A tick's index is its time times the rate, as the run numbered it; at
    a gap in the ticks (a damaged chunk that held ticks) the check stops, since the controller's
    state after it is unknown; a damaged chunk of other topics alone is no gap."""
    loop: ClosedLoop | None = None
    checked, rate, last_t = 0, 0.0, -math.inf
    state = [0.0] * 6
    for item in stream:
        if not isinstance(item, Ticks):
            continue
        if loop is None:
            meta = as_table(stream.metadata.get("acv.run"))
            scenario = scenario_of(meta, stream.path)
            loop, rate = ClosedLoop(scenario, bound=command_bound(meta)), scenario.rate
            t0 = float(item.rows["t"][0]) if item.rows.size else 0.0
            if stream.tick_gap or round(t0 * rate) != 0:
                return 0, None, (f"the ticks before t = {t0:.6f} s are missing (a damaged chunk): the controller's "
                                 "state from there on is unknown, so nothing can be verified")
        elif stream.tick_gap:
            return checked, None, (f"a damaged chunk was skipped after t = {last_t:.6f} s: the ticks after it are not "
                                   "verified (the controller's state across a gap is unknown)")
        cols = [item.rows[name].tolist() for name in (*STATE_NAMES, "t", "thrust", "delta", "lateness_us")]
        *state_cols, ts, thrusts, deltas, lates = cols
        for i in range(len(ts)):
            if ts[i] <= last_t:  # a run's ticks only go forward: a chunk was moved or duplicated
                return checked, None, (f"the ticks go back from t = {last_t:.6f} s to {ts[i]:.6f} s (a moved or "
                                       "duplicated chunk): the ticks after it are not verified")
            last_t = ts[i]
            if lates[i] != STALE:
                k = round(ts[i] * rate)
                for j in range(6):
                    state[j] = state_cols[j][i]
                thrust, delta, _ = loop.command(k, ts[i], state)
                checked += 1
                for name, logged, mine in (("thrust", thrusts[i], thrust), ("delta", deltas[i], delta)):
                    if logged != mine:
                        return checked, Divergence(k, ts[i], name, logged, mine), ""
    return checked, None, (f"a damaged chunk was skipped after t = {last_t:.6f} s: the ticks in it are not verified"
                           if stream.tick_gap and checked else "")


def resimulate(stream: LogStream, tolerance: float) -> tuple[float, int, str]:
    """Rerun the closed loop with the FMU from the logged initial state; (max position
    difference [m], ticks compared, why it stopped early or ''). Both logs are streamed side by
    side; at a damaged chunk the comparison stops, as verify's does: the ticks after a gap would
    be compared with the wrong ones."""
    from controller_runtime.runtime.cosim import run_cosim

    first: np.ndarray | None = None
    for item in stream:
        if isinstance(item, Ticks):
            first = item.rows[:1]
            break
    scenario = scenario_of(stream.metadata.get("acv.run", {}), stream.path)
    if first is None or not first.size:
        raise UserError(f"{stream.path} holds no ticks to resimulate")
    table = scenario.table
    table["initial"] = {k: float(first[k][0]) for k in STATE_NAMES}
    with tempfile.TemporaryDirectory() as tmp:
        _logged_fmu(stream, table, Path(tmp))
        scenario = with_overrides(parse_scenario(table), duration=scenario.duration, rate=scenario.rate)
        if round(float(first["t"][0]) * scenario.rate) != 0:  # the first chunk is lost or moved
            return math.nan, 0, "the ticks from the start are missing (a damaged chunk): nothing to compare them with"
        result = run_cosim(scenario, Path(tmp) / "resimulated.mcap")
        logged, why = LogStream(stream.path), []
        worst, n = _compare(logged, LogStream(result.log_path), why)
    stopped = f"{why[0]} after {n} ticks: the ticks after it are not compared" if why else ""
    return worst, n, stopped


def _logged_fmu(stream: LogStream, table: dict, folder: Path) -> None:
    """A user's FMU is rerun from the copy the log carries, not from whatever its path holds now."""
    fmu = table.get("fmu", {})
    if not fmu.get("path"):
        return
    name = Path(fmu["path"]).name
    data = stream.attachments.get(name)
    if data is None:  # attachments come first in an acv log; read on in case this one's do not
        for _ in stream:
            pass
        data = stream.attachments.get(name)
    if data is None:
        raise UserError(f"{stream.path} flew the FMU {name} but does not carry it: nothing to resimulate with")
    (folder / name).write_bytes(data)
    fmu["path"] = str(folder / name)


def _fresh_ticks(stream: LogStream, why: list[str] | None = None):
    """The ticks with fresh telemetry, up to the first damaged chunk or the first tick that goes
    back in time (a moved or duplicated chunk); `why` gets the reason it stopped early."""
    last = -math.inf
    for item in stream:
        if stream.tick_gap:  # set as the item after a gap is read: that item is not used either
            if why is not None:
                why.append("a damaged chunk was skipped")
            return
        if isinstance(item, Ticks):
            rows = item.rows[item.rows["lateness_us"] != STALE]
            if rows.size:
                t = rows["t"]
                back = np.flatnonzero(np.diff(t, prepend=last) <= 0)
                if back.size:
                    if why is not None:
                        why.append("the ticks go back in time (a moved or duplicated chunk)")
                    if back[0]:
                        yield rows[:back[0]]
                    return
                last = float(t[-1])
                yield rows


def _compare(a: LogStream, b: LogStream, why: list[str]) -> tuple[float, int]:
    worst, n = 0.0, 0
    gen_b = _fresh_ticks(b)
    pending = np.zeros(0, dtype=np.float64), np.zeros(0, dtype=np.float64)
    for rows in _fresh_ticks(a, why):
        xa, ya = rows["x"], rows["y"]
        while pending[0].size < xa.size:
            nxt = next(gen_b, None)
            if nxt is None:
                break
            pending = np.concatenate([pending[0], nxt["x"]]), np.concatenate([pending[1], nxt["y"]])
        m = min(xa.size, pending[0].size)
        if m == 0:
            break
        diff = np.hypot(xa[:m] - pending[0][:m], ya[:m] - pending[1][:m])
        worst = max(worst, float(diff.max()))
        n += m
        pending = pending[0][m:], pending[1][m:]
    return (worst if n else math.nan), n
