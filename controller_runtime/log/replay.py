"""What `acv replay` does with a log on its own, streaming through it: the summary (scenario,
channels, metrics, the run's recorded result, what was recovered of a damaged or truncated
file), CSV export, and a live Foxglove WebSocket stream paced as recorded."""

from __future__ import annotations

import csv
import heapq
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller_runtime.errors import UserError
from controller_runtime.log.destinations import write_failed
from controller_runtime.log.link_delays import LinkDelays
from controller_runtime.log.messages import TICK_FIELDS, TICK_TOPIC, encode_tick
from controller_runtime.log.metrics import TickMetrics
from controller_runtime.log.reader import LogStream, Other, Ticks, as_table
from controller_runtime.log.report import summary_lines

REORDER_WINDOW_NS = 2_000_000_000  # the writer interleaves topics within one flush interval (0.5 s)


def summarize(stream: LogStream, consumers: Iterable[Callable[[Other], None]] = (),
              bound_s: Callable[[dict], float | None] = lambda s: None) -> list[str]:
    """The summary of a log in one pass; `consumers` see every non-tick message (e.g. the
    MAVLink traffic counter of hil); `bound_s` gives the paper's bound for the scenario."""
    metrics = TickMetrics()
    delays = LinkDelays(stream.topics)
    t_first = t_last = math.nan
    # the clock's steps between ticks: those forward add to the time spanned, one that does not (a
    # reconnect started the clock again) begins another run of it
    n, spans, segments = 0, 0.0, 0
    for item in stream:
        if isinstance(item, Ticks):
            metrics.update(item.rows)
            delays.ticks(item.rows, item.log_ns)
            if item.rows.size:
                t = item.rows["t"]
                steps = np.diff(t, prepend=t_last) if n else np.diff(t)
                spans += float(steps[steps > 0].sum())
                segments += int((steps <= 0).sum()) + (0 if n else 1)
                t_first = t_first if n else float(t[0])
                t_last = float(t[-1])
            n += int(item.rows.size)
        else:
            delays.other(item)
            for consume in consumers:
                consume(item)
    delays.finish()
    meta, s = as_table(stream.metadata.get("acv.run")), stream.scenario()
    lines = [f"log: {stream.path}"]
    if s:
        lines.append(f"scenario: {s.get('name')} ({s.get('description', '')}); controller "
                     f"{as_table(s.get('controller')).get('type')}; clock {meta.get('clock', '?')}")
    if n:
        rate = (n - segments) / spans if n > segments and spans > 0 else math.nan
        restarts = (f", in {segments} runs of the clock (it started again {segments - 1} times: a reconnect)"
                    if segments > 1 else "")
        lines.append(f"ticks: {n}, t = {t_first:.3f} .. {t_last:.3f} s, {rate:.4g} Hz{restarts}")
    recorded, odd = _plain_result(as_table(stream.metadata.get("acv.result")))
    if odd:
        stream.damaged.append(f"acv.result holds values acv never writes for {', '.join(odd[:4])}"
                              f"{f' and {len(odd) - 4} more' if len(odd) > 4 else ''}: ignored")
    if "acv.run" in stream.metadata and not s:
        stream.damaged.append("acv.run holds no scenario table")
    complete = stream.intact
    if complete:
        lines.append("file: complete")
    elif stream.complete:
        lines.append(f"file: DAMAGED; recovered {n} ticks, up to {t_last:.3f} s")
    else:
        lines.append(f"file: TRUNCATED ({stream.error}); recovered {n} ticks, up to "
                     f"{f'{t_last:.3f} s' if n else 'nothing'}")
    lines += [f"  damaged: {what}" for what in stream.damaged]
    if stream.bad_ticks:
        lines.append(f"  damaged: {stream.bad_ticks} /acv/tick messages of the wrong size skipped")
    lines.append("channels:")
    for topic, count in sorted(stream.counts.items()):
        name, _, _, msg_enc = stream.topics.get(topic, ("", "", b"", ""))
        lines.append(f"  {topic:<22} {count:>8}  {name} ({msg_enc})")
    result = {**{k: v for k, v in recorded.items() if k not in metrics.result()}, **metrics.result()}
    lines.append("metrics:" if recorded else "metrics (no acv.result recorded: the run did not finish):")
    try:
        bound = bound_s(s) if s else None
    except (UserError, TypeError, ValueError, AttributeError):  # a scenario no acv run wrote
        bound = None
        lines.append("  damaged: acv.run's scenario does not decode: no bound shown")
    lines += summary_lines(result, bound, timing=bool(recorded))
    if recorded.get("status") not in (None, "completed"):
        lines.append(f"  run ended: {recorded.get('status')}: {recorded.get('message', '')}")
    return lines + delays.lines()


def _plain_result(recorded: dict) -> tuple[dict, list[str]]:
    """acv.result as acv writes it: numbers, words and flags, and `overruns` a table of counts;
    anything else (a crafted `[1, 2]`) is left out and named."""
    kept, odd = {}, []
    for key, value in recorded.items():
        plain = value is None or isinstance(value, bool | int | float | str)
        counts = isinstance(value, dict) and all(isinstance(v, int | float) for v in value.values())
        if plain or (counts and key in ("overruns", "counts", "refused")) or (key == "warnings" and
                                                                             isinstance(value, list)):
            kept[key] = value
        else:
            odd.append(key)
    return kept, odd


