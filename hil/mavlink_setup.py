"""pymavlink, always in MAVLink 2 with the ardupilotmega dialect (which includes common).

pymavlink picks MAVLink 1 unless MAVLINK20 is set before it is first imported; the 18-channel
RC_CHANNELS_OVERRIDE and message signing need MAVLink 2. Import pymavlink through this module."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

# ArduPilot Rover custom modes; PX4 main modes sit in bits 16-23 of custom_mode.
ARDUPILOT_MODES = {"MANUAL": 0, "ACRO": 1, "HOLD": 4, "GUIDED": 15}
PX4_MAIN_MODES = {"MANUAL": 1, "HOLD": 4}  # HOLD stands for PX4's AUTO main mode's hold


def px4_custom_mode(main_mode: int) -> int:
    return main_mode << 16


def connect(url: str, source_system: int, source_component: int = 1):
    """A pymavlink connection (udpin:, udpout:, tcp:, tcpin:, serial device) in MAVLink 2."""
    conn = mavutil.mavlink_connection(url, source_system=source_system, source_component=source_component,
                                      dialect="ardupilotmega", autoreconnect=True)
    conn.mav.WIRE_PROTOCOL_VERSION = "2.0"
    return conn


__all__ = ["ARDUPILOT_MODES", "PX4_MAIN_MODES", "connect", "mavlink", "mavutil", "px4_custom_mode"]
