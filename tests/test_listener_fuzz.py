"""A bounded fuzz of every network listener, each in its own process over real UDP: random
datagrams, truncated and bad-CRC frames, valid frames with absurd values, frames from a stranger's
system id. Each listener must stay alive, keep serving its own peer and count what it dropped."""

from __future__ import annotations

import contextlib
import math
import os
import random
import select
import signal
import socket
import struct
import threading
import time

from conftest import acv, counters, free_port, log_messages, wait_until_armed

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from controller_runtime.log.reader import read_run

M = mavlink
SEED = 20261214
UNKNOWN_ID_FRAME = bytes.fromhex("fd010000000101efcdab001234")  # message id 0xabcdef: no dialect has it


def _packer(sysid: int, compid: int = 1) -> mavlink.MAVLink:
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def _junk(rng: random.Random, frames: list[bytes], n: int) -> list[bytes]:
    """n random datagrams, n truncated frames and n frames with a wrong CRC."""
    out = [rng.randbytes(rng.randrange(0, 300)) for _ in range(n)]
    out += [f[: rng.randrange(1, len(f))] for f in rng.choices(frames, k=n)]
    out += [f[:-2] + bytes([f[-2] ^ 0x5A, f[-1]]) for f in rng.choices(frames, k=n)]
    return [*out, UNKNOWN_ID_FRAME]


def _vehicle_absurd(gcs: mavlink.MAVLink) -> list[bytes]:
    """Valid frames from the ground station's own id carrying values no vehicle should take."""
    nan, inf = math.nan, math.inf
    frames = [M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, p2, 0, 0, 0, 0, 0)
              for p2 in (nan, inf, -1, 1e20, 99)]
    frames += [M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, p1, p2, 0, 0, 0, 0, 0)
               for p1, p2 in ((nan, 1e4), (inf, 1e4), (147, nan), (147, -1e20), (1e20, 1e4))]
    frames += [M.MAVLink_command_long_message(1, 1, 65535, 0, nan, nan, nan, nan, nan, nan, nan),
               M.MAVLink_set_mode_message(1, 1, 0xFFFFFFFF),
               M.MAVLink_manual_control_message(1, 32767, -32768, 32767, -32768, 0),
               M.MAVLink_rc_channels_override_message(1, 1, *[65534] * 8),
               M.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [nan] * 8),
               M.MAVLink_param_set_message(1, 1, b"RC_OVERRIDE_TIME", nan, 9),
               M.MAVLink_param_set_message(1, 1, b"\xff\xfe\x00garbage", 1.0, 9),
               M.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1),
               M.MAVLink_param_request_read_message(1, 1, b"", 30000)]
    return [f.pack(gcs) for f in frames]


def test_acv_vehicle_survives_a_fuzz_and_still_answers_its_ground_station():
    rng, port = random.Random(SEED), free_port()
    vehicle = acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "60")
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    deadline = time.monotonic() + 20
    while gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None:
        gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert time.monotonic() < deadline, "no heartbeat from acv vehicle"
    stranger_pack = _packer(66, 190)
    stranger = [M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
                M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0),
                M.MAVLink_rc_channels_override_message(1, 1, 1900, 0, 2000, 0, 0, 0, 0, 0)]
    stranger_frames = [f.pack(stranger_pack) for f in stranger] * 20
    valid = _vehicle_absurd(_packer(255, 190))
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # another address: a stranger on the network
    junk = _junk(rng, valid + stranger_frames, 150)
    for datagram in rng.sample(junk + valid + stranger_frames, len(junk) + len(valid) + len(stranger_frames)):
        attacker.sendto(datagram, ("127.0.0.1", port))
        if rng.random() < 0.05:
            time.sleep(0.01)
    # unsigned frames under the ground station's own id are its own as far as MAVLink can tell (signing is the
    # defence); then a stranger's id and bad bytes alone
    for i, datagram in enumerate(rng.sample(junk + stranger_frames, len(junk) + len(stranger_frames))):
        attacker.sendto(datagram, ("127.0.0.1", port))
        if i % 10 == 0:
            time.sleep(0.005)  # bursts the receive buffer holds: the kernel's drops are not the vehicle's
    time.sleep(0.5)
    assert vehicle.poll() is None, "acv vehicle died"
    beat = _latest(gcs, "HEARTBEAT", 1.5)  # telemetry still reaches the ground station
    assert beat is not None and not beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED  # the stranger did not arm it
    position = _latest(gcs, "LOCAL_POSITION_NED", 0.5)
    assert math.hypot(position.x, position.y) < 0.01  # no thrust reached the plant
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED  # and it still obeys its ground station
    vehicle.send_signal(signal.SIGINT)
    out, err = vehicle.communicate(timeout=30)
    assert vehicle.returncode == 0 and "Traceback" not in err, err
    c = counters(out.splitlines()[-1])
    assert c["wrong_system_id"] >= 2 * len(stranger_frames)
    assert c["malformed"] >= 300  # every bad-CRC frame at least; random bytes make more


