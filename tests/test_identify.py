"""`acv identify` where the truth is known: acv sim flights of the `identify` manoeuvre on a plant
the fit does not know (mass x1.3, friction x0.7) give every parameter the flight determines within
2 % (without noise) and 5 % (with a SITL flight's measurement noise and command delay added); the
fitted scenario flies in acv sim as it is; what eq. (3) cannot determine is refused by name; and
a log that cannot support a fit is an error naming why, never a fit printed as if sound."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from conftest import acv_run
from mcap.reader import make_reader
from mcap.writer import Writer

from controller_runtime.errors import UserError
from controller_runtime.identify.fit import fit
from controller_runtime.identify.flight_data import Segment, read_flight
from controller_runtime.identify.report import _split, nominal_scenario
from controller_runtime.runtime.plants import plant_fmu_path
from controller_runtime.scenario import load_scenario

TRUTH = {"m": 0.585 * 1.3, "J": 0.01 * 1.3, "d_u": 0.07, "d_v": 0.14, "d_r": 0.0035, "d_us": 0.007, "d_vs": 0.007,
         "d_rs": 0.00035}
LINEAR = ("m", "J", "d_u", "d_v", "d_r")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """45 s of the identify manoeuvre on the mismatched plant, logged at 50 Hz."""
    folder = tmp_path_factory.mktemp("identify")
    scenario = folder / "mismatch.toml"
    scenario.write_text('extends = "identify"\nduration = 45.0\n[model_mismatch]\nmass = 1.3\nfriction = 0.7\n')
    run = acv_run("sim", "--config", str(scenario), "--out", str(folder / "flight.mcap"))
    assert run.returncode == 0, run.stderr
    return folder / "flight.mcap"


def test_a_sim_flight_gives_the_plants_parameters_and_a_scenario_that_flies(flown, tmp_path):
    run = acv_run("identify", str(flown), "--out", str(tmp_path / "craft.toml"), "--plot", str(tmp_path), timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    fitted = load_scenario(config=tmp_path / "craft.toml")
    for name, truth in TRUTH.items():
        assert getattr(fitted.vehicle, name) == pytest.approx(truth, rel=0.02), name
    assert fitted.config.model_mismatch.mass == 1.0 and fitted.vehicle.a == 0.14  # held: eq. (3) has it over J
    assert "validation on the held-out 30%" in run.stdout and "95 % +-" in run.stdout
    rms = float(run.stdout.split("RMS position ")[1].split(" m")[0])
    assert rms < 1e-3  # the held-out windows, open loop from the measured state
    assert (tmp_path / "identify.png").stat().st_size > 20_000
    sim = acv_run("sim", "--config", str(tmp_path / "craft.toml"), "--duration", "2", "--out",
                  str(tmp_path / "again.mcap"))
    assert sim.returncode == 0, sim.stderr


def _wander(rng, n: int, dt: float, sigma: float, seconds: float) -> np.ndarray:
    """n samples of two Gauss-Markov processes: spread sigma, correlation time `seconds`."""
    a = math.exp(-dt / seconds)
    out, x = np.empty((n, 2)), rng.normal(0.0, sigma, 2)
    for i in range(n):
        x = a * x + math.sqrt(1.0 - a * a) * sigma * rng.normal(size=2)
        out[i] = x
    return out


def _noisy(flight, seed: int = 3, delay: float = 0.04, wander: float = 0.0):
    """The flight as a SITL link measures it: the EKF's noise on each state (ArduPilot SITL, README:
    velocity 0.0045 m/s) and a command that reaches the plant `delay` later than it was logged; with
    `wander`, the body velocities also wander by that much over about 10 s, as EKF3's do on SITL
    (docs/guide/identify.md)."""
    rng = np.random.default_rng(seed)
    sigma = np.array([0.005, 0.005, math.radians(0.3), 0.0045, 0.0045, 0.003])
    segments = []
    for s in flight.segments:
        dt = float(np.median(np.diff(s.t)))
        shift = round(delay / dt)
        commands = np.vstack([s.commands[shift:], np.repeat(s.commands[-1:], shift, axis=0)])  # logged earlier
        state = s.state + rng.normal(0.0, sigma, s.state.shape)
        if wander:
            state[:, 3:5] += _wander(rng, s.t.size, dt, wander, 10.0)
        segments.append(Segment(s.t, state, commands, s.source))
    flight.segments, flight.command_delay = segments, delay
    return flight


def _fit(flight):
    nominal_sc = nominal_scenario(flight.scenario)
    nominal = {k: getattr(nominal_sc.vehicle, k) for k in ("m", "J", "a", "b_f", "d_u", "d_v", "d_r", "d_us",
                                                           "d_vs", "d_rs")}
    return fit(_split(flight)[0], None, plant_fmu_path(nominal_sc), nominal_sc.plant_parameters(), nominal)


def test_with_a_sitl_flights_noise_and_delay_the_linear_terms_stay_within_5_percent(flown):
    result = _fit(_noisy(read_flight([flown])))
    for name in LINEAR:
        assert result.values[name] == pytest.approx(TRUTH[name], rel=0.05), (name, result.values[name])
        assert result.interval[name] > 0


def test_a_velocity_that_wanders_as_ekf3s_widens_the_surge_and_sway_intervals_to_cover_the_plant(flown):
    """A wander of 1.4 cm/s over 10 s, EKF3's on SITL, moves d_u and d_us apart as on SITL. With every
    tick's residual taken as independent the 95 % intervals miss the plant's values on this draw (d_u
    9.0 % off at +-2.1 %, d_v 2.6 % at +-1.7 %, d_us 24 % at +-14 %); with each window one draw they
    are +-13, +-18 and +-119 % and cover them."""
    result = _fit(_noisy(read_flight([flown]), wander=0.014))
    for name in ("m", "d_u", "d_v", "d_us"):
        if name in result.fitted:
            error = abs(result.values[name] - TRUTH[name])
            assert error <= result.interval[name], (name, result.values[name], result.interval[name])
    assert "m" in result.fitted and "d_u" in result.fitted
    assert result.interval["d_u"] > 0.05 * result.values["d_u"]  # the white-noise fit's is 1.7 %


@pytest.mark.parametrize(("names", "words"), [
    ("J,a", "eq. (3) holds J only over a"),
    ("b_f", "it is the calibration's"),
    ("mass", "--fit mass: not a parameter of eq. (3)"),
])
def test_what_eq3_cannot_determine_is_refused_by_name(flown, tmp_path, names, words):
    run = acv_run("identify", str(flown), "--fit", names, "--out", str(tmp_path / "x.toml"))
    assert run.returncode == 2 and words in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "x.toml").exists()


def test_a_flight_without_a_turn_says_nothing_about_the_yaw(tmp_path):
    straight = tmp_path / "straight.toml"  # a rudder of 1e-6 rad: the heading never changes, the yaw is never excited
    straight.write_text('extends = "identify"\nduration = 15.0\n[limits]\ndelta_max = 1e-6\n'
                        '[excitation]\nrudder = 0.0\n')
    assert acv_run("sim", "--config", str(straight), "--out", str(tmp_path / "s.mcap")).returncode == 0
    run = acv_run("identify", str(tmp_path / "s.mcap"), "--fit", "m,J", "--out", str(tmp_path / "x.toml"),
                  timeout=300)
    assert run.returncode == 2, run.stdout + run.stderr
    assert "--fit J: these logs do not determine it" in run.stderr


def _rewrite(src, dst, ticks) -> None:
    """The log with its /acv/tick messages passed through `ticks` (None drops one), as mcap writes."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        messages = [(ch, m) for _, ch, m in reader.iter_messages(log_time_order=False)]
    with open(dst, "wb") as out:
        w = Writer(out)
        w.start(profile="", library="a test")
        schemas = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channels = {cid: w.register_channel(c.topic, c.message_encoding, schemas.get(c.schema_id, 0))
                    for cid, c in summary.channels.items()}
        for name, values in meta:
            w.add_metadata(name, values)
        for k, (ch, m) in enumerate(messages):
            data = ticks(k, m.data) if ch.topic == "/acv/tick" else m.data
            if data is not None:
                w.add_message(channels[ch.id], m.log_time, data, m.publish_time, m.sequence)
        w.finish()


