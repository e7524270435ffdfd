"""The MCAP log of `acv sim`, read with decoders the project did not write (mcap-ros2-support's
CDR decoder, mcap-protobuf-support for the Foxglove schemas), and the command's behaviour on
Ctrl-C, on kill -9 and on bad input."""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import acv, acv_run, log_messages, read_if_ready, wait_for_ticks
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory

from controller_runtime.control import STATE_NAMES
from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import PlantFMU, run_cosim
from controller_runtime.scenario import load_scenario, with_overrides


@pytest.fixture(scope="module")
def paper_log(tmp_path_factory, fmu3):
    scenario = with_overrides(load_scenario("paper"), duration=2.0)
    path = tmp_path_factory.mktemp("log") / "paper.mcap"
    result = run_cosim(scenario, path, fmu_path=fmu3)
    assert result.status == "completed"
    return scenario, path


def test_every_message_decodes_with_standard_decoders(paper_log):
    _, path = paper_log
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), ProtobufDecoderFactory()])
        summary = reader.get_summary()
        schemas = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
        for _schema, channel, _message, _decoded in reader.iter_decoded_messages():  # every message decodes
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/acv/tick"])]
    assert counts["/acv/tick"] == 2000
    assert 0 < counts["/tf"] <= 2000 / 20 + 1  # at most 50 Hz
    assert counts["/acv/reference_path"] == 1
    assert schemas["/tf"].name == "foxglove.FrameTransform" and schemas["/tf"].encoding == "protobuf"
    assert schemas["/acv/reference_path"].name == "foxglove.SceneUpdate"
    assert schemas["/acv/tick"].encoding == "ros2msg"
    assert [f for f in dir(decoded[0]) if f in TICK_FIELDS] and all(hasattr(decoded[0], f) for f in TICK_FIELDS)
    ours = read_run(path).ticks
    for i in (0, 1, 999, 1999):
        assert [getattr(decoded[i], f) for f in TICK_FIELDS] == [float(ours[f][i]) for f in TICK_FIELDS]


def test_tick_log_holds_exactly_what_the_controller_computed_and_sent(paper_log, fmu3):
    scenario, path = paper_log
    ticks = read_run(path).ticks
    # (1) a fresh controller fed the logged states reproduces every logged command bit for bit
    controller, reference = scenario.build_controller(), scenario.build_reference()
    ref = [0.0] * 6
    for row in ticks:
        reference.sample(row["t"], ref)
        thrust, delta, d = controller.step(row["t"], [row[f] for f in STATE_NAMES], ref)
        assert (thrust, delta) == (row["thrust"], row["delta"])
        assert (d.s1, d.s2, d.e_u, d.x_d) == (row["s1"], row["s2"], row["e_u"], row["x_d"])
    # (2) the logged commands, sent open loop to a fresh FMU, reproduce every logged state
    with PlantFMU(fmu3, scenario.plant_parameters()) as plant:
        for k, row in enumerate(ticks):
            assert list(plant.read_outputs())[:6] == [row[f] for f in STATE_NAMES]
            plant.set_inputs(row["thrust"], row["delta"])
            plant.advance_to((k + 1) * (1.0 / scenario.plant_rate))  # the runtime's own t0 + k*h


