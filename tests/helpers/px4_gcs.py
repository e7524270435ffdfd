"""A second ground station for the PX4 SITL tests, run inside their network namespace:

  px4_gcs.py URL mode MAIN SUB   ask for a mode with our Preflight (final ACK and HEARTBEAT
                                 checked); prints "refused: ..." or "mode: ..."
  px4_gcs.py URL disarm          force a disarm (MAV_CMD_COMPONENT_ARM_DISARM, 21196), as a pilot
                                 with a second ground station would
  px4_gcs.py URL param NAME [V]  read a parameter (and set it to V) with our link; prints
                                 {"before": .., "after": ..} (after: null when only read)
  px4_gcs.py URL watch SECONDS   prints "watching", then a JSON line {t, armed, mode} (wall clock,
                                 HEARTBEAT's custom mode) for every HEARTBEAT

PX4 sends its ground-station stream to UDP 14550 and its onboard stream to 14540 (and listens on
18570 and 14580): a second station takes the onboard link while `acv hil` holds 14550.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from hil.bridge.preflight import Preflight, Refused
from hil.mavlink.dialect import mavlink
from hil.mavlink.link import VehicleLink


def main() -> int:
    url, action, *args = sys.argv[1:]
    link = VehicleLink(url, sysid=254)
    link.wait_for_vehicle(30)
    if action == "watch":
        print("watching", flush=True)
        end = time.monotonic() + float(args[0])
        while time.monotonic() < end:
            for msg in link.receive():
                if msg.get_type() == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS:
                    print(json.dumps({"t": time.time(), "armed": link.tel.armed, "mode": msg.custom_mode}), flush=True)
            time.sleep(0.02)
    elif action == "mode":
        try:
            Preflight(link, "px4", say=print).enter_mode(f"main {args[0]} sub {args[1]}", int(args[0]), int(args[1]))
        except Refused as exc:
            print(f"refused: {exc}")
    elif action == "disarm":
        print("ack", link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196))
    elif action == "param":
        before = link.read_param(args[0])
        print(json.dumps({"before": before, "after": link.set_param(args[0], float(args[1])) if args[1:] else None}))
    link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
