"""A HIL log's MAVLink traffic: message counts by name and direction for `acv replay`'s summary,
and the recorded outgoing frames sent onto a link again (`acv replay --mavlink`)."""

from __future__ import annotations

import time
from collections import Counter

from controller_runtime.log.reader import LogStream, Other
from hil.mavlink import connect, decode_frame, mavlink

TOPICS = ("/mavlink/rx", "/mavlink/tx")


class MavlinkTraffic:
    """Counts the frames of /mavlink/rx and /mavlink/tx by message name, as they stream by."""

    def __init__(self) -> None:
        self.counts: dict[str, Counter] = {topic: Counter() for topic in TOPICS}

    def add(self, item: Other) -> None:
        if item.topic in self.counts:
            msgid, _ = decode_frame(item.data)
            cls = mavlink.mavlink_map.get(msgid)
            self.counts[item.topic][cls.msgname if cls else f"id {msgid}"] += 1

    def lines(self) -> list[str]:
        return [f"MAVLink {topic.rsplit('/', 1)[1]}: " + ", ".join(f"{k} {v}" for k, v in counts.most_common())
                for topic, counts in self.counts.items() if counts]


def send_recorded(stream: LogStream, url: str, speed: float = 1.0) -> int:
    """Send the log's recorded outgoing MAVLink frames onto a link again, paced as recorded."""
    from controller_runtime.errors import UserError

    if not speed > 0:
        raise UserError(f"--speed must be > 0, got {speed}")
    conn = None
    sent = 0
    t0_log = t0_wall = 0.0
    try:
        for item in stream:
            if not isinstance(item, Other) or item.topic != "/mavlink/tx":
                continue
            if conn is None:
                conn = connect(url, source_system=255, source_component=190)
                t0_log, t0_wall = item.log_ns, time.monotonic()
            delay = t0_wall + (item.log_ns - t0_log) / 1e9 / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            conn.write(decode_frame(item.data)[1])
            sent += 1
    finally:
        if conn is not None:
            conn.close()
    if not sent:
        raise UserError(f"{stream.path} holds no /mavlink/tx frames (not an acv hil log)")
    return sent
