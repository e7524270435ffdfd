"""Stands in for ArduPilot SITL's servo output where only the JSON backend's side matters: sends
16-channel servo frames (magic 18458) to HOST:PORT as fast as the backend answers, for SECONDS.
Used where the real SITL's pace would make a test slow (filling a disk)."""

from __future__ import annotations

import socket
import struct
import sys
import time


def main(address: str, seconds: float) -> None:
    host, port = address.rsplit(":", 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.2)
    end, n = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        sock.sendto(struct.pack("<HHI16H", 18458, 400, n, 1500, 0, 1700, *[0] * 13), (host, int(port)))
        try:
            sock.recv(65536)
            n += 1
        except (TimeoutError, ConnectionRefusedError):
            time.sleep(0.05)


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
