"""/mavlink/rx and /mavlink/tx: every MAVLink frame a bridge received and sent, one CDR message
each (msgid, sysid, compid, the raw frame), whatever the message; written by hil's bridge, read
by replay --send, the traffic count, the benches and the tests (pymavlink parses the raw frame)."""

from __future__ import annotations

import struct

from controller_runtime.log.messages import CDR_LE

RX_TOPIC, TX_TOPIC = "/mavlink/rx", "/mavlink/tx"
TOPICS = (RX_TOPIC, TX_TOPIC)
SCHEMA = "acv_msgs/msg/MavlinkFrame"
MSGDEF = "int32 msgid\nuint8 sysid\nuint8 compid\nuint8[] data\n"
CHANNELS = [(topic, SCHEMA, "cdr", MSGDEF) for topic in TOPICS]  # as LogSpec.extra_channels takes them


def frame_header(buf: bytes | bytearray) -> tuple[int, int, int]:
    """(msgid, sysid, compid) read from a raw MAVLink 1 or 2 frame's header, whatever the message;
    (-1, 0, 0) if it is no frame."""
    if len(buf) >= 10 and buf[0] == 0xFD:
        return int.from_bytes(buf[7:10], "little"), buf[5], buf[6]
    if len(buf) >= 6 and buf[0] == 0xFE:
        return buf[5], buf[3], buf[4]
    return -1, 0, 0


def encode(data: bytes | bytearray) -> bytes:
    """CDR of MSGDEF: msgid at 0, sysid 4, compid 5, padding to 8, then the frame's bytes."""
    msgid, sysid, compid = frame_header(data)
    return struct.pack(f"<4siBB2xI{len(data)}s", CDR_LE, msgid, sysid, compid, len(data), bytes(data))


def decode(payload: bytes) -> tuple[int, bytes]:
    """(msgid, raw frame) of one logged message."""
    (msgid,) = struct.unpack_from("<i", payload, 4)
    (n,) = struct.unpack_from("<I", payload, 12)
    return msgid, payload[16:16 + n]