def test_metadata_and_attachments_describe_the_run(paper_log, fmu3):
    scenario, path = paper_log
    record = read_run(path)
    meta = record.metadata["acv.run"]
    resolved = meta["scenario"]
    assert resolved["name"] == "paper" and resolved["duration"] == 2.0
    assert resolved["controller"]["type"] == "fxtsmc" and resolved["controller"]["alpha"] == 4.0
    assert meta["fmu_instantiation_token"].startswith("{") and meta["fmpy_version"]
    assert meta["git_revision"]
    assert record.attachments["paper.toml"].decode() == scenario.source
    assert record.attachments[fmu3.name] == fmu3.read_bytes()
    name, encoding, data, message_encoding = record.topics["/tf"]
    from mcap.records import Schema

    schema = Schema(id=0, name=name, encoding=encoding, data=data)
    decode = ProtobufDecoderFactory().decoder_for(message_encoding, schema)
    tf = decode(record.messages["/tf"][10][1])
    yaw = 2 * math.atan2(tf.rotation.z, tf.rotation.w)
    row = record.ticks[record.tick_log_ns == tf.timestamp.seconds * 10**9 + tf.timestamp.nanos][0]
    assert math.remainder(yaw - row["theta"], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert (tf.translation.x, tf.translation.y) == (row["x"], row["y"])


def test_bad_scenario_file_names_its_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[initial]\nx = 1.0\nz = 2.0\n')
    proc = acv("sim", "--config", str(bad), "--out", str(tmp_path / "x.mcap"))
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "initial.z" in err and "Traceback" not in err
    bad.write_text('[controller]\nalpha = -4.0\n')
    proc = acv("sim", "--config", str(bad))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "controller.alpha" in err and "Traceback" not in err
    bad.write_text('duration = "ten"\n')
    proc = acv("sim", "--config", str(bad))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "duration" in err


def test_ctrl_c_leaves_a_finished_log(tmp_path):
    path = tmp_path / "interrupted.mcap"
    proc = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "30", "--out", str(path))
    wait_for_ticks(path)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()  # a finished file has its summary
    assert summary is not None
    record = read_run(path)
    assert record.complete
    assert 500 < record.ticks.size < 30_000
    assert any("interrupted" in m for m in log_messages(record))


def test_killed_run_loses_at_most_its_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "30", "--out", str(path),
               start_new_session=True)
    wait_for_ticks(path)
    time.sleep(1.5)
    killed_ns = time.time_ns()
    os.killpg(proc.pid, signal.SIGKILL)  # the control process and its log writer, at once
    proc.wait(timeout=30)
    for leaked in Path("/dev/shm").glob(f"acv_ring_{proc.pid}_*"):  # nobody was left to unlink it
        leaked.unlink()
    record = read_run(path)
    assert not record.complete
    assert record.ticks.size > 0
    start_ns = record.tick_log_ns[0] - round(record.ticks["t"][0] * 1e9)
    run_time_at_kill = (killed_ns - start_ns) / 1e9
    lost = run_time_at_kill - record.ticks["t"][-1]
    # the writer flushes every 0.5 s; the rest is room for a 1 kHz loop and its writer starved for a
    # moment by the other pytest worker on a 2-CPU machine (a log flushed only at the end loses 2.5 s)
    assert lost < 1.5, f"lost {lost:.3f} s of a {run_time_at_kill:.3f} s run"
    assert np.all(np.diff(record.ticks["t"]) > 0)


def test_writer_finishes_the_log_when_the_control_process_dies(tmp_path):
    path = tmp_path / "orphan.mcap"
    proc = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "30", "--out", str(path))
    wait_for_ticks(path)
    os.kill(proc.pid, signal.SIGKILL)  # the control process alone
    proc.wait(timeout=30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        record = read_if_ready(path)
        if record is not None and record.complete:
            break
        time.sleep(0.1)
    assert record is not None and record.complete and record.ticks.size >= 200


def test_the_flown_path_is_drawn_at_least_every_2_s_in_bounded_memory(tmp_path):
    """/acv/flown_path (foxglove.SceneUpdate, decoded by mcap-protobuf-support): the craft's path
    so far, a message at least every 2 s of run time and one at the end holding the whole run,
    its points on the logged states, never more than FlownPath.MAX_POINTS."""
    from controller_runtime.log.messages import FlownPath

    log = tmp_path / "path.mcap"
    assert acv_run("sim", "--scenario", "vehicle", "--duration", "90", "--out", str(log)).returncode == 0
    ticks = read_run(log).ticks
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoderFactory()])
        updates = [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=["/acv/flown_path"])]
    times = np.array([ns for ns, _ in updates]) / 1e9
    assert np.diff(times).max() <= 2.0 and len(updates) >= 90 / 1.5
    final = [(p.x, p.y) for p in updates[-1][1].entities[0].lines[0].points]
    assert updates[-1][1].entities[0].id == "flown" and len(final) <= FlownPath.MAX_POINTS
    assert final[0] == (float(ticks["x"][0]), float(ticks["y"][0]))
    logged = set(zip(ticks["x"].tolist(), ticks["y"].tolist(), strict=True))
    assert all(p in logged for p in final)  # every point is a state the craft was in
    span = np.hypot(ticks["x"][-1] - final[-1][0], ticks["y"][-1] - final[-1][1])
    assert span < 0.15  # the last point is within one spacing of the end (0.36 m/s x 0.4 s at most)
    path = FlownPath()
    for k in range(1_000_000):  # 14 hours at 20 Hz: still bounded, and spread over all of it
        path.add(k * 0.05, float(k), 0.0)
    assert len(path.points) <= FlownPath.MAX_POINTS and path.points[-1][0] > 0.99e6


