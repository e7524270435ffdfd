"""What a streaming pass read, against what the file's own summary says it holds (MCAP's Chunk
Index and Statistics records): chunks in another order or twice (swapped or duplicated in the
file), messages the summary counts that the pass did not meet, or the other way round. Each
chunk's CRC and the data section's CRC (which covers the records outside the chunks:
attachments, metadata) say a record's bytes are damaged; this says records were moved."""

from __future__ import annotations

import zlib
from pathlib import Path

ChunkKey = tuple[int, int, int]  # message start time, message end time, uncompressed size


def attachment_damage(f, index) -> str:
    """'' when the attachment record that `index` (an AttachmentIndex) points at has the CRC it
    carries (0: none written). The mcap library skips that CRC when it reads an attachment."""
    f.seek(index.offset)
    record = f.read(index.length)
    if len(record) != index.length or len(record) < 13:
        return f"attachment {index.name}: cut short"
    stored = int.from_bytes(record[-4:], "little")
    if stored and zlib.crc32(record[9:-4]) != stored:
        return f"attachment {index.name}: CRC mismatch (its bytes are damaged)"
    return ""


FOOTER_BYTES = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


def summary_damage(f, size: int) -> str:
    """'' when the summary section has the CRC the footer carries (0: none written): the footer's
    CRC covers every byte from the summary's start up to its own summary_crc field."""
    if size < 8 + FOOTER_BYTES + 8:
        return "no footer"
    f.seek(size - 8 - FOOTER_BYTES)
    footer = f.read(FOOTER_BYTES)
    if footer[0] != 0x02:
        return "no footer record before the closing magic"
    start = int.from_bytes(footer[9:17], "little")
    stored = int.from_bytes(footer[25:29], "little")
    if not start or not stored:
        return ""
    if not 8 <= start <= size - 8 - FOOTER_BYTES:
        return f"the footer's summary start {start} lies outside the file"
    f.seek(start)
    covered = f.read(size - 8 - FOOTER_BYTES - start) + footer[:25]
    return "" if zlib.crc32(covered) == stored else "summary CRC mismatch: the summary section is damaged"


def chunk_key(chunk) -> ChunkKey:
    """What identifies a chunk, read from its Chunk record or from its Chunk Index."""
    return chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size


def chunk_keys(summary) -> list[ChunkKey]:
    """The chunks of the summary's Chunk Index records, in the order they lie in the file."""
    return [chunk_key(c) for c in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)]


def against_summary(path: Path, summary, summary_error: str, indexed: list[ChunkKey], chunks: list[ChunkKey],
                    counts: dict[int, int], topics: dict[int, str],
                    read_errors: tuple[type[BaseException], ...]) -> list[str]:
    """The differences between a complete pass and the summary (`summary`, as the pass's reader
    read it, or why it could not), in words ([] when they agree)."""
    try:
        with open(path, "rb") as f:
            damage = summary_damage(f, path.stat().st_size)
            if damage:
                return [damage]  # its indexes and counts cannot be trusted: nothing to compare with
            if summary_error:
                return [f"the summary cannot be read ({summary_error})"]
            if summary is None:
                return []  # a file written without one: nothing to compare
            found = [d for d in (attachment_damage(f, i) for i in summary.attachment_indexes) if d]
    except read_errors as exc:
        return [f"the summary cannot be read ({type(exc).__name__}: {exc})"]
    if indexed and len(indexed) != len(chunks):  # chunks out of order are said as the pass meets them
        moved = sum(a != b for a, b in zip(indexed, chunks, strict=False)) + abs(len(indexed) - len(chunks))
        found.append(f"{len(chunks)} chunks read where the summary indexes {len(indexed)} ({moved} differ): chunks "
                     "duplicated or lost")
    if summary.statistics is not None:
        expected = dict(summary.statistics.channel_message_counts)
        for cid in sorted(set(expected) | set(counts)):
            if expected.get(cid, 0) != counts.get(cid, 0):
                found.append(f"{topics.get(cid, f'channel {cid}')}: {counts.get(cid, 0)} messages read, the summary "
                             f"counts {expected.get(cid, 0)}")
    return found
