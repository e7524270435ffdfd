"""pymavlink, always in MAVLink 2 with the ardupilotmega dialect (which includes common), and
the autopilots' mode tables as pymavlink itself defines them.

pymavlink picks MAVLink 1 unless MAVLINK20 is set before it is first imported; the 18-channel
RC_CHANNELS_OVERRIDE and message signing need MAVLink 2. Import pymavlink through this module."""

from __future__ import annotations

import os
import struct

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

# ArduPilot Rover's custom modes (number -> name) and PX4's (name -> base mode, main, sub).
ARDUPILOT_MODES: dict[str, int] = {name: number for number, name in mavutil.mode_mapping_rover.items()}
PX4_MODES: dict[str, tuple[int, int, int]] = dict(mavutil.px4_map)


def px4_custom_mode(name: str) -> int:
    """HEARTBEAT.custom_mode of a PX4 mode: main << 16 | sub << 24 (px4_custom_mode.h)."""
    _, main, sub = PX4_MODES[name]
    return main << 16 | sub << 24


def px4_mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    for name, (_, m, s) in PX4_MODES.items():
        if (m, s) == (main, sub):
            return name
    return f"main {main} sub {sub}"


def connect(url: str, source_system: int, source_component: int = 1):
    """A pymavlink connection (udpin:, udpout:, tcp:, tcpin:, serial device) in MAVLink 2."""
    return mavutil.mavlink_connection(url, source_system=source_system, source_component=source_component,
                                      dialect="ardupilotmega")


def next_message(conn):
    """The next message waiting on a pymavlink connection, or None when nothing is waiting. On
    UDP every datagram is parsed on its own, as MAVLink over UDP sends whole frames: pymavlink's
    parser would carry a truncated frame over into the next datagram, so one bad datagram of
    anyone's would cost a good peer its next frame. A truncated frame comes back as BAD_DATA."""
    if not isinstance(conn, mavutil.mavudp):
        return conn.recv_msg()
    mav = conn.mav
    if not mav.buf_len():
        data = conn.recv()
        if not data:
            return None
        if conn.first_byte:
            conn.auto_mavlink_version(data)
        mav.buf.extend(data)
    msg = mav.parse_char(b"")  # the next frame of this datagram
    if msg is not None:
        conn.post_message(msg)
        return msg
    partial = bytes(mav.buf[mav.buf_index:])  # the rest is no whole frame: dropped with its datagram
    mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, mavlink.HEADER_LEN_V1 + 2
    return mavlink.MAVLink_bad_data(partial, "truncated frame")


def frame_header(buf: bytes | bytearray) -> tuple[int, int, int]:
    """(msgid, sysid, compid) read from a raw MAVLink 1 or 2 frame's header, whatever the message
    (pymavlink reports unknown ids as -2 and garbage as -1); (-1, 0, 0) if it is no frame."""
    if len(buf) >= 10 and buf[0] == 0xFD:
        return int.from_bytes(buf[7:10], "little"), buf[5], buf[6]
    if len(buf) >= 6 and buf[0] == 0xFE:
        return buf[5], buf[3], buf[4]
    return -1, 0, 0


FRAME_MSGDEF = "int32 msgid\nuint8 sysid\nuint8 compid\nuint8[] data\n"
FRAME_SCHEMA = "acv_msgs/msg/MavlinkFrame"


def encode_frame(data: bytes | bytearray) -> bytes:
    """CDR of FRAME_MSGDEF for the log's /mavlink/rx and /mavlink/tx: msgid at 0, sysid 4,
    compid 5, padding to 8, then the frame's bytes. Any frame can be logged, known or not."""
    msgid, sysid, compid = frame_header(data)
    return struct.pack(f"<4siBB2xI{len(data)}s", b"\x00\x01\x00\x00", msgid, sysid, compid, len(data), bytes(data))


def decode_frame(payload: bytes) -> tuple[int, bytes]:
    """(msgid, raw frame) of a logged /mavlink/* message."""
    (msgid,) = struct.unpack_from("<i", payload, 4)
    (n,) = struct.unpack_from("<I", payload, 12)
    return msgid, payload[16:16 + n]


__all__ = ["ARDUPILOT_MODES", "FRAME_MSGDEF", "FRAME_SCHEMA", "PX4_MODES", "connect", "decode_frame",
           "encode_frame", "frame_header", "mavlink", "mavutil", "px4_custom_mode", "px4_mode_name"]