def _nan_x(k: int, data: bytes) -> bytes:
    return data[:12] + struct.pack("<d", math.nan) + data[20:] if k == 700 else data


@pytest.mark.parametrize(("case", "words"), [
    ("no ticks", "holds no ticks: no commands and no state to fit"),
    ("nan", "ticks hold a value that is not finite"),
    ("short", "s of fresh ticks between --from and --to: a fit needs at least 10 s"),
    ("still", "the craft never moves faster than"),
])
def test_a_log_that_cannot_support_a_fit_is_refused_saying_why(flown, tmp_path, case, words):
    log = tmp_path / "bad.mcap"
    extra = []
    if case == "no ticks":
        _rewrite(flown, log, lambda k, data: None)
    elif case == "nan":
        _rewrite(flown, log, _nan_x)
    elif case == "short":
        log, extra = flown, ["--from", "10", "--to", "12"]
    else:
        still = tmp_path / "still.toml"
        still.write_text('extends = "identify"\nduration = 12.0\n[limits]\nT_max = 1e-6\n[excitation]\nthrust = 0.0\n'
                         "rudder = 0.0\n[initial]\nx = 0.0\ny = 0.0\ntheta = 0.0\n")
        assert acv_run("sim", "--config", str(still), "--out", str(log)).returncode == 0
    run = acv_run("identify", str(log), *extra, "--out", str(tmp_path / "x.toml"))
    assert run.returncode == 2, run.stdout + run.stderr
    assert words in run.stderr and "Traceback" not in run.stderr and "fitted" not in run.stdout