@pytest.mark.parametrize("kill_after", [0.05, 0.13, 0.31])
def test_a_helper_killed_in_the_middle_of_a_send_loses_only_its_own_frames(tmp_path, kill_after):
    """A SITL physics process sends its frames on a channel of its own (RunLog.helper): killed
    while a 1 MB batch is half in its pipe, it leaves that channel broken, and the log the
    control process goes on writing loses nothing of its own."""
    import multiprocessing as mp

    from controller_runtime.log.writer import LogSpec, RunLog

    spec = LogSpec(path=tmp_path / "helper.mcap", start_ns=time.time_ns(), helpers=1,
                   extra_channels=[("/helper", "acv_msgs/msg/Blob", "cdr", "uint8[] data\n")])
    log = RunLog(spec, realtime=True)

    def helper() -> None:
        frames = log.helper(0)
        while True:  # batches of 64 frames of 16 KB: each put is 1 MB through a 64 KB pipe
            frames.frame("/helper", time.time_ns(), b"\x00\x01\x00\x00" + bytes(16384))

    child = mp.get_context("fork").Process(target=helper)
    child.start()
    time.sleep(kill_after)
    os.kill(child.pid, signal.SIGKILL)
    child.join()
    n = 2000
    for k in range(n):
        log.row[0] = k * 1e-3
        log.push()
        if k % 500 == 0:
            log.event(k * 1e-3, "info", f"tick {k}")
        time.sleep(0.0002)
    result = log.close({"status": "completed"})
    assert "error" not in result, result
    record = read_run(spec.path)
    assert record.complete and record.ticks.size == n and np.array_equal(record.ticks["t"], np.arange(n) * 1e-3)
    assert [m for m in log_messages(record) if m.startswith("tick")] == [f"tick {k}" for k in range(0, n, 500)]
    assert record.result()["status"] == "completed"


def test_ticks_added_as_runs_make_the_same_file_as_one_by_one(paper_log, tmp_path):
    """log.mcap_bulk against mcap's own add_message: the same ticks (the paper run's rows, their
    times shifted so that half-nanoseconds round both ways) through the writer with and without
    it, across several chunks, /tf and the flown path between the runs: the same bytes."""
    import io

    from controller_runtime.log.mcap_bulk import TickBulk
    from controller_runtime.log.writer import LogSpec
    from controller_runtime.log.writer_process import _Writer

    ticks = read_run(paper_log[1]).ticks
    one = np.column_stack([ticks[name] for name in TICK_FIELDS]).astype(float)
    rows = np.vstack([one + np.eye(1, one.shape[1]) * 2.0 * k for k in range(6)])  # 12 s of ticks
    rows[:, 0] += 0.5e-9
    files = []
    for bulk in (True, False):
        stream = io.BytesIO()
        w = _Writer(LogSpec(path=tmp_path / "x.mcap", start_ns=1_700_000_000_000_000_001, metadata={}), stream)
        assert (w.bulk is not None) is True  # mcap's internals are as log.mcap_bulk reads them
        if not bulk:
            w.bulk = None
        for i in range(0, rows.shape[0], 3000):
            w.ticks_out(rows[i:i + 3000], epoch_ns=7)
        w.mcap.finish()
        files.append(stream.getvalue())
    assert len(files[0]) > 4 * 256 * 1024 and files[0] == files[1]
    assert TickBulk.of(object()) is None  # anything else: one message at a time

    class Tee:  # as log.live.LiveTee wraps the writer: its live clients must see every tick
        def __init__(self, inner) -> None:
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

    assert TickBulk.of(Tee(w.mcap)) is None
