"""`acv px4-physics`'s core (hil.px4.physics, hil.px4.sensors) checked against references the
project did not write: the plant against eq. (3) solved by SciPy (tests/helpers/plant_reference.py), the
sensors statistically (means, spreads, correlation), the barometer against the standard
atmosphere written from its constants, every message round-tripped through pymavlink's own
encoder and parser. Over TCP the test plays PX4's side of simulator_mavlink; the real PX4 on
this physics is in test_px4_sitl.py."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pytest
from helpers.plant_reference import solve_zoh

from controller_runtime.scenario import load_scenario
from hil.craft.calibration import calibration_of
from hil.craft.frames import GRAVITY, heading_from_yaw
from hil.mavlink.dialect import mavlink
from hil.px4.physics import ARMED, GPS_EVERY, STALL_S, STEP_US, Px4Physics
from hil.px4.sensors import RECEIVERS, Home, SensorModel, SensorNoise
from hil.px4.simulator import serve

SCENARIO = load_scenario("vehicle")
CAL = calibration_of(SCENARIO)


def controls(steer: float, fan: float, armed: bool = True, time_usec: int = 0):
    c = [0.0] * 16
    c[CAL.steering.channel - 1], c[CAL.throttle.channel - 1] = steer, fan
    return mavlink.MAVLink_hil_actuator_controls_message(time_usec, c, 1 | (ARMED if armed else 0), 1)


def from_px4(msg, sysid: int = 1):
    """A message as PX4 sends it: encoded, then parsed by pymavlink."""
    sender = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return mavlink.MAVLink(None).parse_buffer(msg.pack(sender))[0]


def at_rest(theta: float) -> list[float]:
    return [1.0, 2.0, theta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


@pytest.fixture
def physics(fmu3):
    p = Px4Physics(fmu3, SCENARIO, CAL)
    p.start()
    yield p
    p.close()


def test_the_plant_follows_eq3_under_px4s_controls(physics):
    n = 500  # 2 s
    states = []
    for k in range(n):
        if k % 5 == 0:  # PX4's rover sends its controls every 20 ms
            physics.take(from_px4(controls(0.4, 0.5)))
        physics.step()
        states.append(list(physics.out[0:6]))
    T, delta = CAL.T_max * 0.5, CAL.delta_max * 0.4
    p = {k: v for k, v in SCENARIO.plant_parameters().items() if isinstance(v, float)}
    s0 = list(SCENARIO.initial)
    ref = solve_zoh(p, s0, lambda t: (T, delta, 0.0, 0.0, 0.0), STEP_US * 1e-6, n)
    assert physics.thrust == pytest.approx(T) and physics.delta == pytest.approx(delta)
    assert np.max(np.abs(np.array(states) - ref[1:])) < 1e-6


@pytest.mark.parametrize(("steer", "fan", "why"), [(math.nan, 0.5, "invalid"), (0.2, math.inf, "invalid"),
                                                   (1.5, 0.5, "invalid"), (0.2, 0.5, "disarmed")])
def test_what_is_no_command_is_neutral_and_counted(physics, steer, fan, why):
    physics.take(from_px4(controls(0.3, 0.3)))
    physics.take(from_px4(controls(steer, fan, armed=why != "disarmed")))
    assert (physics.thrust, physics.delta) == (0.0, 0.0)
    counted = physics.counters.invalid_controls if why == "invalid" else physics.counters.disarmed_controls
    assert counted == 1


def test_a_reversed_fan_gives_no_thrust(physics):
    physics.take(from_px4(controls(0.0, -0.8)))
    assert physics.thrust == 0.0  # the fan blows one way only


def test_another_system_is_dropped_and_counted(physics):
    physics.take(from_px4(controls(0.1, 0.2), sysid=1))
    physics.take(from_px4(controls(0.9, 0.9), sysid=7))
    assert physics.counters.other_systems == 1
    assert physics.delta == pytest.approx(0.1 * CAL.delta_max)


def test_a_stall_makes_the_plant_neutral(physics):
    physics.take(from_px4(controls(0.5, 0.5)))
    steps = round(STALL_S * 1e6 / STEP_US)
    for _ in range(steps - 1):
        physics.step()
    assert physics.thrust > 0 and physics.counters.stalls == 0
    physics.step()
    physics.step()
    assert (physics.thrust, physics.delta) == (0.0, 0.0) and physics.counters.stalls == 1


def test_px4s_request_for_ground_truth_sets_its_rate(physics):
    cmd = mavlink.MAVLink_command_long_message(0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                               mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 20000, 0, 0, 0, 0, 0)
    physics.take(from_px4(cmd))
    kinds = []
    for _ in range(50):
        kinds += [m.get_type() for m in physics.sensors()]
        physics.step()
    assert kinds.count("HIL_SENSOR") == 50 and kinds.count("HIL_STATE_QUATERNION") == 10  # 20 ms
    assert kinds.count("HIL_GPS") == 50 // GPS_EVERY


@pytest.mark.parametrize(("param1", "param2"), [(math.nan, 20000), (math.inf, 20000), (115, math.nan),
                                                (115, math.inf), (115, -1), (115, 1e30)])
def test_a_ground_truth_request_with_no_usable_number_is_ignored(physics, param1, param2):
    before = physics.truth_every
    cmd = mavlink.MAVLink_command_long_message(0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, param1, param2,
                                               0, 0, 0, 0, 0)
    physics.take(from_px4(cmd))  # a NaN or inf raised ValueError out of the physics loop
    assert physics.truth_every == before and physics.counters.other_messages >= 1


def test_the_imu_at_rest_reads_gravity_with_the_noise_it_claims():
    noise = SensorNoise()
    model = SensorModel(seed=3)
    samples = np.array([[m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro]
                        for m in (from_px4(model.imu(STEP_US * (k + 1), at_rest(0.3))) for k in range(4000))])
    mean, std = samples.mean(axis=0), samples.std(axis=0)
    assert np.allclose(mean[:3], [0.0, 0.0, -GRAVITY], atol=4 * noise.accel_bias)
    assert np.allclose(std[:3], noise.accel, rtol=0.1) and np.allclose(std[3:], noise.gyro, rtol=0.1)
    assert np.allclose(mean[:3] - [0.0, 0.0, -GRAVITY], model.accel_bias, atol=4 * noise.accel / math.sqrt(4000))
    lag1 = [np.corrcoef(samples[:-1, i], samples[1:, i])[0, 1] for i in range(6)]
    assert max(abs(c) for c in lag1) < 0.1  # white, not one draw repeated
    other = SensorModel(seed=4)
    assert not np.allclose(other.accel_bias, model.accel_bias)  # each seed its own biases


@pytest.mark.parametrize("theta", [0.0, 1.0, 2.5, -2.0])
def test_the_compass_gives_the_crafts_heading(theta):
    model = SensorModel(noise=SensorNoise(mag=0.0))
    m = from_px4(model.imu(STEP_US, at_rest(theta)))
    fn, fe, _ = Home().field_ned
    declination = math.atan2(fe, fn)
    yaw = math.atan2(-m.ymag, m.xmag) + declination
    assert heading_from_yaw(yaw) == pytest.approx(theta, abs=1e-5)
    assert math.hypot(m.xmag, m.ymag, m.zmag) == pytest.approx(math.hypot(*Home().field_ned), rel=1e-5)


def test_the_barometer_reads_the_standard_atmosphere():
    t0, lapse, g0, molar, gas = 288.15, 0.0065, 9.80665, 0.0289644, 8.31446  # ISA's constants
    alt = Home().alt
    isa = 1013.25 * (1 - lapse * alt / t0) ** (g0 * molar / (gas * lapse))
    m = from_px4(SensorModel(noise=SensorNoise(baro=0.0)).imu(STEP_US, at_rest(0.0)))
    assert m.abs_pressure == pytest.approx(isa, abs=0.05) and m.pressure_alt == pytest.approx(alt)


@pytest.mark.parametrize("receiver", sorted(RECEIVERS))
def test_gps_positions_scatter_and_wander_as_claimed(receiver):
    noise = RECEIVERS[receiver].noise
    model = SensorModel(noise=noise, seed=5)
    step = 1e-7 * math.pi / 180 * 6_378_137.0  # HIL_GPS's latitude in 1e-7 deg: 1.1 cm steps...
    white = math.hypot(noise.gps, step / math.sqrt(12))  # ...which add their own uniform noise
    out = at_rest(0.0)
    north = []
    for k in range(20000):  # 2000 s at 10 Hz
        m = from_px4(model.gps(100_000 * (k + 1), out))
        north.append((m.lat / 1e7 - Home().lat) * math.pi / 180 * 6_378_137.0 - out[1])
    north = np.array(north)
    assert m.fix_type == 3 and m.eph == round(noise.gps_eph * 100)
    expected = math.hypot(white, noise.gps_wander)
    assert north.std() == pytest.approx(expected, rel=0.35)  # one 2000 s record of a 120 s process
    diffs = np.diff(north)  # white noise dominates step to step
    assert diffs.std() == pytest.approx(math.sqrt(2) * white, rel=0.1)
    lag = round(noise.gps_wander_tau * 10)
    smooth = np.convolve(north, np.ones(50) / 50, mode="valid")
    c = np.corrcoef(smooth[:-lag], smooth[lag:])[0, 1]
    assert 0.1 < c < 0.7  # e^-1 for a Gauss-Markov process one correlation time apart


class FakePx4:
    """PX4's side of simulator_mavlink over TCP: connect, read, answer with controls."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.received = []

    def read(self, n: int) -> list:
        while len(self.received) < n:
            self.received += self.mav.parse_buffer(self.sock.recv(65536)) or []
        return self.received

    def send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.mav))


