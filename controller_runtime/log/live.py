"""The run's log served live over the Foxglove WebSocket protocol (foxglove-sdk), from the log
writer's process: every message written to the MCAP file is also logged to a Foxglove channel of
the same topic, schema and encoding, so the control loop pays nothing for a watcher (the writer
runs off its CPU, fed by the tick ring). `/acv/tick` goes out at most LIVE_TICK_HZ (a 1 kHz loop
is more than a plot needs); everything else as written. A watcher that is slower than the run
falls behind within the server's backlog, then loses the oldest; the file keeps everything."""

from __future__ import annotations

from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.log.messages import TICK_TOPIC

LIVE_TICK_HZ = 100.0
BACKLOG = 4096


def start_live_server(host: str, port: int, name: str):
    """A Foxglove server on host:port; UserError that names the address when it cannot bind."""
    try:
        import foxglove
    except ImportError:
        raise UserError("--foxglove needs foxglove-sdk: pip install foxglove-sdk") from None
    try:
        return foxglove, foxglove.start_server(host=host, port=port, name=name, message_backlog_size=BACKLOG)
    except RuntimeError as exc:  # the port is taken, or the address cannot be bound
        raise UserError(f"--foxglove cannot serve on {host}:{port}: {exc}") from None


class LiveTee:
    """Stands in for the mcap Writer: each call goes to the writer, and each message also to the
    live server's channel of the same topic."""

    def __init__(self, writer: Any, host: str, port: int, name: str) -> None:
        self._writer = writer
        self._fox, self.server = start_live_server(host, port, name)
        self._schemas: dict[int, tuple[str, str, bytes]] = {}
        self._live: dict[int, Any] = {}
        self._tick_channel: int | None = None
        self._tick_every_ns = round(1e9 / LIVE_TICK_HZ)
        self._next_tick_ns = 0
        self.sent = 0

    def __getattr__(self, name: str) -> Any:  # start, add_metadata, add_attachment, flush, finish
        return getattr(self._writer, name)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._writer.register_schema(name, encoding, data)
        self._schemas[sid] = (name, encoding, data)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        cid = self._writer.register_channel(topic, message_encoding, schema_id)
        name, encoding, data = self._schemas[schema_id]
        schema = self._fox.Schema(name=name, encoding=encoding, data=data)
        self._live[cid] = self._fox.Channel(topic, schema=schema, message_encoding=message_encoding)
        if topic == TICK_TOPIC:
            self._tick_channel = cid
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        self._writer.add_message(channel_id, log_time, data, publish_time, sequence=sequence)
        if channel_id == self._tick_channel:
            if self._next_tick_ns - self._tick_every_ns <= log_time < self._next_tick_ns:
                return  # within the period of the last tick sent (a time that went back is sent)
            self._next_tick_ns = log_time + self._tick_every_ns
        self._live[channel_id].log(data, log_time=log_time)
        self.sent += 1

    def close(self) -> None:
        self.server.stop()
