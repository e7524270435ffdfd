"""A MAVLink relay for the safety tests, between a ground station and a vehicle, that loses
exactly the datagrams a test names, as a bad radio would: here the first DISARM
(COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM with param1 = 0) from the ground station.

  mavlink_proxy.py udp LISTEN_PORT VEHICLE_PORT [--drop-disarms N]   (the vehicle is udpin)
  mavlink_proxy.py tcp LISTEN_PORT VEHICLE_PORT [--drop-disarms N]   (the vehicle is a TCP server)

Prints "ready" once listening and, at SIGTERM or when the ground station goes away, "dropped N"."""

from __future__ import annotations

import os
import select
import signal
import socket
import sys
import threading

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Dropper:
    """Frames from the ground station, less the first `n` DISARM commands."""

    def __init__(self, n: int) -> None:
        self.left, self.dropped = n, 0
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    def filter(self, data: bytes) -> bytes:
        out = []
        for msg in self.parser.parse_buffer(data) or []:
            if (self.left and msg.get_type() == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
                    and msg.param1 == 0.0):
                self.left -= 1
                self.dropped += 1
                continue
            out.append(bytes(msg.get_msgbuf()))
        return b"".join(out)


def udp(listen: int, vehicle: int, dropper: Dropper, stop: threading.Event) -> None:
    gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_side.bind(("127.0.0.1", listen))
    vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle_side.connect(("127.0.0.1", vehicle))
    gcs = None
    print("ready", flush=True)
    while not stop.is_set():
        for ready in select.select([gcs_side, vehicle_side], [], [], 0.1)[0]:
            try:
                if ready is gcs_side:
                    data, gcs = gcs_side.recvfrom(65536)
                    out = dropper.filter(data)
                    if out:
                        vehicle_side.send(out)
                else:
                    data = vehicle_side.recv(65536)
                    if gcs is not None:
                        gcs_side.sendto(data, gcs)
            except ConnectionRefusedError:
                pass


def tcp(listen: int, vehicle: int, dropper: Dropper, stop: threading.Event) -> None:
    server = socket.create_server(("127.0.0.1", listen))
    print("ready", flush=True)
    client, _ = server.accept()
    upstream = socket.create_connection(("127.0.0.1", vehicle))

    def pump(src: socket.socket, dst: socket.socket, filtered: bool) -> None:
        try:
            while not stop.is_set():
                data = src.recv(65536)
                if not data:
                    break
                dst.sendall(dropper.filter(data) if filtered else data)
        except OSError:
            pass
        stop.set()

    back = threading.Thread(target=pump, args=(upstream, client, False), daemon=True)
    back.start()
    pump(client, upstream, True)
    for s in (client, upstream, server):
        s.close()


def main() -> int:
    kind, listen, vehicle = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    n = int(sys.argv[sys.argv.index("--drop-disarms") + 1]) if "--drop-disarms" in sys.argv else 1
    dropper, stop = Dropper(n), threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    (udp if kind == "udp" else tcp)(listen, vehicle, dropper, stop)
    print(f"dropped {dropper.dropped}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
