"""A ground station for the real-SITL tests, run inside their network namespace:

  sitl_gcs.py ready [--speedup 1]     wait until ArduPilot is ready (our VehicleLink and
                                      Preflight), then set SIM_SPEEDUP; prints "ready"
  sitl_gcs.py params NAME...          read each parameter back; prints JSON {name: value|null}
  sitl_gcs.py armed                   on SERIAL1 (tcp 5762), a second ground station: prints
                                      "armed" or "disarmed" from the vehicle's own HEARTBEAT
  sitl_gcs.py watch SECONDS           on SERIAL1: prints "watching", then a JSON line {t, armed,
                                      servo3} (wall clock) for every HEARTBEAT and SERVO_OUTPUT_RAW
  sitl_gcs.py rudder VALUE            Rover's stick disarm: ARMING_RUDDER set to VALUE, MANUAL, armed,
                                      then 5 s of overrides with the steering at RC1_MIN (full left) and
                                      the throttle at RC3_TRIM (idle); prints "armed" or "disarmed" after
                                      them, releases the overrides, disarms and sets ARMING_RUDDER back
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from hil.bridge.preflight import Preflight
from hil.mavlink.dialect import mavlink
from hil.mavlink.link import VehicleLink


def main() -> int:
    if sys.argv[1] == "armed":
        watcher = VehicleLink("tcp:127.0.0.1:5762", sysid=254)
        watcher.wait_for_vehicle(20)
        watcher.pump(2.5)  # the newest HEARTBEAT
        print("armed" if watcher.tel.armed else "disarmed", flush=True)
        watcher.close()
        return 0
    if sys.argv[1] == "watch":
        return watch(float(sys.argv[2]))
    link = VehicleLink("tcp:127.0.0.1:5760")
    link.wait_for_vehicle(60)
    if sys.argv[1] == "ready":
        pre = Preflight(link, "ardupilot", say=lambda text: None)
        pre.request_telemetry(50)
        pre.wait_ready(120, 0.5)
        if "--speedup" in sys.argv:
            value = float(sys.argv[sys.argv.index("--speedup") + 1])
            if link.set_param("SIM_SPEEDUP", value) != value:
                print("SIM_SPEEDUP not taken")
                return 1
        print("ready", flush=True)
    elif sys.argv[1] == "rudder":
        rudder(link, float(sys.argv[2]))
    elif sys.argv[1] == "params":
        print(json.dumps({name: link.read_param(name, timeout=1.0, tries=4) for name in sys.argv[2:]}))
    link.close()
    return 0


def rudder(link: VehicleLink, value: float) -> None:
    before = link.read_param("ARMING_RUDDER")
    assert link.set_param("ARMING_RUDDER", value) == value
    left, idle = link.read_param("RC1_MIN"), link.read_param("RC3_TRIM")
    pre = Preflight(link, "ardupilot", say=lambda text: None)
    pre.enter_manual()
    pre.arm()
    end = time.monotonic() + 5.0
    while time.monotonic() < end:
        link.mav.rc_channels_override_send(link.target_system, link.target_component, int(left), 65535, int(idle),
                                           *([65535] * 5))
        link.pump(0.05)
    link.pump(1.5)  # the newest HEARTBEAT
    print("armed" if link.tel.armed else "disarmed", flush=True)
    link.mav.rc_channels_override_send(link.target_system, link.target_component, *([0] * 8))
    link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    link.set_param("ARMING_RUDDER", before)


def watch(seconds: float) -> int:
    watcher = VehicleLink("tcp:127.0.0.1:5762", sysid=254)
    watcher.wait_for_vehicle(20)
    watcher.request_interval(mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 10)
    servo3 = None
    print("watching", flush=True)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for msg in watcher.receive():
            if msg.get_type() == "SERVO_OUTPUT_RAW":
                servo3 = msg.servo3_raw
            elif msg.get_type() != "HEARTBEAT":
                continue
            print(json.dumps({"t": time.time(), "armed": watcher.tel.armed, "servo3": servo3}), flush=True)
        time.sleep(0.02)
    watcher.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
