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


def _chunk_data_spans(path) -> list[tuple[int, int]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return [(i.chunk_start_offset + 60, i.chunk_start_offset + i.chunk_length) for i in summary.chunk_indexes]


def test_a_flipped_bit_anywhere_is_never_read_as_a_complete_log(log, tmp_path, capsys):
    _, data, original = log
    rng = random.Random(12)
    bad, complete = tmp_path / "flipped.mcap", 0
    for _ in range(FLIPS):
        flipped = bytearray(data)
        flipped[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        bad.write_bytes(flipped)
        status, text = _replay(bad, capsys)  # an exception here fails the test
        assert status in (0, 2), text
        if "file: complete" in text:
            complete += 1
            got = read_run(bad)
            assert np.array_equal(got.ticks, original.ticks) and got.metadata == original.metadata
    assert complete < FLIPS  # most flips land in the chunks and are caught


def test_a_flip_inside_a_chunk_names_the_skipped_chunk_and_keeps_the_others(log, tmp_path):
    path, data, original = log
    spans = _chunk_data_spans(path)
    start, end = spans[len(spans) // 2]
    flipped = bytearray(data)
    flipped[(start + end) // 2] ^= 0x10
    bad = tmp_path / "chunk.mcap"
    bad.write_bytes(flipped)
    run = acv_run("replay", str(bad))
    assert run.returncode == 0 and "Traceback" not in run.stderr
    assert "damaged: chunk" in run.stdout and "file: complete" not in run.stdout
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
        assert status in (0, 2), text
        assert "file: complete" not in text
        if status == 0:
            got = read_run(cut)
            assert np.array_equal(got.ticks, original.ticks[: got.ticks.size])  # a prefix, exactly
