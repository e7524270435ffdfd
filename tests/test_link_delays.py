"""`acv replay`'s link delays (log/link_delays.py) recover delays put in on purpose: a made-up
motion as the plant's true state on /sitl/plant, and ticks that see each part of it late by a
known amount and send commands the plant applies late by another, with a steady heading offset and
a position off by a GNSS bias of its own on each axis (which one offset for both axes leaves to the
lag to explain).
The messages are fed in the order and with the reordering the log writer gives them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller_runtime.log.link_delays import LinkDelays
from controller_runtime.log.messages import CDR_LE, TICK_DTYPE
from controller_runtime.log.reader import Other

FIELDS = ("t", "x", "y", "theta", "u", "v", "r", "thrust", "delta")
SCHEMA = "".join(f"float64 {f}\n" for f in FIELDS).encode()
AGES_MS = {"position": 120, "heading": 10, "velocity": 30, "yaw_rate": 55}
RUDDER_MS, THRUST_MS = 45, 20
HEADING_OFFSET = -0.03
GNSS_BIAS = (0.15, -0.2)  # m, a GNSS's steady error of the position, its own on each axis (hil/px4/sensors.py)


def _truth(t: float) -> dict[str, float]:
    return {"t": t, "x": 3 * math.cos(0.1 * t), "y": 3 * math.sin(0.1 * t), "theta": 0.1 * t + 0.2 * math.sin(1.3 * t),
            "u": 0.3 + 0.05 * math.sin(0.9 * t), "v": 0.04 * math.cos(1.7 * t), "r": 0.1 + 0.26 * math.cos(1.3 * t),
            "thrust": 0.05 + 0.02 * math.sin(2.1 * t), "delta": 0.3 * math.sin(1.9 * t)}


def _feed(delays: LinkDelays, duration: float = 30.0) -> None:
    plant_hz, tick_hz, t0_ns = 400, 50, 10**12
    plant = [Other("/sitl/plant", t0_ns + round(k / plant_hz * 1e9),
                   CDR_LE + np.array([_truth(k / plant_hz)[f] for f in FIELDS], "<f8").tobytes())
             for k in range(int(duration * plant_hz))]
    rows = np.zeros(int(duration * tick_hz), dtype=TICK_DTYPE)
    for i in range(rows.size):
        t = i / tick_hz
        for name, fields in (("position", "xy"), ("heading", ("theta",)), ("velocity", "uv"), ("yaw_rate", "r")):
            seen = _truth(t - AGES_MS[name] / 1000)
            for f in fields:
                rows[i][f] = seen[f]
        rows[i]["theta"] += HEADING_OFFSET
        rows[i]["x"] += GNSS_BIAS[0]
        rows[i]["y"] += GNSS_BIAS[1]
        rows[i]["t"] = t
        rows[i]["delta"] = _truth(t + RUDDER_MS / 1000)["delta"]  # what the plant applies RUDDER_MS later
        rows[i]["thrust"] = _truth(t + THRUST_MS / 1000)["thrust"]
    tick_ns = t0_ns + np.round(np.arange(rows.size) / tick_hz * 1e9).astype(np.int64)
    # as the writer flushes: every 0.5 s the plant's messages of that span, then its ticks
    for start in np.arange(0.0, duration, 0.5):
        for item in plant[int(start * plant_hz):int((start + 0.5) * plant_hz)]:
            delays.other(item)
        span = slice(int(start * tick_hz), int((start + 0.5) * tick_hz))
        delays.ticks(rows[span], tick_ns[span])
    delays.finish()


def test_the_delays_put_in_are_found():
    delays = LinkDelays({"/sitl/plant": ("acv_msgs/msg/SitlPlant", "ros2msg", SCHEMA, "cdr")})
    _feed(delays)
    found = delays.result()
    for name, ms in {**AGES_MS, "rudder": RUDDER_MS, "thrust": THRUST_MS}.items():
        assert found[name][0] == pytest.approx(ms / 1000, abs=0.0051), name
    assert found["heading"][1] == pytest.approx(HEADING_OFFSET, abs=1e-3)
    text = "\n".join(delays.lines())
    assert "position 120 ms" in text and "rudder 45 ms" in text
    assert "[controller.state_age] position = 0.12, heading = 0.01, velocity = 0.03, yaw_rate = 0.055" in text


def test_a_log_without_the_plants_state_says_nothing_and_keeps_nothing():
    delays = LinkDelays({})
    rows = np.zeros(500, dtype=TICK_DTYPE)
    rows["t"] = np.arange(500) / 50
    delays.ticks(rows, np.arange(500, dtype=np.int64) * 20_000_000)
    delays.finish()
    assert delays.lines() == [] and not delays.pending


def test_sitl_plant_messages_are_what_a_ros2_reader_decodes():
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from controller_runtime.log import sitl_plant

    state = [1.5, -2.25, 0.3, 0.31, -0.02, 0.11]
    data = sitl_plant.encode(12.5, state, 0.07, -0.4)
    schema = Schema(id=1, name=sitl_plant.SCHEMA, encoding="ros2msg", data=sitl_plant.MSGDEF.encode())
    decoded = DecoderFactory().decoder_for("cdr", schema)(data)
    assert [getattr(decoded, f) for f in sitl_plant.FIELDS] == [12.5, *state, 0.07, -0.4]
    assert sitl_plant.decode(data) == (12.5, *state, 0.07, -0.4)
    table = sitl_plant.table([(7, data), (9, data)])
    assert table.shape == (2, 10) and list(table[:, 0]) == [7, 9] and table[1, 7] == 0.11
    with pytest.raises(ValueError, match="/sitl/plant: a message of 40 bytes"):
        sitl_plant.decode(data[:40])
