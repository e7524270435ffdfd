"""log.estimate_error, what an autopilot's estimate got wrong tick by tick on an `acv sitl` log, and
its replay by runtime.link_emulation.fly: an error put into a log is read back; a constant
position error replayed makes the craft fly that far off its true track while the position as
the controller got it stays on the reference (the controller follows its estimate)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from controller_runtime.errors import UserError
from controller_runtime.log import sitl_plant
from controller_runtime.log.estimate_error import estimate_error
from controller_runtime.log.messages import STALE, TICK_DTYPE
from controller_runtime.log.reader import RunRecord
from controller_runtime.runtime.link_emulation import Link, fly
from controller_runtime.scenario import load_scenario, with_overrides

RATE = 50.0


def _truth(t: np.ndarray) -> np.ndarray:
    """A circle of 3 m at 0.1 rad/s, its heading past pi (wrapped in the ticks, as autopilots do)."""
    theta = 0.1 * t + math.pi / 2 + 3.0
    return np.column_stack([3 * np.cos(0.1 * t), 3 * np.sin(0.1 * t), theta, np.full_like(t, 0.3),
                            np.zeros_like(t), np.full_like(t, 0.1)])


def _record(error: np.ndarray, stale: np.ndarray) -> RunRecord:
    t_plant = np.arange(0.0, 10.0, 1 / 400)
    plant = _truth(t_plant)
    t0 = 1_700_000_000_000_000_000
    messages = [(t0 + round(t * 1e9), sitl_plant.encode(t, row, 0.0, 0.0))
                for t, row in zip(t_plant, plant, strict=True)]
    t = np.arange(0.0, 9.0, 1 / RATE)
    ticks = np.zeros(t.size, dtype=TICK_DTYPE)
    ticks["t"] = t
    measured = _truth(t) + error[: t.size]
    measured[:, 2] = np.remainder(measured[:, 2] + math.pi, 2 * math.pi) - math.pi
    for i, name in enumerate(("x", "y", "theta", "u", "v", "r")):
        ticks[name] = measured[:, i]
    ticks["lateness_us"] = np.where(stale, STALE, 0)
    return RunRecord(Path("flight.mcap"), ticks, t0 + np.round(t * 1e9).astype(np.int64),
                     messages={sitl_plant.TOPIC: messages})


def test_an_error_put_into_a_log_is_read_back_and_a_stale_tick_holds_the_last():
    t = np.arange(0.0, 9.0, 1 / RATE)
    error = np.column_stack([0.05 * np.sin(t), -0.02 * np.cos(3 * t), 0.01 * np.sin(t), 0.01 * t,
                             np.zeros_like(t), 0.002 * np.ones_like(t)])
    stale = np.zeros(t.size, dtype=bool)
    stale[100:110] = True
    got = estimate_error(_record(error, stale), RATE)
    assert got.shape == (t.size, 6)
    fresh = ~stale
    assert np.abs(got[fresh] - error[fresh]).max() < 1e-9  # the ticks lie on the plant's samples
    assert np.array_equal(got[100:110], np.repeat(got[99:100], 10, axis=0))


def test_a_log_without_the_plants_state_is_refused():
    record = _record(np.zeros((450, 6)), np.zeros(450, dtype=bool))
    record.messages = {}
    with pytest.raises(UserError, match="needs an `acv sitl` log"):
        estimate_error(record, RATE)


def test_a_constant_position_error_replayed_moves_the_true_track_not_the_measured_one():
    scenario = with_overrides(load_scenario("vehicle"), rate=RATE, duration=40.0)
    link = Link(physics_hz=400.0)
    clean = fly(scenario, link)
    offset = np.zeros((round(40.0 * RATE), 6))
    offset[:, 0] = 0.1  # the estimate 10 cm east of the craft
    replayed = fly(scenario, link, state_error=offset)
    assert replayed.rms_as_measured == pytest.approx(clean.rms_as_measured, abs=2e-3)
    assert replayed.rms == pytest.approx(0.1, abs=5e-3)  # the craft sits 10 cm west of the reference
    assert fly(scenario, link, state_error=np.zeros_like(offset)).rms == pytest.approx(clean.rms, rel=1e-12)