def test_a_damaged_log_is_exit_11(flown, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(flown.read_bytes()[: flown.stat().st_size // 2])
    run = acv_run("identify", str(cut), "--out", str(tmp_path / "x.toml"))
    assert run.returncode == 11 and "damaged or truncated" in run.stderr


def test_the_user_error_names_a_missing_file(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        read_flight([tmp_path / "none.mcap"])


def test_a_flight_of_a_scenario_file_gives_a_whole_scenario_file(flown, tmp_path):
    """A run whose scenario is no built-in: the fitted file holds the run's whole scenario, as it
    was resolved, with [vehicle] replaced; it loads and flies as that scenario does."""
    from controller_runtime.identify.fit import Fit
    from controller_runtime.identify.report import write_scenario
    from controller_runtime.scenario import parse_scenario

    flight = read_flight([flown])
    flight.scenario = parse_scenario({**flight.scenario.table, "name": "my_craft"})
    values = {**{k: getattr(flight.scenario.vehicle, k) for k in ("m", "J", "a", "b_f", "d_u", "d_v", "d_r", "d_us",
                                                                  "d_vs", "d_rs")}, "m": 0.7}
    write_scenario(tmp_path / "craft.toml", flight, Fit(values, ["m"], {"m": 0.01}, np.eye(1)), [flown])
    again = load_scenario(config=tmp_path / "craft.toml")
    assert again.name == "my_craft_identified" and again.vehicle.m == 0.7
    assert again.config.model_mismatch.mass == 1.0
    for table in ("controller", "reference", "limits", "excitation", "initial"):
        assert again.table[table] == flight.scenario.table[table], table


def test_coast_downs_cut_the_thrust_in_the_last_seconds_of_each_period(tmp_path):
    """[excitation] coast: the thrust is 0 in the last `coast` seconds of every `coast_every`, where
    the same flight without coasts thrusts; before the first coast both fly the same commands."""
    from controller_runtime.log.reader import read_run

    flights = {}
    for name, extra in (("coast", "coast = 1.5\ncoast_every = 6.0\n"), ("plain", "")):
        (tmp_path / f"{name}.toml").write_text(f'extends = "identify"\nduration = 14.0\n[excitation]\n{extra}')
        run = acv_run("sim", "--config", str(tmp_path / f"{name}.toml"), "--out", str(tmp_path / f"{name}.mcap"))
        assert run.returncode == 0, run.stderr
        flights[name] = read_run(tmp_path / f"{name}.mcap").ticks
    t = flights["coast"]["t"]
    in_coast = t % 6.0 >= 4.5 + 1e-9
    assert np.all(flights["coast"]["thrust"][in_coast] == 0.0)
    assert np.mean(flights["plain"]["thrust"][in_coast] > 0.0) > 0.3
    before = t < 4.5
    assert np.array_equal(flights["coast"]["thrust"][before], flights["plain"]["thrust"][before])
    bad = tmp_path / "bad.toml"
    bad.write_text('extends = "identify"\n[excitation]\ncoast = 6.0\ncoast_every = 6.0\n')
    run = acv_run("sim", "--config", str(bad), "--out", str(tmp_path / "b.mcap"))
    assert run.returncode == 2 and "must be shorter than coast_every" in run.stderr and "Traceback" not in run.stderr


def test_a_window_that_closes_before_its_first_command_arrives_flies_on_that_command():
    """A segment shorter than the link's command delay: no command of its own reaches the plant in
    it, so the window holds the first one from its start (as the delayed commands always did)."""
    from controller_runtime.identify.fit import windows
    from controller_runtime.identify.flight_data import Flight

    t = np.arange(20) * 0.02
    seg = Segment(t, np.zeros((20, 6)), np.column_stack([np.linspace(0.1, 0.3, 20), np.zeros(20)]), "short")
    (win,) = windows(Flight(load_scenario("identify"), [seg], 0.5, 50.0))
    assert win.change_t.tolist() == [0.0] and win.change_cmd.tolist() == [[0.1, 0.0]]
