"""The run's log served live over the Foxglove WebSocket protocol (foxglove-sdk), from the log
writer's process: every message written to the MCAP file is also logged to a Foxglove channel of
the same topic, schema and encoding, so the control loop pays nothing for a watcher (the writer
runs off its CPU, fed by the tick ring). `/acv/tick` goes out at most LIVE_TICK_HZ (a 1 kHz loop
is more than a plot needs); everything else as written.

A viewer never costs the run anything: each client's queue holds at most BACKLOG messages
(foxglove-sdk drops a slow client's oldest when it is full, and disconnects a client whose
control queue fills), so a client that stops reading holds at most BACKLOG messages of memory;
the file is finished and closed before the server is stopped, and the stop, which waits on
clients, is given STOP_S and then left behind. `report()` gives the clients seen and those still
subscribed at the end, for acv.result."""

from __future__ import annotations

import threading
from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.log.messages import TICK_TOPIC

LIVE_TICK_HZ = 100.0
BACKLOG = 4096  # messages per client: 0.77 MB of /acv/tick (188 bytes each), the steadiest channel
STOP_S = 2.0  # the server's stop is waited for this long, then left to a daemon thread


def stop_server(server: Any, timeout: float = STOP_S) -> bool:
    """server.stop() without waiting on clients that never read: True if it returned in time."""
    done = threading.Event()

    def stop() -> None:
        try:
            server.stop()
        finally:
            done.set()

    threading.Thread(target=stop, name="acv-foxglove-stop", daemon=True).start()
    return done.wait(timeout)


class ClientCount:
    """A foxglove ServerListener's subscription callbacks: which clients subscribed, which still are."""

    def __init__(self) -> None:
        self.seen: set[int] = set()
        self.subscriptions: set[tuple[int, int]] = set()
        self.subscribed = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        self.seen.add(client.id)
        self.subscriptions.add((client.id, channel.id))
        self.subscribed.set()

    def on_unsubscribe(self, client, channel) -> None:
        self.subscriptions.discard((client.id, channel.id))

    @property
    def still_subscribed(self) -> int:
        return len({client for client, _ in self.subscriptions})


def start_live_server(host: str, port: int, name: str, listener: ClientCount | None = None,
                      backlog: int = BACKLOG):
    """A Foxglove server on host:port (`listener`: from client_count()); UserError that names the
    address when it cannot bind."""
    try:
        import foxglove
    except ImportError:
        raise UserError("--foxglove needs foxglove-sdk: pip install foxglove-sdk") from None
    try:
        return foxglove, foxglove.start_server(host=host, port=port, name=name, message_backlog_size=backlog,
                                               server_listener=listener)
    except RuntimeError as exc:  # the port is taken, or the address cannot be bound
        raise UserError(f"--foxglove cannot serve on {host}:{port}: {exc}") from None


def client_count() -> ClientCount | None:
    """A ClientCount that foxglove-sdk takes as its server listener (None without the SDK)."""
    try:
        import foxglove
    except ImportError:
        return None
    return type("Listener", (ClientCount, foxglove.ServerListener), {})()


class LiveTee:
    """Stands in for the mcap Writer: each call goes to the writer, and each message also to the
    live server's channel of the same topic."""

    def __init__(self, writer: Any, host: str, port: int, name: str) -> None:
        self._writer = writer
        self.clients = client_count()
        self._fox, self.server = start_live_server(host, port, name, self.clients)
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

    def report(self) -> dict[str, int]:
        """For acv.result: messages sent live, clients that subscribed, and those still subscribed."""
        c = self.clients
        return {"live_sent": self.sent, "live_backlog": BACKLOG, "live_clients": len(c.seen) if c else 0,
                "live_clients_at_end": c.still_subscribed if c else 0}

    def close(self) -> bool:
        """Stop the server (after the file is closed); False when a client kept it from stopping."""
        return stop_server(self.server)
