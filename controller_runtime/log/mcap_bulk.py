"""A run of tick messages into the open MCAP chunk at once: the records built with NumPy and
written where `mcap.Writer.add_message` writes them one by one, with the same message index
entries, chunk times and statistics, and the chunk closed after the same message, so the file is
the same byte for byte (tests/test_sim_log.py compares the two). mcap's Writer has no public call
for this: `TickBulk.of(writer)` reads its internals (mcap 1.x) and is None where they are not as
expected, and the log writer then adds its messages one by one."""

from __future__ import annotations

from typing import Any

import numpy as np
from mcap.opcode import Opcode
from mcap.records import MessageIndex

_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, record length, channel, sequence, log time, publish time


class _PackedIndex(MessageIndex):
    """The tick channel's message index, its (time, offset) pairs packed at once (the same bytes
    as MessageIndex.write, two struct calls a message there)."""

    def write(self, stream: Any) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(np.asarray(self.records, dtype="<u8").tobytes())
        stream.finish_record()


def _records(width: int) -> np.dtype:
    return np.dtype({"names": ["op", "length", "channel", "sequence", "log", "publish", "cdr", "row"],
                     "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8", "V4", ("<f8", (width,))],
                     "offsets": [0, 1, 9, 11, 15, 23, 31, 35], "itemsize": _HEAD + 4 + 8 * width})


class TickBulk:
    def __init__(self, writer: Any) -> None:
        self.writer = writer
        self.chunk_size = writer._Writer__chunk_size
        self.finalize = writer._Writer__maybe_finalize_chunk
        self.stats = writer._Writer__statistics

    @classmethod
    def of(cls, writer: Any) -> TickBulk | None:
        from mcap.writer import Writer

        if type(writer) is not Writer:  # a wrapper (the live tee) must see every message
            return None
        try:
            bulk, chunk = cls(writer), writer._Writer__chunk_builder  # None without chunking
        except AttributeError:
            return None
        uses = [(chunk, "message_indices"), (chunk, "num_messages"), (chunk, "message_start_time"),
                (getattr(chunk, "record_writer", None), "count"), (getattr(chunk, "record_writer", None), "write"),
                *((bulk.stats, name) for name in ("channel_message_counts", "message_count", "message_start_time"))]
        return bulk if all(hasattr(obj, name) for obj, name in uses) else None  # what add() reads and writes

    def add(self, channel_id: int, stamps: list[int], rows: np.ndarray, header: bytes, sequence: int) -> None:
        """One message per row: CDR `header` + the row's float64, log and publish time its stamp."""
        n = len(stamps)
        if n == 0:
            return
        rec = np.empty(n, dtype=_records(rows.shape[1]))
        size = rec.dtype.itemsize
        rec["op"], rec["length"], rec["channel"] = Opcode.MESSAGE, size - 9, channel_id
        rec["sequence"] = np.arange(sequence, sequence + n, dtype=np.int64)
        rec["log"] = rec["publish"] = stamps
        rec["cdr"], rec["row"] = header, rows
        raw, stats, i = memoryview(rec.tobytes()), self.stats, 0
        while i < n:
            chunk = self.writer._Writer__chunk_builder
            start = chunk.record_writer.count
            j = min(n - i, max(1, (self.chunk_size - start) // size + 1))  # the chunk closes after message j
            part = stamps[i:i + j]
            low, high = min(part), max(part)
            chunk.message_start_time = low if chunk.num_messages == 0 else min(chunk.message_start_time, low)
            chunk.message_end_time = max(chunk.message_end_time, high)
            if not chunk.message_indices.get(channel_id):
                chunk.message_indices[channel_id] = _PackedIndex(channel_id=channel_id, records=[])
            chunk.message_indices[channel_id].records.extend(zip(part, range(start, start + j * size, size),
                                                                 strict=True))
            chunk.num_messages += j
            chunk.record_writer.write(raw[i * size:(i + j) * size])
            stats.message_start_time = low if stats.message_count == 0 else min(stats.message_start_time, low)
            stats.message_end_time = max(stats.message_end_time, high)
            stats.channel_message_counts[channel_id] += j
            stats.message_count += j
            self.finalize()
            i += j
