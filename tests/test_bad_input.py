"""Bad input as a user or an attacker gives it, to every command as a process: each row is the
exit status and the words of the message it must give, and no row may print a traceback, hang or
write anything. `{cfg}` is a scenario file holding the row's text, `{tmp}` a scratch folder."""

from __future__ import annotations

import pytest
from conftest import acv_run

HIL = ["hil", "--connect", "udpout:127.0.0.1:9", "--autopilot", "ardupilot"]
SIM = ["sim", "--config", "{cfg}", "--out", "{tmp}/x.mcap"]
P = 'extends = "paper"\n'

SITL = ["sitl", "--ardupilot", "/nonexistent/ardurover", "--duration", "1"]
CASES = [  # (id, command, scenario file, exit status, message)
    ("emulate-loss-dot", [*SITL, "--emulate-link", "loss .%"], None, 2, "loss '.%' is not a percentage"),
    ("emulate-delay-dot", [*SITL, "--emulate-link", "delay .ms"], None, 2, "'.ms' is not a duration"),
    ("emulate-rate-dot", [*SITL, "--emulate-link", "rate .bit"], None, 2, "rate '.bit' is not a rate"),
    ("emulate-delay-two-dots", [*SITL, "--emulate-link", "delay 1.2.3ms"], None, 2, "'1.2.3ms' is not a duration"),
    ("emulate-delay-10s", [*SITL, "--emulate-link", "delay 10s"], None, 2,
     "--emulate-link 'delay 10s': a delay of 10 s makes the oldest state"),
    ("out-dev-full", ["sim", "--scenario", "paper", "--duration", "1", "--out", "/dev/full"], None, 2,
     "cannot write the log /dev/full: it is not a regular file"),
    ("scheduler-empty-label", ["sweep", "{cfg}", "--out", "{tmp}/sw", "--scheduler", "tcp://a..b:1"],
     'scenario = "paper"\n[sweep]\nmode = "grid"\n[sweep.vary]\n"controller.alpha" = [4.0]\n', 2,
     "'a..b' is no host name"),
    ("duration-1e9", SIM, P + "duration = 1e9", 2, "duration must be a number <= 1e+06, got 1000000000.0"),
    ("duration-1e300", SIM, P + "duration = 1e300", 2, "duration must be a number <= 1e+06"),
    ("plant-rate-1e300", SIM, P + "plant_rate = 1e300", 2, "plant_rate must be a number <= 100000"),
    ("rates-1e-300", SIM, P + "rate = 1e-300\nplant_rate = 1e-300", 2, "rate must be a number >= 0.1"),
    ("no-tick", SIM, P + "duration = 1e-6", 2, "must hold at least one tick"),
    ("plant-rate-not-multiple", SIM, P + "plant_rate = 1500", 2, "must be a whole multiple of rate"),
    ("fmi-float", SIM, "[fmu]\nfmi = 3.0", 2, "fmu.fmi must be an integer, got 3.0"),
    ("fmi-4", SIM, "[fmu]\nfmi = 4", 2, "fmu.fmi must be one of 2, 3, got 4"),
    ("lam-nan", SIM, "[controller]\nlam = nan", 2, "controller.lam must be a finite number, got nan"),
    ("heading-gain-inf", SIM, "[controller]\nheading_gain = inf", 2, "controller.heading_gain must be a finite"),
    ("yaw-damping-nan", SIM, "[controller]\nyaw_damping = nan", 2, "controller.yaw_damping must be a finite"),
    ("turn-thrust-inf", SIM, "[controller]\nturn_thrust = inf", 2, "controller.turn_thrust must be a finite"),
    ("alpha-negative", SIM, "[controller]\nalpha = -4.0", 2, "controller.alpha"),
    ("heading-bandwidth-1e300", SIM, 'extends = "vehicle"\n[controller]\nheading_bandwidth = 1e300', 2,
     "controller.heading_bandwidth must be a number <= 1000"),
    ("heading-bandwidth-per-period", SIM, 'extends = "vehicle"\n[controller]\nheading_bandwidth = 900', 2,
     "times the period (0.001 s) must be at most 0.5"),
    ("velocity-trim-1e-300", SIM, 'extends = "vehicle"\n[controller]\nvelocity_trim = 1e-300', 2,
     "controller.velocity_trim (1e-300 s) must be 0 (off) or at least 4 periods"),
    ("predictor-1e5-hz", SIM, 'extends = "vehicle_sitl"\nrate = 100000\nplant_rate = 100000', 2,
     "control periods, more than 1000"),
    ("nmpc-max-iter-2e63", SIM, 'extends = "vehicle"\nrate = 50\n[controller]\ntype = "nmpc"\n'
     "max_iter = 9223372036854775807", 2, "controller.max_iter must be an integer <= 10000"),
    ("nmpc-substeps-1e5", SIM, 'extends = "vehicle"\nrate = 50\n[controller]\ntype = "nmpc"\nsubsteps = 100000',
     2, "controller.substeps must be an integer <= 20"),
    ("nmpc-80s-horizon-20-substeps", SIM, 'extends = "vehicle"\nrate = 50\n[controller]\ntype = "nmpc"\n'
     "horizon = 80.0\nsubsteps = 20", 2, "(400 x 20) must be at most 800"),
    ("name-path", SIM, 'name = "../evil"', 2, "name must be letters, digits"),
    ("pwm-70000", SIM, "[calibration.throttle]\npwm_max = 70000", 2,
     "calibration.throttle.pwm_max must be an integer <= 2200, got 70000"),
    ("pwm-order", SIM, "[calibration.steering]\npwm_min = 1600", 2, "must increase (min < trim < max)"),
    ("channel-20", SIM, "[calibration.steering]\nchannel = 20", 2, "calibration.steering.channel must be an integer"),
    ("channels-equal", SIM, "[calibration.steering]\nchannel = 3", 2, "steering.channel and throttle.channel must"),
    ("reference-not-table", SIM, "reference = 3", 2, "reference must be a table, got 3"),
    ("type-list", SIM, '[controller]\ntype = ["fxtsmc"]', 2, "controller.type must be a string"),
    ("type-unknown", SIM, '[controller]\ntype = "lqr"', 2, "controller.type"),
    ("sign-epsilon-negative", SIM, "[fmu]\nsign_epsilon = -1", 2, "fmu.sign_epsilon must be a number >= 0"),
    ("mass-zero", SIM, "[vehicle]\nm = 0", 2, "vehicle.m"),
    ("unknown-key", SIM, "initial.z = 2.0", 2, "unknown key initial.z"),
    ("duration-string", SIM, 'duration = "ten"', 2, "duration"),
    ("not-toml", SIM, "duration = = 3", 2, "is not valid TOML"),
    ("not-utf8", SIM, b'name = "\xff\xfe"', 2, "is not UTF-8 text"),
    ("extends-itself", SIM, 'extends = "x.toml"', 2, "extends loops back to"),
    ("extends-missing", SIM, 'extends = "nothere"', 2, "nothere"),
    ("disturbance-nan", SIM, "[disturbance]\nF_wu = nan", 2, "disturbance.F_wu"),
    ("config-dev-zero", ["sim", "--config", "/dev/zero"], None, 2, "is not a regular file"),
    ("config-nested-arrays", SIM, "a = " + "[" * 5000, 2, "nests tables or arrays too deeply"),
    ("config-nested-tables", SIM, "a = " + "{a=" * 3000, 2, "nests tables or arrays too deeply"),
    ("h-internal-1e-15", SIM, P + "[fmu]\nh_internal = 1e-15", 2, "fmu.h_internal must be a number >= 1e-09"),
    ("h-internal-1e-300", SIM, P + "[fmu]\nh_internal = 1e-300", 2, "fmu.h_internal must be a number >= 1e-09"),
    ("vehicle-listen-ipv6", ["vehicle", "--listen", "udpin:[::1]:14550"], None, 2, "not IPv6"),
    ("hil-connect-ipv6", ["hil", "--connect", "udpout:[::1]:14550", "--autopilot", "px4"], None, 2, "not IPv6"),
    ("config-missing", ["sim", "--config", "{tmp}/nothere.toml"], None, 2, "cannot read scenario file"),
    ("scenario-unknown", ["sim", "--scenario", "nothere"], None, 2, "no built-in scenario 'nothere'"),
    ("sim-duration-nan", ["sim", "--duration", "nan"], None, 2, "duration must be a finite number, got nan"),
    ("sim-rate-zero", ["sim", "--rate", "0"], None, 2, "rate must be a number >= 0.1"),
    ("out-is-directory", ["sim", "--duration", "0.1", "--out", "{tmp}"], None, 2, "it is a directory"),
    ("out-under-a-file", ["sim", "--duration", "0.1", "--out", "{cfg}/x.mcap"], "", 2, "is not a directory"),
    ("fmu-out-is-file", ["fmu", "build", "--out", "{cfg}"], "", 2, "is not a directory"),
    ("fmu-fmi-4", ["fmu", "build", "--fmi", "4"], None, 2, "invalid choice: 4"),
    ("hil-duration-0", [*HIL, "--duration", "0"], None, 2, "argument --duration: must be a number in (0, 1e+06]"),
    ("hil-stale-nan", [*HIL, "--telemetry-timeout", "nan"], None, 2, "argument --telemetry-timeout: must be a number"),
    ("hil-rate-negative", [*HIL, "--rate", "-5"], None, 2, "argument --rate: must be a number in (0, 100000]"),
    ("hil-sysid-300", [*HIL, "--sysid", "300"], None, 2, "argument --sysid: must be an integer in 1..255, got 300"),
    ("hil-url", ["hil", "--connect", "bogus:zz", "--autopilot", "px4"], None, 2, "must be a pymavlink URL"),
    ("hil-url-port", ["hil", "--connect", "udpout:127.0.0.1:70000", "--autopilot", "px4"], None, 2,
     "with a port 1..65535"),
    ("hil-method", [*HIL[:4], "px4", "--method", "rc_override"], None, 2, "--method for px4 must be one of"),
    ("hil-key-missing", [*HIL, "--signing-key", "{tmp}/nokey"], None, 2, "cannot read signing key"),
    ("hil-key-short", [*HIL, "--signing-key", "{cfg}"], "abc", 2, "signing key"),
    ("hil-scenario-pwm", [*HIL, "--config", "{cfg}"], "[calibration.throttle]\npwm_max = 70000", 2,
     "calibration.throttle.pwm_max"),
    ("sitl-physics-channel-17", ["sitl-physics", "--steering-channel", "17"], None, 2,
     "argument --steering-channel: must be an integer in 1..16, got 17"),
    ("sitl-physics-listen", ["sitl-physics", "--listen", "127.0.0.1:x"], None, 2, "--listen must be HOST:PORT"),
    ("sitl-physics-duration-nan", ["sitl-physics", "--duration", "nan"], None, 2, "argument --duration"),
    ("vehicle-rate-0", ["vehicle", "--rate", "0"], None, 2, "argument --rate: must be a number in (0, 10000]"),
    ("vehicle-override-nan", ["vehicle", "--override-timeout", "nan"], None, 2, "argument --override-timeout"),
    ("vehicle-sysid-0", ["vehicle", "--sysid", "0"], None, 2, "argument --sysid: must be an integer in 1..255"),
    ("vehicle-lat-91", ["vehicle", "--lat", "91"], None, 2, "argument --lat: must be a number in [-90, 90]"),
    ("vehicle-listen", ["vehicle", "--listen", "udpin:1.2.3"], None, 2, "argument --listen"),
    ("sitl-speedup", ["sitl", "--speedup", "0"], None, 2, "argument --speedup"),
    ("sitl-seed-ardupilot", ["sitl", "--seed", "2"], None, 2, "--seed is for --autopilot px4"),
    ("sitl-gnss-ardupilot", ["sitl", "--gnss", "rtk"], None, 2, "--gnss is for --autopilot px4"),
    ("px4-physics-gnss", ["px4-physics", "--gnss", "dgps"], None, 2, "argument --gnss: invalid choice"),
    ("sitl-seed-negative", ["sitl", "--autopilot", "px4", "--seed", "-1"], None, 2, "argument --seed"),
    ("replay-missing", ["replay", "{tmp}/nothere.mcap"], None, 2, "no log file at"),
    ("replay-not-mcap", ["replay", "{cfg}"], "duration = 3", 2, "is not a readable MCAP log"),
    ("replay-port-0", ["replay", "{cfg}", "--foxglove", "--port", "0"], "", 2, "argument --port"),
    ("replay-send-unconfirmed", ["replay", "{cfg}", "--mavlink", "udpout:127.0.0.1:9"], "", 2, ""),
]


