"""Command-to-telemetry round trip over MAVLink on loopback: a ground station sends
RC_CHANNELS_OVERRIDE with a fresh throttle PWM every period to `acv vehicle` (its own process,
physics and SERVO_OUTPUT_RAW at the same rate) and times until SERVO_OUTPUT_RAW shows that PWM.
Prints p50 and p99 at 50, 100 and 400 Hz.

usage: python bench/mavlink_latency.py [--seconds S]
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

ROOT = Path(__file__).resolve().parent.parent


def measure(rate: float, seconds: float) -> np.ndarray:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    vehicle = subprocess.Popen([sys.executable, "-m", "controller_runtime.cli", "vehicle", "--listen",
                                f"udpin:127.0.0.1:{port}", "--rate", str(rate)], cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        while gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None:
            gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                  mavutil.mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 1e6 / rate, 0, 0, 0, 0, 0)
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        sent: dict[int, float] = {}
        latencies = []
        period = 1.0 / rate
        t_next = time.perf_counter()
        t_end = t_next + seconds
        k = 0
        while time.perf_counter() < t_end:
            now = time.perf_counter()
            if now >= t_next:
                pwm = 1600 + k % 300  # a value not seen for 300 periods
                sent[pwm] = now
                gcs.mav.rc_channels_override_send(1, 1, 1500, 65535, pwm, *[65535] * 5)
                k += 1
                t_next += period
            msg = gcs.recv_match(type="SERVO_OUTPUT_RAW", blocking=False)
            if msg is not None and msg.servo3_raw in sent:
                latencies.append(time.perf_counter() - sent.pop(msg.servo3_raw))
            else:
                time.sleep(0.0001)
        return np.array(latencies[rate // 2 if isinstance(rate, int) else 10:]) * 1e3
    finally:
        vehicle.send_signal(signal.SIGINT)
        vehicle.wait(timeout=20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    print(f"{'rate':>8}{'samples':>10}{'p50 ms':>10}{'p99 ms':>10}{'period ms':>12}")
    for rate in (50, 100, 400):
        lat = measure(rate, args.seconds)
        print(f"{rate:>6} Hz{lat.size:>10}{np.percentile(lat, 50):>10.2f}{np.percentile(lat, 99):>10.2f}"
              f"{1000 / rate:>12.2f}")
    print("(round trip = override sent -> SERVO_OUTPUT_RAW showing it; includes up to one physics period)")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("mavlink_latency", "MAVLink command-to-telemetry round trip"):
        main()
