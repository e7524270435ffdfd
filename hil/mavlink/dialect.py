"""pymavlink, always in MAVLink 2 with the ardupilotmega dialect (which includes common), and
the autopilots' mode tables as pymavlink itself defines them.

pymavlink picks MAVLink 1 unless MAVLINK20 is set before it is first imported; the 18-channel
RC_CHANNELS_OVERRIDE and message signing need MAVLink 2. Import pymavlink through this module."""

from __future__ import annotations

import os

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


__all__ = ["ARDUPILOT_MODES", "PX4_MODES", "connect", "mavlink", "mavutil", "next_message", "px4_custom_mode",
           "px4_mode_name"]
