"""Reads a run's MCAP log in one streaming pass, in memory that does not depend on the log's
length: ticks come out a chunk at a time, other messages one at a time. Complete, truncated
(a killed run) and damaged logs are all read as far as they go: every chunk's CRC, every
attachment's and the data section's CRC are checked, a damaged chunk is skipped and named, the
chunks and message counts met are checked against the file's summary (log.integrity), and the
reader says what it recovered."""

from __future__ import annotations

import json
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from zstandard import ZstdError

from controller_runtime.errors import UserError
from controller_runtime.log.integrity import against_summary, chunk_key, chunk_keys
from controller_runtime.log.messages import CDR_LE, TICK_DTYPE, TICK_TOPIC

RECORD_SIZE_LIMIT = 256 << 20  # no record of ours comes near this; a corrupt length must not allocate GBs
_TICK_BYTES = 4 + TICK_DTYPE.itemsize
# what a damaged file makes the mcap library raise (lz4 raises RuntimeError, zstandard ZstdError,
# struct struct.error)
_READ_ERRORS = (McapError, EOFError, ValueError, OSError, RuntimeError, struct.error, MemoryError, IndexError,
                KeyError, ZstdError)


@dataclass
class Ticks:
    """A batch of ticks (TICK_DTYPE) and their log times [ns]."""

    rows: np.ndarray
    log_ns: np.ndarray


@dataclass
class Other:
    """A message of any other topic."""

    topic: str
    log_ns: int
    data: bytes


def as_table(value: Any) -> dict:
    """A metadata value that must be a table: anything else (a crafted `[1, 2]`) reads as empty."""
    return value if isinstance(value, dict) else {}


def decode_metadata(values: dict[str, str]) -> dict[str, Any]:
    """acv metadata values are JSON texts; a value that is not (an older log) stays a string."""
    out: dict[str, Any] = {}
    for key, text in values.items():
        try:
            out[key] = json.loads(text)
        except ValueError:
            out[key] = text
    return out


