"""`acv sim --realtime --foxglove PORT` (log/live.py): a Foxglove WebSocket client, not ours
(the `websockets` package speaking foxglove.sdk.v1), subscribes to /acv/tick while the run goes
and receives ticks whose times advance with the run's; the file still holds every tick; a
port that is taken is refused by name before the run starts."""

from __future__ import annotations

import asyncio
import json
import socket
import struct

import numpy as np
import websockets
from conftest import acv, free_port

from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.log.reader import read_run


def test_a_foxglove_client_watches_a_realtime_run_live(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    out = tmp_path / "live.mcap"
    proc = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "6", "--foxglove", str(port),
               "--out", str(out))

    async def client() -> tuple[dict, list[bytes], list[bool]]:
        for _ in range(300):
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"])
                break
            except OSError:
                await asyncio.sleep(0.05)
        channels: dict = {}
        while "/acv/tick" not in channels:
            msg = json.loads(await ws.recv())
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId":
                                                                        channels["/acv/tick"]["id"]}]}))
        payloads, running = [], []
        while len(payloads) < 150:
            msg = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(msg, bytes) and msg[0] == 1:  # message data: op, subscription, log time, payload
                sub, _ = struct.unpack_from("<IQ", msg, 1)
                assert sub == 7
                payloads.append(msg[13:])
                running.append(proc.poll() is None)
        await ws.close()
        return channels, payloads, running

    try:
        channels, payloads, running = asyncio.run(asyncio.wait_for(client(), 60))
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
