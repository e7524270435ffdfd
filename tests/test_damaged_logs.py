"""Damaged and truncated logs, as a failing disk or a killed copy leaves them: `acv replay` never
shows a traceback, and never calls a file complete while what it read differs from what was
written (every chunk's CRC and the data section's CRC are checked)."""

from __future__ import annotations

import random

import numpy as np
import pytest
from conftest import acv_run
from mcap.reader import make_reader

from controller_runtime.cli import main
from controller_runtime.log.reader import read_run

DAMAGED = 11  # the README's exit status for a damaged or truncated log
FLIPS = 60
CUTS = 20


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("damaged") / "run.mcap"
    assert acv_run("sim", "--duration", "2", "--out", str(path)).returncode == 0
    return path, path.read_bytes(), read_run(path)


def _replay(path, capsys) -> tuple[int, str]:
    status = main(["replay", str(path)])
    out, err = capsys.readouterr()
    return status, out + err


def _chunk_data_spans(path, ticks: bool = False) -> list[tuple[int, int]]:
    """The data spans of the log's chunks (with `ticks`, of those that hold ticks: which do depends
    on when the writer flushed, so on the machine's load; a middle chunk of scenes and transforms
    alone was seen)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    tick = next(c.id for c in summary.channels.values() if c.topic == "/acv/tick")
    return [(i.chunk_start_offset + 60, i.chunk_start_offset + i.chunk_length) for i in summary.chunk_indexes
            if not ticks or tick in i.message_index_offsets]


def _flip_in_middle_chunk(path, out, ticks: bool = False) -> int:
    """A copy of the log at `out` with one bit flipped inside its middle chunk (of those that hold
    ticks, with `ticks`); how many such chunks the log has."""
    spans = _chunk_data_spans(path, ticks)
    start, end = spans[len(spans) // 2]
    flipped = bytearray(path.read_bytes())
    flipped[(start + end) // 2] ^= 0x10
    out.write_bytes(flipped)
    return len(spans)


def test_a_flipped_bit_anywhere_is_never_read_as_a_complete_log(log, tmp_path, capsys):
    _, data, original = log
    rng = random.Random(12)
    bad, complete = tmp_path / "flipped.mcap", 0
    for _ in range(FLIPS):
        flipped = bytearray(data)
        flipped[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        bad.write_bytes(flipped)
        status, text = _replay(bad, capsys)  # an exception here fails the test
        assert status in (0, 2, DAMAGED), text
        assert (status == 0) == ("file: complete" in text), text  # a script can tell from the status alone
        if "file: complete" in text:
            complete += 1
            got = read_run(bad)
            assert np.array_equal(got.ticks, original.ticks) and got.metadata == original.metadata
    assert complete < FLIPS  # most flips land in the chunks and are caught


def test_a_flip_inside_a_chunk_names_the_skipped_chunk_and_keeps_the_others(log, tmp_path):
    path, _, original = log
    bad = tmp_path / "chunk.mcap"
    _flip_in_middle_chunk(path, bad, ticks=True)
    run = acv_run("replay", str(bad))
    assert run.returncode == DAMAGED and "Traceback" not in run.stderr
    assert "damaged: chunk" in run.stdout and "file: complete" not in run.stdout
    assert "the log is damaged or truncated" in run.stderr
    got = read_run(bad)
    assert 0 < got.ticks.size < original.ticks.size
    assert np.isin(got.ticks["t"], original.ticks["t"]).all()  # what is kept is what was written


def test_a_log_cut_anywhere_replays_what_it_holds(log, tmp_path, capsys):
    _, data, original = log
    rng = random.Random(3)
    cut = tmp_path / "cut.mcap"
    for n in sorted(rng.randrange(len(data)) for _ in range(CUTS)):
        cut.write_bytes(data[:n])
        status, text = _replay(cut, capsys)
        assert status in (2, DAMAGED), text
        assert "file: complete" not in text
        if status == DAMAGED:
            got = read_run(cut)
            assert np.array_equal(got.ticks, original.ticks[: got.ticks.size])  # a prefix, exactly


def _rewrite(src, dst, chunked: bool = True, chunk_size: int = 1 << 20, metadata_last: bool = False,
             metadata=None) -> None:
    """The log rewritten by mcap's own Writer, as another tool would write it."""
    from mcap.writer import Writer

    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        messages = [(ch.id, m) for _, ch, m in reader.iter_messages(log_time_order=False)]
    with open(dst, "wb") as out:
        w = Writer(out, use_chunking=chunked, chunk_size=chunk_size)
        w.start(profile="", library="another writer")
        schemas = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channels = {cid: w.register_channel(c.topic, c.message_encoding, schemas.get(c.schema_id, 0))
                    for cid, c in summary.channels.items()}
        meta = [(name, metadata(values)) for name, values in meta] if metadata else meta
        for name, values in [] if metadata_last else meta:
            w.add_metadata(name, values)
        for cid, m in messages:
            w.add_message(channels[cid], m.log_time, m.data, m.publish_time, m.sequence)
        for name, values in meta if metadata_last else []:
            w.add_metadata(name, values)
        w.finish()


