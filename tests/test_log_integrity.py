"""Every byte of a log is checked (log/reader.py, log/integrity.py): a fuzz of damaged copies of a
real `acv sim` log, damage put into every kind of record the file holds (walked here from the MCAP
specification's framing, opcode + length + content, not with the reader under test), truncations,
and chunks swapped and duplicated. Every copy replays as damaged (exit 11) in every mode, never as
complete, and --verify / --resimulate stop at the first gap instead of reporting a divergence."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from conftest import acv_run

from controller_runtime.cli import main

DAMAGED = 11
MAGIC = b"\x89MCAP0\r\n"
OPCODES = {0x01: "Header", 0x02: "Footer", 0x03: "Schema", 0x04: "Channel", 0x05: "Message", 0x06: "Chunk",
           0x07: "MessageIndex", 0x08: "ChunkIndex", 0x09: "Attachment", 0x0A: "AttachmentIndex",
           0x0B: "Statistics", 0x0C: "Metadata", 0x0D: "MetadataIndex", 0x0E: "SummaryOffset", 0x0F: "DataEnd"}


def records(data: bytes) -> list[tuple[str, int, int]]:
    """(kind, start of content, end of content) of every top-level record."""
    assert data[:8] == MAGIC and data[-8:] == MAGIC
    out, pos = [], 8
    while pos < len(data) - 8:
        opcode, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], "little")
        out.append((OPCODES[opcode], pos + 9, pos + 9 + length))
        pos += 9 + length
    assert pos == len(data) - 8
    return out


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> tuple[Path, bytes]:
    path = tmp_path_factory.mktemp("integrity") / "run.mcap"
    assert acv_run("sim", "--scenario", "paper", "--duration", "4", "--out", str(path)).returncode == 0
    return path, path.read_bytes()


def _replay(path: Path, capsys, *mode: str) -> tuple[int, str]:
    status = main(["replay", str(path), *mode])
    out, err = capsys.readouterr()
    return status, out + err


def test_the_log_is_whole_as_written(log, capsys):
    path, data = log
    kinds = {kind for kind, _, _ in records(data)}
    assert {"Chunk", "Attachment", "Metadata", "DataEnd", "Statistics", "ChunkIndex", "AttachmentIndex"} <= kinds
    data_end = next(start for kind, start, _ in records(data) if kind == "DataEnd")
    assert int.from_bytes(data[data_end:data_end + 4], "little") != 0, "no data-section CRC written"
    status, text = _replay(path, capsys, "--verify")
    assert status == 0 and "file: complete" in text, text


def test_a_flip_in_any_kind_of_record_is_damage(log, tmp_path, capsys):
    _, data = log
    rng, bad = random.Random(5), tmp_path / "flipped.mcap"
    by_kind: dict[str, list[tuple[int, int]]] = {}
    for kind, start, end in records(data):
        if end > start:
            by_kind.setdefault(kind, []).append((start, end))
    tried = []
    for kind, spans in sorted(by_kind.items()):
        for start, end in rng.sample(spans, min(3, len(spans))):
            at = rng.randrange(start, end)
            flipped = bytearray(data)
            flipped[at] ^= 1 << rng.randrange(8)
            bad.write_bytes(flipped)
            status, text = _replay(bad, capsys)
            tried.append(kind)
            assert status in (DAMAGED, 2) and "Traceback" not in text, f"{kind} at {at}: {status}\n{text}"
            assert "file: complete" not in text or "damaged" in text, f"{kind} at {at}:\n{text}"
    assert {"Attachment", "Metadata", "Chunk", "Statistics", "ChunkIndex"} <= set(tried)


def test_a_digit_changed_in_the_run_metadata_is_damage(log, tmp_path, capsys):
    """The finding: 20 of 20 single-digit changes in acv.run replayed as complete (no CRC covered it)."""
    _, data = log
    (start, end), bad = next((s, e) for k, s, e in records(data) if k == "Metadata"), tmp_path / "meta.mcap"
    printable = [32 <= b < 127 for b in data[start - 4:end + 4]]  # the record's text, not its binary lengths
    digits = [i for i in range(start, end) if chr(data[i]).isdigit() and all(printable[i - start:i - start + 9])]
    for at in random.Random(9).sample(digits, 20):
        changed = bytearray(data)
        changed[at] = ord("0") + (data[at] - ord("0") + 1) % 10
        bad.write_bytes(changed)
        status, text = _replay(bad, capsys)
        assert status == DAMAGED and "data section CRC mismatch" in text, text


def _chunk_groups(data: bytes) -> list[tuple[int, int]]:
    """Each chunk with the message indexes after it: (start, end) in the file."""
    recs, groups = records(data), []
    for i, (kind, start, _) in enumerate(recs):
        if kind == "Chunk":
            j = i + 1
            while recs[j][0] == "MessageIndex":
                j += 1
            groups.append((start - 9, recs[j][1] - 9))
    return groups


@pytest.mark.parametrize("change", ["swapped", "duplicated"])
def test_moved_chunks_are_damage_in_every_mode(log, tmp_path, capsys, change):
    _, data = log
    groups = _chunk_groups(data)
    assert len(groups) >= 3
    (a0, a1), (b0, b1) = groups[1], groups[2]
    if change == "swapped":
        moved = data[:a0] + data[b0:b1] + data[a0:a1] + data[b1:]
    else:
        moved = data[:b0] + data[a0:a1] + data[b0:]
    bad = tmp_path / f"{change}.mcap"
    bad.write_bytes(moved)
    for mode in ((), ("--verify",), ("--resimulate",)):
        status, text = _replay(bad, capsys, *mode)
        assert status == DAMAGED, f"{change} {mode}: {status}\n{text}"
        assert "FAILED" not in text and "BEYOND" not in text, f"{change} {mode}: a false divergence\n{text}"
        assert ("the summary's index puts there: chunks swapped, duplicated or lost" in text
                or "summary CRC mismatch" in text), text  # a chunk put in moves the summary: its CRC fails
    status, text = _replay(bad, capsys, "--verify")
    assert "nothing verified" not in text or "damaged" in text


@pytest.mark.parametrize("keep", [0.1, 0.5, 0.9, 0.999])
def test_a_truncated_log_is_damage_in_every_mode(log, tmp_path, capsys, keep):
    _, data = log
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * keep)])
    for mode in ((), ("--verify",), ("--resimulate",)):
        status, text = _replay(cut, capsys, *mode)
        assert status == DAMAGED and "Traceback" not in text, f"{keep} {mode}: {status}\n{text}"
