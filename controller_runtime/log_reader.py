"""Reads a run's MCAP log back in one pass, complete or truncated (a killed run): every finished
record is kept and the reader says whether the file ended early."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from controller_runtime.errors import UserError
from controller_runtime.mcap_log import CDR_LE, TICK_FIELDS, TICK_TOPIC

TICK_DTYPE = np.dtype([(name, "<f8") for name in TICK_FIELDS])


@dataclass
class RunRecord:
    """What a log holds: ticks as a structured array, the other topics' raw messages, metadata."""

    path: Path
    ticks: np.ndarray
    tick_log_ns: np.ndarray
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    counts: Counter = field(default_factory=Counter)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    schema_records: dict[str, tuple[str, str, bytes]] = field(default_factory=dict)  # topic -> name, enc, data
    channel_encodings: dict[str, str] = field(default_factory=dict)  # topic -> message encoding
    complete: bool = True
    error: str = ""

    def schema_of(self, topic: str) -> tuple[str, str]:
        """(schema name, message encoding) of a topic."""
        name = self.schema_records.get(topic, ("",))[0]
        return name, self.channel_encodings.get(topic, "")

    def json_messages(self, topic: str) -> list[dict]:
        return [json.loads(data) for _, data in self.messages.get(topic, [])]

    def scenario(self) -> dict:
        return json.loads(self.metadata.get("acv.run", {}).get("scenario", "{}"))


def read_run(path: str | Path) -> RunRecord:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"no log file at {path}")
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    tick_data: list[bytes] = []
    tick_ns: list[int] = []
    record = RunRecord(path=path, ticks=np.zeros(0, TICK_DTYPE), tick_log_ns=np.zeros(0, np.int64))
    complete = False
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    record.counts[ch.topic] += 1
                    if ch.topic == TICK_TOPIC:
                        tick_data.append(rec.data)
                        tick_ns.append(rec.log_time)
                    else:
                        record.messages.setdefault(ch.topic, []).append((rec.log_time, rec.data))
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    sch = schemas.get(rec.schema_id)
                    record.channel_encodings[rec.topic] = rec.message_encoding
                    if sch is not None:
                        record.schema_records[rec.topic] = (sch.name, sch.encoding, sch.data)
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Metadata):
                    record.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Attachment):
                    record.attachments[rec.name] = rec.data
                elif isinstance(rec, Footer):
                    complete = True
        except (McapError, EOFError, ValueError, OSError) as exc:
            record.error = f"{type(exc).__name__}: {exc}"
    if not complete and not record.error:
        record.error = "the file ends before its footer"
    if not tick_data and not channels and record.error:
        raise UserError(f"{path} is not a readable MCAP log ({record.error})")
    record.complete = complete
    if tick_data:
        width = 4 + 8 * len(TICK_FIELDS)
        good = [d for d in tick_data if len(d) == width and d[:4] == CDR_LE]
        record.ticks = np.frombuffer(b"".join(d[4:] for d in good), dtype=TICK_DTYPE)
        record.tick_log_ns = np.array(tick_ns[: len(good)], dtype=np.int64)
    return record