def test_over_tcp_time_is_the_plants_and_a_reconnect_starts_afresh(fmu3):
    physics = Px4Physics(fmu3, SCENARIO, CAL)
    stop, address = threading.Event(), []
    server = threading.Thread(target=serve, args=(physics, "127.0.0.1", 0, 0.0),
                              kwargs={"stop": stop.is_set, "ready": address.append}, daemon=True)
    server.start()
    deadline = time.monotonic() + 5
    while not address and time.monotonic() < deadline:
        time.sleep(0.01)
    px4 = FakePx4(address[0][1])
    first = [m for m in px4.read(300) if m.get_type() == "HIL_SENSOR"][:100]
    assert [m.time_usec for m in first] == [STEP_US * (k + 1) for k in range(100)]
    px4.send(controls(0.5, 0.5, time_usec=first[-1].time_usec))
    px4.sock.close()
    deadline = time.monotonic() + 5
    while physics.counters.disconnects == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    again = FakePx4(address[0][1])
    sensors = [m for m in again.read(50) if m.get_type() == "HIL_SENSOR"]
    assert sensors[0].time_usec == STEP_US  # a fresh plant and clock for the new PX4
    again.sock.close()
    stop.set()
    server.join(timeout=5)
    assert physics.counters.connections == 2 and physics.counters.disconnects >= 1


def _connect(port: int, proc) -> FakePx4:
    """PX4's side of `acv px4-physics` on `port`, once it listens (30 s at most)."""
    deadline = time.monotonic() + 30
    while True:
        try:
            return FakePx4(port)
        except OSError:
            assert time.monotonic() < deadline, proc.communicate(timeout=10)
            time.sleep(0.1)


def test_acv_px4_physics_counts_what_it_refused_and_logs_every_step(tmp_path):
    """The command as a user starts it: PX4's side played over TCP sends good controls, NaN
    controls and a stranger's; the summary names each, the log holds every step and PX4's raw
    controls, and nothing non-finite is written."""
    from conftest import acv, free_port

    from controller_runtime.log.reader import read_run

    port, log = free_port(socket.SOCK_STREAM), tmp_path / "px4.mcap"
    proc = acv("px4-physics", "--listen", f"127.0.0.1:{port}", "--speed", "0", "--duration", "4", "--out", str(log))
    px4 = _connect(port, proc)
    px4.read(10)
    px4.send(controls(0.2, 0.4))
    px4.send(controls(math.nan, 0.4))
    stranger = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    px4.sock.sendall(controls(0.9, 0.9).pack(stranger))
    time.sleep(0.5)
    px4.sock.close()
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, out + err
    assert "invalid 1" in out and "other systems 1" in out and "connections 1" in out, out
    assert "controls not finite or outside [-1, 1]" in out and "messages from system 9 dropped" in out
    record = read_run(log)
    ticks = record.ticks
    assert record.complete and ticks.size == record.result()["steps"] and ticks.size > 100
    assert np.isfinite(ticks["thrust"]).all() and np.isfinite(ticks["delta"]).all()
    assert record.counts["/sitl/controls"] == 2  # PX4's two, the stranger's dropped


