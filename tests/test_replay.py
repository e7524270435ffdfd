"""`acv replay` on fresh `acv sim` and `acv hil` logs: verification bit for bit, a tampered log
caught at its tick, a truncated log read as far as it goes, figures from the same data, CSV,
Foxglove over WebSocket (a client the project did not write), and MAVLink resend."""

from __future__ import annotations

import asyncio
import csv
import json
import os
import signal
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import acv, foxglove_ticks, free_port
from conftest import acv_run as _acv
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from controller_runtime.log.messages import CDR_LE, TICK_FIELDS, TICK_TOPIC
from controller_runtime.log.reader import read_run


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "sim.mcap"
    result = _acv("sim", "--duration", "3", "--out", str(out), "--plot", str(out.parent / "sim-figures"))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def hil_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("replay-hil") / "hil.mcap"
    port = free_port()
    vehicle = acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "30")
    try:
        result = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "4",
                      "--out", str(out))
        assert result.returncode == 0, result.stderr
    finally:
        vehicle.send_signal(signal.SIGINT)
        vehicle.communicate(timeout=30)
    return out


def test_verify_passes_on_fresh_sim_and_hil_logs(sim_log, hil_log):
    hil_ticks = read_run(hil_log).ticks  # on the wall clock: what ran with fresh telemetry (a loaded machine skips)
    fresh = int((hil_ticks["lateness_us"] >= 0).sum())
    assert fresh >= 190
    for log, ticks in ((sim_log, 3000), (hil_log, fresh)):
        result = _acv("replay", str(log), "--verify")
        assert result.returncode == 0, result.stderr
        assert f"verify: {ticks} ticks reproduced bit for bit" in result.stdout


def test_summary_shows_scenario_channels_metrics_and_mavlink_traffic(sim_log, hil_log):
    out = _acv("replay", str(sim_log)).stdout
    assert "scenario: paper" in out and "ticks: 3000" in out and "file: complete" in out
    assert "/acv/tick" in out and "RMS position error" in out
    out = _acv("replay", str(hil_log)).stdout
    assert "MAVLink tx: RC_CHANNELS_OVERRIDE" in out and "LOCAL_POSITION_NED" in out