@pytest.mark.parametrize(("command", "text", "status", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_gets_its_exit_status_and_a_message_naming_it(tmp_path, command, text, status, message):
    cfg = tmp_path / "x.toml"
    if text is not None:
        cfg.write_bytes(text if isinstance(text, bytes) else text.encode())
    args = [a.replace("{cfg}", str(cfg)).replace("{tmp}", str(tmp_path)) for a in command]
    run = acv_run(*args, timeout=60, cwd=tmp_path)
    assert run.returncode == status, run.stdout + run.stderr
    assert message in run.stderr, run.stderr
    assert "Traceback" not in run.stdout + run.stderr
    made = sorted(p.name for p in tmp_path.rglob("*") if p != cfg)
    assert made == [], f"a refused command wrote {made}"  # nothing started: no log, no logs/ folder


def test_a_config_that_never_ends_is_refused_at_once(tmp_path):
    """A FIFO (whose open() would wait for a writer) and an `extends` symlink to /dev/urandom."""
    import os

    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    (tmp_path / "random.toml").symlink_to("/dev/urandom")
    (tmp_path / "ext.toml").write_text('extends = "random.toml"\n')
    for config, words in ((fifo, "fifo.toml is not a regular file"), (tmp_path / "ext.toml", "is not a regular file")):
        run = acv_run("sim", "--config", str(config), timeout=30, cwd=tmp_path)
        assert run.returncode == 2 and words in run.stderr and "Traceback" not in run.stderr, run.stderr


def test_foxglove_on_a_busy_port_is_refused_by_name(tmp_path):
    import socket

    log = tmp_path / "x.mcap"
    assert acv_run("sim", "--duration", "0.2", "--out", str(log)).returncode == 0
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        run = acv_run("replay", str(log), "--foxglove", "--port", str(port), timeout=30)
    assert run.returncode == 2 and f"--foxglove cannot serve on 127.0.0.1:{port}" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr
