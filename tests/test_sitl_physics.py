"""`acv sitl-physics` against SITL's side played by the test: packets built from the protocol
description (libraries/SITL/examples/JSON/readme.md of ArduPilot), over real UDP on loopback.
(ArduPilot SITL itself cannot be built here: no network beyond the package registries.)"""

from __future__ import annotations

import json
import math
import socket
import struct
import threading
import time
from pathlib import Path

import pytest
from conftest import acv, free_port

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import PlantFMU
from controller_runtime.scenario import load_scenario, parse_scenario
from hil.ardupilot.json_physics import LATE_WINDOW, PEER_SILENCE_S, RESTART_SILENCE_S, SitlPhysics, serve
from hil.craft.calibration import ActuatorCalibration, calibration_of
from hil.craft.frames import GRAVITY

ROOT = Path(__file__).resolve().parent.parent
REQUIRED = ("timestamp", "imu", "position", "velocity", "attitude")


def servo_packet(count: int, rate: int = 400, steer: int = 1500, throttle: int = 1500, wide: bool = False) -> bytes:
    pwm = [1500] * (32 if wide else 16)
    pwm[0], pwm[2] = steer, throttle
    fmt = "<HHI32H" if wide else "<HHI16H"
    return struct.pack(fmt, 29569 if wide else 18458, rate, count, *pwm)


@pytest.fixture
def server(fmu3):
    scenario = load_scenario("vehicle")
    physics = SitlPhysics(fmu3, scenario, calibration_of(scenario))
    stop = threading.Event()
    address: list = []
    bound = threading.Event()
    thread = threading.Thread(target=serve, args=(physics, "127.0.0.1", 0),
                              kwargs={"stop": stop.is_set, "ready": lambda a: (address.append(a), bound.set())})
    thread.start()
    assert bound.wait(10)
    sitl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sitl.settimeout(2.0)

    def exchange(packet: bytes) -> dict | None:
        sitl.sendto(packet, address[0])
        try:
            data = sitl.recv(65536)
        except TimeoutError:
            return None
        text = data.decode()
        assert text.startswith("\n") and text.endswith("\n")  # one JSON object on its own line
        return json.loads(text)

    yield physics, exchange, scenario, address
    stop.set()
    thread.join(5)
    sitl.close()
    physics.close()


def test_bad_packets_are_refused_and_counted(server):
    physics, exchange, *_ = server
    sitl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    good = servo_packet(1)
    bad = [struct.pack("<HHI16H", 1234, 400, 1, *[1500] * 16), good[:20], good + b"\0\0", b"\x1a",
           servo_packet(1, wide=True)[:40]]
    for packet in bad:
        assert exchange(packet) is None
    c = physics.counters
    assert c.frames == 0 and c.replies == 0
    assert sum(c.refused.values()) == len(bad)
    assert c.refused["bad magic 1234"] == 1
    assert exchange(good) is not None  # still serving
    sitl.close()


def test_replies_carry_every_required_field(server):
    _, exchange, *_ = server
    for packet in (servo_packet(1), servo_packet(2, wide=True)):
        reply = exchange(packet)
        assert set(REQUIRED) <= set(reply)
        assert len(reply["imu"]["gyro"]) == 3 and len(reply["imu"]["accel_body"]) == 3
        assert len(reply["position"]) == 3 and len(reply["velocity"]) == 3 and len(reply["attitude"]) == 3


def test_physics_advances_one_frame_per_new_frame_count(server):
    physics, exchange, *_ = server
    stamps = [exchange(servo_packet(n, rate=400, throttle=1800))["timestamp"] for n in (5, 6, 7)]
    assert stamps == [0.0, 1 / 400, 2 / 400]
    again = exchange(servo_packet(7, rate=400, throttle=1800))  # a resend: no advance
    assert again["timestamp"] == 2 / 400 and physics.counters.resends == 1
    later = exchange(servo_packet(8, rate=200, throttle=1800))  # the frame rate changes: followed
    assert later["timestamp"] == pytest.approx(2 / 400 + 1 / 200, abs=1e-15)
    assert physics.counters.rate_changes == 1
    time.sleep(RESTART_SILENCE_S + 0.1)  # a restarted SITL is silent a while, then counts from 0 again
    restart = exchange(servo_packet(1, rate=400))  # a lower count: SITL restarted, so does the plant
    assert restart["timestamp"] == 0.0 and physics.counters.restarts == 1
    x0, y0 = load_scenario("vehicle").initial[:2]
    assert restart["position"][:2] == [y0, x0]


def test_a_late_frame_is_dropped_and_counted_not_a_restart(server):
    physics, exchange, *_ = server
    rate = 100
    frame = lambda n, throttle=1900: servo_packet(n, rate=rate, throttle=throttle)  # noqa: E731
    replies = [exchange(frame(n)) for n in range(200)]  # frames 0..199: two seconds of flight
    speed = math.hypot(*replies[-1]["velocity"][:2])
    assert speed > 0.05
    assert exchange(frame(198)) is None  # late: overtaken by 199
    c = physics.counters
    assert c.late_frames == 1 and c.restarts == 0
    on = exchange(frame(200))  # the next frame flies on from where 199 left off
    assert on["timestamp"] == pytest.approx(200 / rate) and math.hypot(*on["velocity"][:2]) >= speed
    far = exchange(frame(200 - LATE_WINDOW - 1))  # far behind, but past a new SITL's first second
    assert far is None and c.late_frames == 2 and c.restarts == 0
    restart = exchange(frame(0, 1500))  # far behind and back at SITL's start: a restart
    assert restart["timestamp"] == 0.0 and restart["velocity"][:2] == [0.0, 0.0] and c.restarts == 1


