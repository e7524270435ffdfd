"""`acv sim --realtime --foxglove PORT` (log/live.py): a Foxglove WebSocket client, not ours
(the `websockets` package speaking foxglove.sdk.v1), subscribes to /acv/tick while the run goes
and receives ticks whose times advance with the run's; the file still holds every tick; a
port that is taken is refused by name before the run starts. A client outside `acv sitl`'s
private network namespace watching it fly is in test_px4_sitl.py (px4_flight)."""

from __future__ import annotations

import socket

import numpy as np
from conftest import acv, foxglove_ticks, free_port

from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.log.reader import read_run


def test_a_foxglove_client_watches_a_realtime_run_live(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    out = tmp_path / "live.mcap"
    proc = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "6", "--foxglove", str(port),
               "--out", str(out))

    try:
        channels, payloads, running = foxglove_ticks(port, proc, 150)
    finally:
        stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert all(running), "ticks arrived after the run had ended: not live"
    assert channels["/acv/tick"]["schemaName"] == "acv_msgs/msg/Tick"
    assert "/tf" in channels and "/acv/reference_path" in channels
    times = [float(np.frombuffer(p[4:], "<f8")[0]) for p in payloads]
    steps = np.diff(times)
    assert (steps > 0).all() and 0.009 <= float(np.median(steps)) <= 0.011  # at most 100 Hz of a 1 kHz loop
    record = read_run(out)
    ticks = record.ticks
    assert ticks.size + record.result()["missed_cycles"] == 6000  # a loaded machine may drop a period or two
    first = np.frombuffer(payloads[0][4:], "<f8")
    (k,) = np.nonzero(ticks["t"] == first[0])[0]  # the file's tick of that time
    assert first.tolist() == [float(ticks[name][k]) for name in TICK_FIELDS]  # the same bytes as the file's
    assert f"ws://127.0.0.1:{port}" in stdout


def test_a_taken_port_is_refused_before_the_run(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "2", "--foxglove", str(port),
                   "--out", str(tmp_path / "x.mcap"))
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "Traceback" not in stderr
    assert f"--foxglove cannot serve on 127.0.0.1:{port}" in stderr
