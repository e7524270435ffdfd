"""The degraded link of `acv sitl --emulate-link` (hil/sitl/link_emulator.py), measured against what it
claims: 2000 MAVLink frames (encoded by pymavlink) through it each way between two TCP ends of
ours; the share lost is binomial around the loss asked for, the delay each frame gets has the
mean and spread asked for, a rate cap holds the bytes a second, netem words it does not know are
refused by name. The flight through it against real ArduPilot is in tests/test_ardupilot_sitl.py."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pytest
from conftest import free_port

from controller_runtime.errors import UserError
from hil.mavlink.dialect import mavlink
from hil.sitl.link_emulator import Impairment, LinkEmulator

N = 2000


def _frames(n: int) -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return [mavlink.MAVLink_system_time_message(k, k).pack(mav) for k in range(n)]


def _through(imp: Impairment, gap_s: float = 0.0005) -> tuple[dict, list[tuple[int, float, float]]]:
    """Send N frames vehicle -> bridge; (the emulator's report, (seq, sent, received) of those that came)."""
    vehicle_port, bridge_port = free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    listener = socket.create_server(("127.0.0.1", vehicle_port))
    emulator = LinkEmulator(imp, bridge_port, vehicle_port, seed=7)
    vehicle, _ = listener.accept()
    for _ in range(100):
        try:
            bridge = socket.create_connection(("127.0.0.1", bridge_port))
            break
        except OSError:
            time.sleep(0.01)
    time.sleep(0.05)  # the emulator has taken the bridge's connection
    sent = {}
    got: list[tuple[int, float, float]] = []
    parser = mavlink.MAVLink(None)

    def receive() -> None:
        bridge.settimeout(2.0)
        try:
            while len(got) < N:
                data = bridge.recv(65536)
                if not data:
                    return
                now = time.monotonic()
                for msg in parser.parse_buffer(data) or []:
                    got.append((msg.time_boot_ms, sent[msg.time_boot_ms], now))
        except TimeoutError:
            return

    reader = threading.Thread(target=receive)
    reader.start()
    for k, frame in enumerate(_frames(N)):
        sent[k] = time.monotonic()
        vehicle.sendall(frame)
        time.sleep(gap_s)
    reader.join(timeout=30)
    report = emulator.report()
    emulator.close()
    for s in (bridge, vehicle, listener):
        s.close()
    return report, got


def test_the_loss_and_delay_are_those_asked_for():
    imp = Impairment.parse("delay 40ms 10ms loss 3%")
    report, got = _through(imp)
    lost = N - len(got)
    sd = math.sqrt(N * 0.03 * 0.97)
    assert abs(lost - N * 0.03) < 4 * sd, f"{lost} of {N} lost, asked 3 %"
    assert report["link_down_frames"] == N and report["link_down_dropped"] == lost
    delays = np.array([rx - tx for _, tx, rx in got])
    assert abs(delays.mean() - 0.040) < 0.004, f"mean delay {delays.mean() * 1e3:.1f} ms"
    assert 0.006 < delays.std() < 0.014, f"delay spread {delays.std() * 1e3:.1f} ms"
    assert delays.min() >= 0.0
    order = [seq for seq, _, _ in got]
    assert order != sorted(order)  # a 10 ms jitter on frames 0.5 ms apart reorders them, as netem's does


def test_a_rate_cap_holds_the_bytes_a_second():
    imp = Impairment.parse("rate 57600bit")
    frame = len(_frames(1)[0])
    t0 = time.monotonic()
    report, got = _through(imp, gap_s=0.0)
    assert len(got) == N and report["link_down_dropped"] == 0
    span = got[-1][2] - t0
    assert span >= 0.95 * N * frame * 8 / 57600, f"{N} frames in {span:.2f} s at 57600 bit/s"


@pytest.mark.parametrize(("text", "words"), [("delay 40", "'40' is not a duration"), ("loss 3", "loss '3'"),
                                             ("jitter 4ms", "'jitter' is not understood"),
                                             ("rate 5 parsecs", "rate '5'")])
def test_words_it_does_not_know_are_refused_by_name(text, words):
    with pytest.raises(UserError, match=None) as err:
        Impairment.parse(text)
    assert words in str(err.value)
