"""What identification reads of a flight's log: per tick the measured state (x, y, theta, u, v, r:
what the controller acted on) and the commands it sent (thrust, rudder), with the run's scenario
(the nominal model, the actuator limits, the link's command delay). Ticks without fresh telemetry
split the flight into segments; a log that cannot support a fit is refused, saying why."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller_runtime.control.vehicle_model import STATE_NAMES
from controller_runtime.errors import UserError
from controller_runtime.log.messages import STALE
from controller_runtime.log.reader import read_run
from controller_runtime.scenario import Scenario, parse_scenario

MIN_SECONDS = 10.0  # of fresh ticks, all logs together
MIN_SPEED = 0.01  # m/s: a craft that never moves faster tells nothing of its dynamics
MIN_SEGMENT_TICKS = 20


class DamagedLog(UserError):
    """The log is damaged or truncated where the fit would read it (exit 11)."""


@dataclass
class Segment:
    """Consecutive fresh ticks of one log: t [s], state (n x 6), commands (n x 2: thrust, rudder)."""

    t: np.ndarray
    state: np.ndarray
    commands: np.ndarray
    source: str

    @property
    def seconds(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0


@dataclass
class Flight:
    scenario: Scenario  # the (first) log's, [model_mismatch] as flown
    segments: list[Segment]
    command_delay: float  # s: the link's, from the run's scenario (0 in acv sim)
    rate: float
    ages: tuple[float, ...] = (0.0,) * 6  # s: how old each measured state is (x, y, theta, u, v, r)

    @property
    def seconds(self) -> float:
        return sum(s.seconds for s in self.segments)


def _segments(t: np.ndarray, state: np.ndarray, commands: np.ndarray, fresh: np.ndarray, source: str):
    edges = np.flatnonzero(np.diff(np.concatenate(([0], fresh.astype(int), [0]))))
    for start, end in zip(edges[::2], edges[1::2], strict=True):
        if end - start >= MIN_SEGMENT_TICKS:
            yield Segment(t[start:end], state[start:end], commands[start:end], source)


def read_flight(paths: list[Path], t_from: float | None = None, t_to: float | None = None) -> Flight:
    """The flights of `paths` (acv sim, hil or sitl logs), between t_from and t_to [s]."""
    scenario, segments, delay, rate, ages = None, [], 0.0, 0.0, (0.0,) * 6
    for path in paths:
        if not Path(path).is_file():
            raise UserError(f"{path}: no such file")
        record = read_run(path)
        if record.damaged or not record.complete:
            raise DamagedLog(f"{path} is damaged or truncated ({'; '.join(record.damaged) or 'no footer'}): fit "
                             "a log that is whole (acv replay names the damage)")
        meta = record.metadata.get("acv.run") or {}
        if not isinstance(meta.get("scenario"), dict):
            raise UserError(f"{path} has no acv.run metadata with a scenario: not an acv log")
        ticks = record.ticks
        if ticks.size == 0:
            raise UserError(f"{path} holds no ticks: no commands and no state to fit")
        run = parse_scenario(meta["scenario"])
        scenario = scenario or run
        ctrl = run.config.controller
        delay, rate = float(getattr(ctrl, "command_delay", 0.0)), run.rate
        age = getattr(ctrl, "state_age", None)
        if age is not None:
            ages = (age.position, age.position, age.heading, age.velocity, age.velocity, age.yaw_rate)
        t = ticks["t"].astype(float)
        state = np.column_stack([ticks[n] for n in STATE_NAMES]).astype(float)
        commands = np.column_stack([ticks["thrust"], ticks["delta"]]).astype(float)
        bad = ~(np.isfinite(state).all(axis=1) & np.isfinite(commands).all(axis=1) & np.isfinite(t))
        if bad.any():
            raise UserError(f"{path}: {int(bad.sum())} ticks hold a value that is not finite (the first at "
                            f"t = {t[np.argmax(bad)]:.3f} s): a log of a diverged or broken run cannot be fitted")
        fresh = ticks["lateness_us"] != STALE
        if t_from is not None:
            fresh &= t >= t_from
        if t_to is not None:
            fresh &= t <= t_to
        segments += list(_segments(t, state, commands, fresh, Path(path).name))
    flight = Flight(scenario, segments, delay, rate, tuple(float(a) for a in ages))
    if flight.seconds < MIN_SECONDS:
        raise UserError(f"{flight.seconds:.1f} s of fresh ticks between --from and --to: a fit needs at least "
                        f"{MIN_SECONDS:g} s of flight")
    speed = max(float(np.hypot(s.state[:, 3], s.state[:, 4]).max()) for s in segments)
    if speed < MIN_SPEED:
        raise UserError(f"the craft never moves faster than {speed:.2g} m/s in these logs: they tell nothing of its "
                        f"dynamics (fly the built-in scenario identify)")
    return flight