def export_csv(stream: LogStream, out_dir: Path) -> list[Path]:
    """ticks.csv (every tick, exact float reprs) and events.csv (/acv/log), written as read; a
    write that fails is a UserError naming it."""
    try:
        return _export_csv(stream, out_dir)
    except OSError as exc:
        raise write_failed("--export", out_dir, exc) from None


def _export_csv(stream: LogStream, out_dir: Path) -> list[Path]:
    from controller_runtime.log.decode import ProtobufDecoder

    decoder = ProtobufDecoder(stream)
    out_dir.mkdir(parents=True, exist_ok=True)
    ticks_path, events_path = out_dir / "ticks.csv", out_dir / "events.csv"
    with open(ticks_path, "w", newline="") as ft, open(events_path, "w", newline="") as fe:
        ticks, events = csv.writer(ft), csv.writer(fe)
        ticks.writerow(TICK_FIELDS)
        events.writerow(["log_time_ns", "level", "message"])
        for item in stream:
            if isinstance(item, Ticks):
                ticks.writerows([repr(v) for v in row] for row in item.rows.tolist())
            elif item.topic == "/acv/log":
                event = decoder.decode(item)
                events.writerow([item.log_ns, int(event.level), event.message])
    return [ticks_path, events_path]


def timeline(stream: LogStream) -> Iterator[tuple[int, str, bytes]]:
    """Every message as (log time ns, topic, payload) in log-time order, through a small
    reorder window (the file interleaves topics by write order, not exactly by time)."""
    heap: list[tuple[int, int, str, bytes]] = []
    serial = 0
    for item in stream:
        if isinstance(item, Ticks):
            batch = [(int(ns), TICK_TOPIC, encode_tick(row)) for ns, row in
                     zip(item.log_ns.tolist(), item.rows.view("<f8").reshape(-1, len(TICK_FIELDS)), strict=True)]
        else:
            batch = [(item.log_ns, item.topic, item.data)]
        for ns, topic, data in batch:
            heapq.heappush(heap, (ns, serial, topic, data))
            serial += 1
            newest = ns
        while heap and heap[0][0] < newest - REORDER_WINDOW_NS:
            ns, _, topic, data = heapq.heappop(heap)
            yield ns, topic, data
    while heap:
        ns, _, topic, data = heapq.heappop(heap)
        yield ns, topic, data


@dataclass
class Served:
    """What `serve_foxglove` sent; `lossless` when no client could have lost a message: each one's
    backlog held the whole log, and none was still subscribed when the server stopped."""

    sent: int
    backlog: int
    whole_log: bool  # the backlog held every message of the log
    still_subscribed: int = 0  # clients subscribed when the server stopped (LINGER_S ran out, or a stop)
    clients: int = 0  # clients that subscribed
    stopped: bool = True  # the server's stop returned within live.STOP_S (False: a client held it)

    @property
    def lossless(self) -> bool:
        return self.whole_log and not self.still_subscribed


BACKLOG_LIMIT = 16384  # messages held per client: 3.1 MB of /acv/tick, most of a log's messages
LINGER_S = 20.0  # after the log's end, the server waits this long at most for its clients to leave


def serve_foxglove(path: Path, speed: float = 1.0, port: int = 8765, host: str = "127.0.0.1",
                   on_ready=None, stop=lambda: False) -> Served:
    """Serve the log over the Foxglove WebSocket protocol (foxglove-sdk), paced at `speed` times
    the recorded rate, from the first subscription on. Each client's backlog holds BACKLOG_LIMIT
    messages (the whole log where it fits), so a client slower than `speed` falls behind before it
    loses messages, and one that never reads costs a bounded amount; after the end the server
    stays up until every client has unsubscribed (a client that leaves has read what it wanted),
    for at most LINGER_S; its stop waits on no client for more than live.STOP_S, and Ctrl-C
    (KeyboardInterrupt) takes that path at once."""
    from controller_runtime.log.live import client_count, start_live_server, stop_server

    if not speed > 0 or not math.isfinite(speed):
        raise UserError(f"--speed must be a finite number > 0, got {speed}")
    header = LogStream(path)
    for _ in header:  # one pass for the channel list (schemas) of the whole file
        pass
    total = sum(header.counts.values())
    served = Served(0, min(BACKLOG_LIMIT, total + 16), total + 16 <= BACKLOG_LIMIT)
    clients = client_count()
    foxglove, server = start_live_server(host, port, f"acv replay {path.name}", clients, served.backlog)
    channels = {}
    for topic in header.counts:
        name, schema_encoding, data, message_encoding = header.topics[topic]
        schema = foxglove.Schema(name=name, encoding=schema_encoding, data=data) if name else None
        channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding=message_encoding)
    if on_ready is not None:
        on_ready(server.port)
    try:
        while not clients.subscribed.wait(0.1):  # play from the start once someone is watching
            if stop():
                return served
        t0_log = t0_wall = None
        for ns, topic, data in timeline(LogStream(path)):
            if stop():
                break
            if t0_log is None:
                t0_log, t0_wall = ns, time.monotonic()
            delay = t0_wall + (ns - t0_log) / 1e9 / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            channels[topic].log(data, log_time=ns)
            served.sent += 1
        end = time.monotonic() + LINGER_S
        while clients.subscriptions and time.monotonic() < end and not stop():
            time.sleep(0.05)
    finally:
        served.still_subscribed, served.clients = clients.still_subscribed, len(clients.seen)
        served.stopped = stop_server(server)
    return served