def test_logs_from_other_writers_are_read_whole(log, tmp_path):
    path, _, original = log
    unchunked, late_meta = tmp_path / "unchunked.mcap", tmp_path / "late-meta.mcap"
    _rewrite(path, unchunked, chunked=False)  # the MCAP spec allows messages outside chunks
    _rewrite(path, late_meta, chunk_size=4096, metadata_last=True)  # acv.run after every message
    for other in (unchunked, late_meta):
        got = read_run(other)
        assert np.array_equal(got.ticks, original.ticks)
        run = acv_run("replay", str(other), "--verify", "--export", "csv", str(tmp_path / other.stem))
        assert run.returncode == 0, run.stderr
        assert f"verify: {original.ticks.size} ticks reproduced bit for bit" in run.stdout
        rows = (tmp_path / other.stem / "ticks.csv").read_text().count("\n") - 1
        assert rows == original.ticks.size


def test_crafted_metadata_values_are_named_not_a_traceback(log, tmp_path):
    path, _, _ = log
    crafted = tmp_path / "crafted.mcap"
    _rewrite(path, crafted, metadata=lambda values: {k: "[1,2]" for k in values})
    for args in ((), ("--verify",), ("--plot", str(tmp_path / "figs")), ("--export", "csv", str(tmp_path / "csv"))):
        run = acv_run("replay", str(crafted), *args)
        assert "Traceback" not in run.stdout + run.stderr, run.stderr
        assert run.returncode in (2, DAMAGED), run.stderr
    assert "acv.result holds values acv never writes" in acv_run("replay", str(crafted)).stdout


def test_truncated_and_unfinished_logs_never_verify_as_passed(log, tmp_path):
    path, data, _ = log
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:3000])  # header, schemas and metadata only: no tick survives
    run = acv_run("replay", str(cut), "--verify")
    assert run.returncode != 0 and "no ticks to verify" in run.stderr, run.stdout + run.stderr
    half = tmp_path / "half.mcap"
    half.write_bytes(data[: _chunk_data_spans(path)[-1][1] + 10])  # as a log still being written looks: no end
    run = acv_run("replay", str(half), "--verify")
    assert run.returncode == DAMAGED and "ticks reproduced bit for bit" in run.stdout, run.stderr


def test_a_skipped_chunk_is_a_gap_in_verify_not_a_false_divergence(log, tmp_path):
    """Each chunk damaged in turn: one of ticks is a gap that verify stops at (or starts after),
    one of other topics alone is none (the ticks around it verify), and the channels whose records
    it held are read from the summary's copies; the damage is named once, as the chunk's."""
    path, data, original = log
    bad = tmp_path / "gap.mcap"
    spans, ticks = _chunk_data_spans(path), _chunk_data_spans(path, ticks=True)
    assert len(spans) > len(ticks) >= 1  # the first chunk holds the schemas and channels, no ticks
    for span in spans:
        flipped = bytearray(data)
        flipped[sum(span) // 2] ^= 0x10
        bad.write_bytes(flipped)
        run = acv_run("replay", str(bad), "--verify")
        text = run.stdout + run.stderr
        assert run.returncode == DAMAGED and "FAILED" not in run.stderr, text
        assert run.stdout.count("damaged: ") == 1 + run.stdout.count("messages read, the summary counts"), text
        assert "after the end of the log" not in text and "data section CRC" not in text, text
        if span in ticks:
            assert "a damaged chunk" in run.stdout, text
        else:
            assert f"verify: {original.ticks.size} ticks reproduced bit for bit" in run.stdout, text
    long_log = tmp_path / "long.mcap"  # a gap in the middle: verified up to it, and said so
    assert acv_run("sim", "--duration", "6", "--out", str(long_log)).returncode == 0
    assert _flip_in_middle_chunk(long_log, bad, ticks=True) >= 3
    run = acv_run("replay", str(bad), "--verify")
    assert run.returncode == DAMAGED and "FAILED" not in run.stderr, run.stdout + run.stderr
    checked = int(run.stdout.split("verify: ")[1].split()[0])
    assert 0 < checked < 6000 and "a damaged chunk was skipped after t =" in run.stdout


def test_appended_bytes_are_named(log, tmp_path):
    _path, data, _ = log
    for name, tail in (("two.mcap", data), ("garbage.mcap", b"not mcap at all\n")):
        joined = tmp_path / name
        joined.write_bytes(data + tail)
        run = acv_run("replay", str(joined))
        assert run.returncode == DAMAGED and "after the end of the log" in run.stdout, run.stdout
        assert ("another MCAP file" in run.stdout) == (name == "two.mcap")