def test_acv_sitl_physics_survives_a_fuzz_and_still_serves_sitl(tmp_path):
    rng, port = random.Random(SEED), free_port()
    physics = acv("sitl-physics", "--listen", f"127.0.0.1:{port}", "--duration", "30", "--out",
                  str(tmp_path / "s.mcap"))
    sitl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sitl.settimeout(0.5)

    def frame(count: int, rate: int = 400, pwm=(1500, 0, 1500), wide: bool = False) -> bytes:
        channels = [*pwm, *[0] * ((32 if wide else 16) - len(pwm))]
        return struct.pack(f"<HHI{len(channels)}H", 29569 if wide else 18458, rate, count, *channels)

    def exchange(packet: bytes) -> bytes | None:
        sitl.sendto(packet, ("127.0.0.1", port))
        try:
            return sitl.recv(65536)
        except (TimeoutError, ConnectionRefusedError):
            return None

    deadline = time.monotonic() + 20
    while exchange(frame(1)) is None:
        assert time.monotonic() < deadline, "acv sitl-physics does not answer"
    good = [frame(n) for n in range(2, 40)]
    absurd = [frame(2**32 - 1), frame(10**9), frame(41, rate=0), frame(42, rate=65535), frame(43, pwm=(65535,) * 16),
              frame(44, pwm=(0,) * 16), frame(45, wide=True)[:-1], struct.pack("<HHI16H", 1234, 400, 46, *[1500] * 16)]
    junk = _junk(rng, good, 100) + absurd
    # Paced, so that a loaded machine's socket buffer never overflows: a datagram the kernel drops
    # would never reach the counters this test reads.
    for datagram in junk:  # from SITL's own address (a forged source): each parsed and refused
        sitl.sendto(datagram, ("127.0.0.1", port))
        time.sleep(0.002)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for datagram in [frame(n) for n in range(2, 22)]:  # from anywhere else: valid frames, never taken
        attacker.sendto(datagram, ("127.0.0.1", port))
        time.sleep(0.002)
    time.sleep(0.3)
    with contextlib.suppress(TimeoutError):
        while sitl.recv(65536):  # the replies to whatever in the junk was a frame
            pass
    assert physics.poll() is None, "acv sitl-physics died"
    replies = [exchange(frame(n, pwm=(1500, 0, 1800))) for n in range(100, 500)]  # 1 s of SITL: it still serves
    assert sum(r is not None for r in replies) >= 390
    physics.send_signal(signal.SIGINT)
    out, err = physics.communicate(timeout=30)
    assert physics.returncode in (0, 130) and "Traceback" not in err, err
    refused = sum(int(n) for n in (part.rsplit(" ", 1)[-1] for part in out.split("refused ", 1)[1].splitlines()[0]
                                   .split(", ")))
    assert refused >= 100  # at least the random datagrams
    assert "20 datagrams from addresses other than the SITL that drove the plant were dropped" in out, out
    record = read_run(tmp_path / "s.mcap")
    assert record.complete and record.ticks["x"].max() > 0.0  # the craft moved on the good frames only
    assert all(math.isfinite(v) for v in record.ticks["x"])


class _Proxy:
    """UDP between `acv hil` and `acv vehicle` that can also slip datagrams to the bridge, as anyone
    on the network can."""

    def __init__(self, vehicle_port: int) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(("127.0.0.1", vehicle_port))
        self.bridge = None
        self.running = True
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        while self.running:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.1)
            for sock in ready:
                if sock is self.front:
                    data, self.bridge = self.front.recvfrom(65536)
                    self.back.send(data)
                else:
                    try:
                        data = self.back.recv(65536)
                    except ConnectionRefusedError:
                        continue
                    if self.bridge:
                        self.front.sendto(data, self.bridge)

    def inject(self, datagram: bytes) -> None:
        self.front.sendto(datagram, self.bridge)


def test_acv_hil_survives_a_fuzz_in_flight_and_completes(tmp_path):
    rng, vehicle_port = random.Random(SEED), free_port()
    vehicle = acv("vehicle", "--listen", f"udpin:127.0.0.1:{vehicle_port}", "--duration", "60")
    proxy = _Proxy(vehicle_port)
    hil = acv("hil", "--connect", f"udpout:127.0.0.1:{proxy.port}", "--autopilot", "ardupilot", "--duration", "10",
              "--out", str(tmp_path / "fuzz.mcap"))
    wait_until_armed(hil)  # preflight done: the run is flying
    v = _packer(1)  # the vehicle's own id, values no craft of this size reaches
    absurd = [M.MAVLink_local_position_ned_message(0, x, y, 0, vx, vx, 0).pack(v)
              for x, y, vx in ((3e38, 0, 0), (math.nan, 0, 0), (1e6, -1e6, 0), (0, 0, math.inf), (0, 0, 5e3))]
    absurd += [M.MAVLink_attitude_message(0, 0, 0, yaw, 0, 0, rate).pack(v)
               for yaw, rate in ((math.nan, 0), (1e9, 0), (0, math.inf), (0, 1e7))]
    stranger = [M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 6, 3)
                .pack(_packer(66)), M.MAVLink_local_position_ned_message(0, 50, 50, 0, 0, 0, 0).pack(_packer(66))]
    junk = _junk(rng, absurd + stranger, 60)
    for datagram in [*junk, *absurd * 4, *stranger * 10]:
        proxy.inject(datagram)
        time.sleep(0.01)  # over about 4 s of the flight
    _, err = hil.communicate(timeout=90)
    proxy.running = False
    vehicle.send_signal(signal.SIGINT)
    vehicle.communicate(timeout=30)
    assert hil.returncode == 0, err
    assert "Traceback" not in err
    record = read_run(tmp_path / "fuzz.mcap")
    ticks = record.ticks
    assert ticks.size >= 490 and (ticks["lateness_us"] < 0).sum() <= 0.05 * ticks.size
    assert all(math.isfinite(v) for v in ticks["x"]) and abs(ticks["x"]).max() < 100  # no absurd state used
    counts = record.result()["counts"]
    assert counts["implausible"] >= len(absurd) * 4 - 10 and counts["other_systems"] >= len(stranger) * 10
    assert counts["unknown_ids"] >= 1 and counts["bad_data"] >= 60
    assert not [m for m in log_messages(record) if "left MANUAL" in m]  # the stranger's heartbeat changed nothing


def _latest(conn, kind: str, wait: float):
    end, msg = time.monotonic() + wait, None
    while time.monotonic() < end:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.05) or msg
    return msg