class LogStream:
    """Iterate for Ticks and Other items, in file order. As the pass goes, `metadata`,
    `attachments`, `topics` and `counts` fill in; at the end `complete`, `damaged` and `error`
    say how the file ended."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise UserError(f"no log file at {self.path}")
        self.metadata: dict[str, dict[str, Any]] = {}
        self.attachments: dict[str, bytes] = {}
        self.topics: dict[str, tuple[str, str, bytes, str]] = {}  # topic -> schema name, encoding, data, msg enc
        self.counts: Counter = Counter()
        self.complete = False
        self.damaged: list[str] = []  # what was skipped, in words
        self.error = ""
        self.bad_ticks = 0  # /acv/tick messages of the wrong size or header
        self._channels: dict[int, Channel] = {}
        self._schemas: dict[int, Schema] = {}
        self._records = 0
        self._chunks: list[tuple[int, int, int]] = []  # each chunk met, as the summary's index keys it
        self._by_channel: Counter = Counter()
        self._summary = None  # the file's summary (mcap's Summary), read once, here
        self._summary_error = ""  # why it could not be read
        self._indexed: list[tuple[int, int, int]] | None = None  # the chunks in the summary's index, in file order
        self._misplaced = False  # a chunk was met where the summary's index puts another (said once)
        self._skipped = 0  # damaged chunks skipped
        self.tick_gap = False  # a skipped or lost chunk held ticks, or may have (verify stops there)
        self.preload_metadata()

    def scenario(self) -> dict:
        return as_table(as_table(self.metadata.get("acv.run")).get("scenario"))

    @property
    def intact(self) -> bool:
        """Complete, nothing skipped, nothing after its end: what was written is what is read."""
        return self.complete and not self.damaged and not self.bad_ticks

    def preload_metadata(self) -> None:
        """The metadata records through the summary's index, when the file has one: another writer
        may put `acv.run` after the messages, where a streaming pass meets it last. Without a
        summary (a truncated file) nothing is read here: mcap's fallback would be a second whole pass."""
        from mcap.reader import SeekingReader

        try:
            with open(self.path, "rb") as f:
                reader = SeekingReader(f, record_size_limit=RECORD_SIZE_LIMIT)
                self._summary = reader.get_summary()
                if self._summary is None:
                    return
                self._indexed = chunk_keys(self._summary)
                for record in reader.iter_metadata():
                    self.metadata.setdefault(record.name, decode_metadata(dict(record.metadata)))
        except _READ_ERRORS as exc:  # damaged: the streaming pass finds what there is
            if self._summary is None:
                self._summary_error = f"{type(exc).__name__}: {exc}"

    def __iter__(self) -> Iterator[Ticks | Other]:
        with open(self.path, "rb") as f:
            reader = StreamReader(f, emit_chunks=True, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT)
            try:
                for rec in reader.records:
                    self._records += 1
                    if isinstance(rec, Chunk):
                        yield from self._chunk(rec)
                    else:  # a message here is outside any chunk: an unchunked file, which the spec allows
                        yield from self._records_of((rec,))
            except CRCValidationError as exc:
                if isinstance(exc.record, DataEnd):
                    if not self._skipped:  # a skipped chunk is damage the data section's CRC sees too
                        self.damaged.append("data section CRC mismatch: a record outside the chunks is damaged")
                    yield from self._summary_section(f)
                else:
                    self.error = str(exc)
            except _READ_ERRORS as exc:
                self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            if self.complete:
                self._trailing(f)
        if self.complete and not self.error:
            topics = {cid: ch.topic for cid, ch in self._channels.items()}
            self.damaged += against_summary(self.path, self._summary, self._summary_error, self._indexed or [],
                                            self._chunks, self._by_channel, topics, _READ_ERRORS)
        if not self.complete and not self.error:
            self.error = "the file ends before its footer"
        if self._records == 0 and self.error:
            raise UserError(f"{self.path} is not a readable MCAP log ({self.error})")

    def _summary_section(self, f) -> Iterator[Ticks | Other]:
        """The records after a DataEnd whose CRC failed, up to the footer and the closing magic
        (mcap's reader stops at the failed check), so that what follows the log is still told apart."""
        try:
            for rec in StreamReader(f, skip_magic=True, emit_chunks=True, record_size_limit=RECORD_SIZE_LIMIT).records:
                self._records += 1
                yield from self._records_of((rec,))
        except _READ_ERRORS as exc:
            self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__

    def _trailing(self, f) -> None:
        """Bytes after the closing magic: another log appended (`cat a.mcap b.mcap`) or garbage."""
        end, size = f.tell(), self.path.stat().st_size
        if size > end:
            what = "another MCAP file" if f.read(8) == b"\x89MCAP0\r\n" else "bytes that are no MCAP"
            self.damaged.append(f"{size - end} bytes after the end of the log ({what}: appended, not read)")

    def _chunk(self, chunk: Chunk) -> Iterator[Ticks | Other]:
        key, at = chunk_key(chunk), len(self._chunks)
        self._chunks.append(key)
        if self._indexed is not None and (at >= len(self._indexed) or self._indexed[at] != key) and \
                not self._misplaced:  # said once, as it is met
            self._misplaced = self.tick_gap = True  # one may be lost: the ticks after it may not follow on
            self.damaged.append(f"chunk {at + 1} is not the one the summary's index puts there: chunks swapped, "
                                "duplicated or lost")
        try:
            records = breakup_chunk(chunk, validate_crc=True)
        except _READ_ERRORS as exc:
            span = f"{chunk.message_start_time / 1e9:.3f}..{chunk.message_end_time / 1e9:.3f} s (log time)"
            self.damaged.append(f"chunk {span} skipped: {exc}")
            self._skipped += 1
            self.tick_gap = self.tick_gap or self._held_ticks(key)
            return
        yield from self._records_of(records)

    def _held_ticks(self, key: tuple[int, int, int]) -> bool:
        """Whether the chunk of `key` held ticks, as the summary's Chunk Index says (the channels
        its message indexes name); True where the summary cannot say."""
        if self._summary is None:
            return True
        ticks = {cid for cid, ch in self._summary.channels.items() if ch.topic == TICK_TOPIC}
        found = [c for c in self._summary.chunk_indexes if chunk_key(c) == key]
        return len(found) != 1 or not ticks or bool(ticks & set(found[0].message_index_offsets))

    def _records_of(self, records) -> Iterator[Ticks | Other]:
        """Ticks gathered into one batch, every other record handled in order."""
        data: list[bytes] = []
        times: list[int] = []
        for rec in records:
            if isinstance(rec, Message):
                self._by_channel[rec.channel_id] += 1
            if isinstance(rec, Message) and self._topic(rec) == TICK_TOPIC:
                self.counts[TICK_TOPIC] += 1
                if len(rec.data) == _TICK_BYTES and rec.data[:4] == CDR_LE:
                    data.append(rec.data[4:])
                    times.append(rec.log_time)
                else:
                    self.bad_ticks += 1
            else:
                yield from self._record(rec)
        if data:
            yield Ticks(np.frombuffer(b"".join(data), dtype=TICK_DTYPE), np.array(times, dtype=np.int64))

    def _topic(self, msg: Message) -> str | None:
        ch = self._channels.get(msg.channel_id)
        if ch is None and self._summary is not None and msg.channel_id in self._summary.channels:
            ch = self._summary.channels[msg.channel_id]  # its record was in a damaged chunk: the summary's copy
            self._register(ch, self._schemas.get(ch.schema_id) or self._summary.schemas.get(ch.schema_id))
        return ch.topic if ch is not None else None

    def _register(self, channel: Channel, schema: Schema | None) -> None:
        self._channels[channel.id] = channel
        self.topics[channel.topic] = (schema.name, schema.encoding, schema.data, channel.message_encoding) \
            if schema else ("", "", b"", channel.message_encoding)

    def _record(self, rec) -> Iterator[Other]:
        if isinstance(rec, Message):
            topic = self._topic(rec)
            if topic is not None:
                self.counts[topic] += 1
                yield Other(topic, rec.log_time, rec.data)
        elif isinstance(rec, Schema):
            self._schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self._register(rec, self._schemas.get(rec.schema_id))
        elif isinstance(rec, Metadata):
            self.metadata[rec.name] = decode_metadata(dict(rec.metadata))
        elif isinstance(rec, Attachment):  # outside the chunks: its own CRC (log.integrity) and the data section's
            self.attachments[rec.name] = rec.data
        elif isinstance(rec, Footer):
            self.complete = True