def test_a_log_of_two_connections_is_described_as_two_runs_of_the_clock(tmp_path):
    """Each connection starts the plant's clock afresh: `acv replay` gives the rate of the steps
    (250 Hz), not the count over the span of the last run, and says the clock started again."""
    from conftest import acv, acv_run, free_port

    port, log = free_port(socket.SOCK_STREAM), tmp_path / "px4.mcap"
    proc = acv("px4-physics", "--listen", f"127.0.0.1:{port}", "--speed", "0", "--duration", "6", "--out", str(log))
    for _ in range(2):
        px4 = _connect(port, proc)
        px4.read(10)
        px4.send(controls(0.2, 0.4))
        time.sleep(0.5)
        px4.sock.close()
        time.sleep(0.3)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "connections 2" in out, out + err
    replay = acv_run("replay", str(log))
    line = next(line for line in replay.stdout.splitlines() if line.startswith("ticks: "))
    assert "in 2 runs of the clock (it started again 1 times: a reconnect)" in line, line
    assert float(line.split(" s, ")[1].split(" Hz")[0]) == pytest.approx(1e6 / STEP_US, rel=1e-6), line


@pytest.mark.parametrize(("params", "expected"), [
    ({"PWM_MAIN_FUNC3": 101}, (1000, 900)),  # our airframe on PX4's simulated outputs
    ({"PWM_MAIN_FUNC3": 102, "CA_R_REV": 2, "PWM_MAIN_MIN3": 1100, "PWM_MAIN_MAX3": 1900}, (1500, 900)),
    ({"PWM_MAIN_FUNC3": 101, "CA_R_REV": 2, "PWM_MAIN_DIS3": 0}, (1000, 900)),  # motor 1 is not reversible
    ({"PWM_MAIN_FUNC3": 201}, "output 3 is no motor on this PX4 (PWM_MAIN_FUNC3 = 201)"),
    ({}, "PX4 does not answer PWM_MAIN_FUNC3"),
])
def test_the_pwm_of_no_thrust_is_read_from_px4s_output_functions(params, expected):
    """What the shut-down accepts as neutral in PX4's SERVO_OUTPUT_RAW (hil.bridge.preflight, the real
    PX4's two cases in test_px4_sitl.py): a motor's minimum, its centre when reversible."""
    from hil.bridge.preflight import Preflight

    class Params:  # the parameter protocol's answers, as VehicleLink.read_param gives them
        def read_param(self, name, timeout=1.0, tries=3):
            return params.get(name)

    got = Preflight(Params(), "px4", say=print).px4_neutral_pwm(3)
    assert got == expected if isinstance(expected, tuple) else got.startswith(expected)


def test_the_gnss_receivers_the_cli_offers_are_the_simulators():
    from controller_runtime.cli.commands_sitl import GNSS_RECEIVERS

    assert set(GNSS_RECEIVERS) == set(RECEIVERS)
    assert RECEIVERS["rtk"].noise.gps < RECEIVERS["sbas"].noise.gps / 5  # what makes it a receiver of its own
    assert all(name.startswith("EKF2_") for r in RECEIVERS.values() for name, _ in r.ekf2)