def test_the_first_peer_drives_the_plant_and_others_are_dropped(server):
    physics, exchange, *_ = server
    for n in range(10):
        assert exchange(servo_packet(n, throttle=1900)) is not None
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    intruder.settimeout(0.3)
    address = ("127.0.0.1", physics_port(server))
    for n in (0, 10, 11):
        intruder.sendto(servo_packet(n, throttle=1000), address)
        with pytest.raises(TimeoutError):
            intruder.recv(65536)  # never answered
    assert physics.counters.other_peers == 3 and physics.counters.restarts == 0
    assert exchange(servo_packet(10, throttle=1900))["timestamp"] == pytest.approx(10 / 400)
    time.sleep(PEER_SILENCE_S + 0.2)  # the peer has gone quiet: a SITL starting afresh elsewhere takes over
    intruder.sendto(servo_packet(0), address)
    reply = json.loads(intruder.recv(65536).decode())
    assert reply["timestamp"] == 0.0 and physics.counters.peer_changes == 1 and physics.counters.restarts == 1
    intruder.close()


def physics_port(server) -> int:
    return server[3][0][1]


def test_constant_throttle_gives_the_fmu_trajectory(server, fmu3):
    _, exchange, scenario, _ = server
    frames, rate, throttle, steer = 400, 400, 1750, 1600
    replies = [exchange(servo_packet(n, rate=rate, steer=steer, throttle=throttle)) for n in range(frames + 1)]
    thrust, delta = calibration_of(scenario).pwm_to_command(steer, throttle)
    assert thrust == pytest.approx(0.5 * scenario.limits.T_max) and delta == pytest.approx(0.2 * 0.5)
    with PlantFMU(fmu3, scenario.plant_parameters()) as plant:
        for k, reply in enumerate(replies):
            out = plant.read_outputs()
            assert reply["position"][:2] == [out[1], out[0]]  # north = y, east = x
            assert reply["velocity"][:2] == [out[7], out[6]]
            plant.set_inputs(thrust, delta)
            plant.advance_to((k + 1) / rate)
    assert math.hypot(*replies[-1]["position"][:2]) > 0.01  # it moved


def test_accelerometer_at_rest_reads_minus_g_on_z(server):
    _, exchange, *_ = server
    reply = exchange(servo_packet(1))
    reply = exchange(servo_packet(2))
    assert reply["imu"]["accel_body"] == [0.0, 0.0, -GRAVITY]
    assert reply["imu"]["gyro"] == [0.0, 0.0, 0.0]


def test_acv_sitl_physics_command_answers_and_logs(tmp_path):
    out = tmp_path / "sitl.mcap"
    port = free_port()
    proc = acv("sitl-physics", "--listen", f"127.0.0.1:{port}", "--duration", "5", "--out", str(out))
    sitl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sitl.settimeout(0.5)
    replies = []
    deadline = time.monotonic() + 20
    n = 0
    while len(replies) < 100 and time.monotonic() < deadline:
        sitl.sendto(servo_packet(n, rate=50, throttle=1700), ("127.0.0.1", port))
        try:
            replies.append(json.loads(sitl.recv(65536)))
            n += 1
        except (TimeoutError, ConnectionRefusedError):
            time.sleep(0.1)  # not listening yet
    sitl.close()
    _stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert len(replies) == 100 and replies[-1]["timestamp"] == pytest.approx(99 / 50)
    record = read_run(out)
    assert record.complete and record.ticks.size == 100
    assert record.counts["/sitl/servo"] == 100
    assert record.ticks["thrust"][-1] == pytest.approx(0.4 * 2.0)


def _calibration(table: dict, T_max: float = 2.0, delta_max: float = 0.5) -> ActuatorCalibration:
    return calibration_of(parse_scenario({"calibration": table, "limits": {"T_max": T_max, "delta_max": delta_max}}))


def test_calibration_round_trips_and_respects_reversal():
    cal = _calibration({"steering": {"channel": 1, "pwm_min": 1100, "pwm_trim": 1520, "pwm_max": 1900,
                                     "reversed": True}})
    for thrust, delta in ((0.0, 0.0), (1.0, 0.25), (2.0, -0.5), (-1.5, 0.1)):
        steer, throttle = cal.command_to_pwm(thrust, delta)
        back_t, back_d = cal.pwm_to_command(steer, throttle)
        assert back_t == pytest.approx(thrust, abs=2.0 / 500) and back_d == pytest.approx(delta, abs=0.5 / 380)
    assert cal.command_to_pwm(0.0, 0.5)[0] == 1100  # reversed: full right steering is pwm_min
    assert cal.command_to_pwm(5.0, 0.0)[1] == 2000  # clamped
    assert cal.pwm_to_command(1520, 0) == (0.0, 0.0)  # an output that is off is no command
    assert cal.pwm_to_command(2500, 900) == (0.0, 0.0)  # and so is one outside its calibrated range
    curved = _calibration({"thrust_exponent": 2.0})
    assert curved.pwm_to_command(1500, 1750)[0] == pytest.approx(2.0 * 0.25)
    assert curved.thrust_to_norm(0.5) == pytest.approx(0.5)
