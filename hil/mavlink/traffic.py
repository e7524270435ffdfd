"""A HIL log's MAVLink traffic: message counts by name and direction for `acv replay`'s summary."""

from __future__ import annotations

from collections import Counter

from controller_runtime.log import mavlink_frames
from controller_runtime.log.reader import Other
from hil.mavlink.dialect import mavlink

TOPICS = mavlink_frames.TOPICS


class MavlinkTraffic:
    """Counts the frames of /mavlink/rx and /mavlink/tx by message name, as they stream by."""

    def __init__(self) -> None:
        self.counts: dict[str, Counter] = {topic: Counter() for topic in TOPICS}

    def add(self, item: Other) -> None:
        if item.topic in self.counts:
            msgid, _ = mavlink_frames.decode(item.data)
            cls = mavlink.mavlink_map.get(msgid)
            self.counts[item.topic][cls.msgname if cls else f"id {msgid}"] += 1

    def lines(self) -> list[str]:
        return [f"MAVLink {topic.rsplit('/', 1)[1]}: " + ", ".join(f"{k} {v}" for k, v in counts.most_common())
                for topic, counts in self.counts.items() if counts]