def _rewrite(src: Path, dst: Path, tick: int, field: str, delta: float) -> None:
    """Copy an MCAP log record by record with one tick's field changed (schemas, channels,
    metadata and attachments kept), using the mcap library's own reader and writer."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        writer = Writer(out)
        writer.start()
        schema_ids, channel_ids, topics, k = {}, {}, {}, 0
        for rec in StreamReader(f).records:
            if isinstance(rec, Schema):
                schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                channel_ids[rec.id] = writer.register_channel(rec.topic, rec.message_encoding,
                                                              schema_ids.get(rec.schema_id, 0))
                topics[rec.id] = rec.topic
            elif isinstance(rec, Message):
                data = rec.data
                if topics[rec.channel_id] == TICK_TOPIC:
                    if k == tick:
                        values = np.frombuffer(data[4:], "<f8").copy()
                        values[TICK_FIELDS.index(field)] += delta
                        data = CDR_LE + values.tobytes()
                    k += 1
                writer.add_message(channel_ids[rec.channel_id], rec.log_time, data, rec.publish_time, rec.sequence)
            elif isinstance(rec, Metadata):
                writer.add_metadata(rec.name, rec.metadata)
            elif isinstance(rec, Attachment):
                writer.add_attachment(rec.log_time, rec.create_time, rec.name, rec.media_type, rec.data)
        writer.finish()


def test_a_tampered_command_is_caught_at_exactly_its_tick(sim_log, tmp_path):
    bad = tmp_path / "tampered.mcap"
    _rewrite(sim_log, bad, tick=1234, field="thrust", delta=1e-12)
    result = _acv("replay", str(bad), "--verify")
    assert result.returncode == 1
    assert "FAILED at tick 1234 (t = 1.234000 s): thrust logged" in result.stderr
    logged = read_run(bad).ticks["thrust"][1234]
    assert repr(float(logged)) in result.stderr


def test_a_truncated_log_replays_its_readable_part(sim_log, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = sim_log.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    result = _acv("replay", str(cut), "--verify")
    assert result.returncode == 11, result.stderr  # the README: a damaged or truncated log
    assert "file: TRUNCATED" in result.stdout
    record = read_run(cut)
    assert 0 < record.ticks.size < 3000
    assert f"recovered {record.ticks.size} ticks" in result.stdout
    assert f"verify: {record.ticks.size} ticks reproduced bit for bit" in result.stdout


def test_figures_from_replay_are_the_figures_of_the_run(sim_log, tmp_path):
    result = _acv("replay", str(sim_log), "--plot", str(tmp_path / "figs"))
    assert result.returncode == 0, result.stderr
    run_figs = sorted((sim_log.parent / "sim-figures").glob("*.png"))
    assert len(run_figs) == 8
    for png in run_figs:
        assert (tmp_path / "figs" / png.name).read_bytes() == png.read_bytes(), png.name


def test_resimulate_reproduces_the_trajectory(sim_log):
    result = _acv("replay", str(sim_log), "--resimulate")
    assert result.returncode == 0, result.stderr
    assert "max position difference 0 m over 3000 ticks (within 1e-09 m)" in result.stdout


def test_csv_export_holds_every_tick(sim_log, tmp_path):
    result = _acv("replay", str(sim_log), "--export", "csv", str(tmp_path))
    assert result.returncode == 0, result.stderr
    with open(tmp_path / "ticks.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == list(TICK_FIELDS) and len(rows) == 3001
    ticks = read_run(sim_log).ticks
    assert [float(v) for v in rows[1235]] == [float(ticks[name][1234]) for name in TICK_FIELDS]


def test_foxglove_websocket_client_subscribes_and_receives_ticks(sim_log):
    port = free_port(socket.SOCK_STREAM)
    proc = acv("replay", str(sim_log), "--foxglove", "--port", str(port), "--speed", "10")

    try:
        channels, payloads, _ = foxglove_ticks(port, proc, 300)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert channels["/acv/tick"]["schemaName"] == "acv_msgs/msg/Tick"
    assert channels["/tf"]["schemaName"] == "foxglove.FrameTransform"
    ticks = read_run(sim_log).ticks
    first = np.frombuffer(payloads[0][4:], "<f8")
    assert first.tolist() == [float(ticks[name][0]) for name in TICK_FIELDS]  # from the very start


def test_a_slow_foxglove_client_at_1000x_loses_no_message(sim_log):
    """Played 1000 times faster than recorded to a client that reads one message every 0.5 ms:
    the client falls behind but receives every message of the log, and the server, once the
    client has left, ends by itself and says nothing was lost."""
    websockets = pytest.importorskip("websockets")
    port = free_port(socket.SOCK_STREAM)
    total = sum(read_run(sim_log).counts.values())
    proc = acv("replay", str(sim_log), "--foxglove", "--port", str(port), "--speed", "1000")

    async def client() -> int:
        for _ in range(200):
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                              max_queue=1)
                break
            except OSError:
                await asyncio.sleep(0.1)
        channels: dict[str, dict] = {}
        while len(channels) < len(read_run(sim_log).counts):
            msg = json.loads(await ws.recv())
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(channels.values())]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        got = 0
        while got < total:
            msg = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(msg, bytes) and msg[0] == 1:
                got += 1
                await asyncio.sleep(0.0005)
        await ws.close()
        return got

    try:
        got = asyncio.run(asyncio.wait_for(client(), 60))
        out, err = proc.communicate(timeout=30)  # ends by itself once its client has gone
    finally:
        if proc.poll() is None:
            proc.kill()
    assert got == total
    assert proc.returncode == 0, err
    assert f"{total} messages sent to 1 client(s); no client lost a message" in out


def test_mavlink_resend_needs_confirmation_and_sends_the_recorded_frames(hil_log):
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    refused = _acv("replay", str(hil_log), "--mavlink", "udpout:127.0.0.1:9")
    assert refused.returncode == 2 and "--confirm-send" in refused.stderr
    port = free_port()
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", port))
    sink.settimeout(0.5)
    t0 = time.monotonic()
    proc = acv("replay", str(hil_log), "--mavlink", f"udpout:127.0.0.1:{port}", "--confirm-send", "--speed", "4")
    parser = mavlink.MAVLink(None)
    got = []
    while proc.poll() is None or time.monotonic() - t0 < 3:
        try:
            got += parser.parse_buffer(sink.recv(65536)) or []
        except TimeoutError:
            if proc.poll() is not None:
                break
    proc.communicate(timeout=30)
    sink.close()
    recorded = len(read_run(hil_log).messages["/mavlink/tx"])
    assert len(got) == recorded
    assert sum(m.get_type() == "RC_CHANNELS_OVERRIDE" for m in got) >= 200


def test_a_short_hil_runs_reference_path_is_drawn_for_its_own_duration(hil_log):
    """`acv hil --duration 4` on a 60 s scenario: /acv/reference_path ends where the reference
    is at 4 s, not at 60 s (decoded by mcap-protobuf-support, foxglove.SceneUpdate)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from controller_runtime.scenario import parse_scenario

    with open(hil_log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        (_, _, _, update), = list(reader.iter_decoded_messages(topics=["/acv/reference_path"]))
    points = update.entities[0].lines[0].points
    scenario = parse_scenario(read_run(hil_log).scenario())  # the run's scenario, as the log holds it
    assert scenario.duration > 30
    ref, out = scenario.build_reference(), [0.0] * 6
    ref.sample(4.0, out)
    assert (points[-1].x, points[-1].y) == pytest.approx((out[0], out[1]), abs=1e-9)