@dataclass
class RunRecord:
    """A whole log in memory (tests and short logs): ticks, the other topics' messages, metadata."""

    path: Path
    ticks: np.ndarray
    tick_log_ns: np.ndarray
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    counts: Counter = field(default_factory=Counter)
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    topics: dict[str, tuple[str, str, bytes, str]] = field(default_factory=dict)
    complete: bool = True
    damaged: list[str] = field(default_factory=list)
    error: str = ""

    def scenario(self) -> dict:
        return as_table(as_table(self.metadata.get("acv.run")).get("scenario"))

    def result(self) -> dict:
        return self.metadata.get("acv.result", {})


def read_run(path: str | Path) -> RunRecord:
    stream = LogStream(path)
    rows, times, messages = [], [], {}
    for item in stream:
        if isinstance(item, Ticks):
            rows.append(item.rows)
            times.append(item.log_ns)
        else:
            messages.setdefault(item.topic, []).append((item.log_ns, item.data))
    return RunRecord(path=stream.path, ticks=np.concatenate(rows) if rows else np.zeros(0, TICK_DTYPE),
                     tick_log_ns=np.concatenate(times) if times else np.zeros(0, np.int64), messages=messages,
                     counts=stream.counts, metadata=stream.metadata, attachments=stream.attachments,
                     topics=stream.topics, complete=stream.complete and not stream.damaged,
                     damaged=stream.damaged, error=stream.error)
