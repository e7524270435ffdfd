"""Against the real PX4 (../shared/px4-sitl or ACV_PX4: PX4 main with its SIH Ackermann rover):
`acv hil --autopilot px4` reaches MANUAL, arms, drives the rover for 10 s; a mode PX4 refuses
(acknowledged ACCEPTED first, then refused) is reported as refused; a disarm in the middle of a
run ends it with its own status. And PX4 on our physics (`acv sitl --autopilot px4`: PX4's
simulator_mavlink driven by the plant FMU): EKF2 converges on our sensors, PX4's estimate moves
with the FMU's true state, the circle is flown, `acv replay --verify` passes and measures the
link, and a lost simulator ends the run neutral with DISARM sent. Skipped, with the reason, where
PX4 or a network namespace is missing; CI has both."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import acv, acv_run, follow_until_armed, foxglove_ticks, free_port, mavlink_frames
from helpers.sitl_harness import HELPERS, Netns, netns_problem, px4_dir, px4_rootfs

from controller_runtime.log import sitl_plant
from controller_runtime.log.mavlink_frames import decode as decode_frame
from controller_runtime.log.reader import read_run
from hil.mavlink.dialect import mavlink
from hil.px4.sensors import RECEIVERS
from hil.px4.sitl import PHYSICS_NAME, free_instance

PX4 = px4_dir()
REASON = ("no PX4 SITL (set ACV_PX4 or provide ../shared/px4-sitl)" if PX4 is None else netns_problem())
pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.skipif(REASON is not None, reason=REASON or "")]
LINK = "udpin:127.0.0.1:14550"  # PX4's ground-station link sends here


@contextlib.contextmanager
def _sih(work):
    """PX4 with its SIH rover booted in a namespace of its own, in the scratch rootfs `work`."""
    env, instance = px4_rootfs(work), free_instance()  # a second one boots while the module's runs
    with Netns() as ns:
        console = open(work / "px4.txt", "wb")  # noqa: SIM115 - closed at teardown
        proc = ns.popen("px4", "-d", "-i", str(instance), cwd=work, env=env, stdout=console)
        ns.onboard = f"udpin:127.0.0.1:{14540 + instance}"  # its onboard link (etc/init.d-posix/px4-rc.mavlink)
        # PX4's imbalanced-propeller detector reads the SIH rover's motion as a bad propeller and
        # then refuses every arming until a reboot (what `acv hil` warns of): off, as on a real craft
        ns.acv_params = ns.python("px4_gcs.py", ns.onboard, "param", "FD_IMB_PROP_THR", "0")
        yield ns
        proc.send_signal(signal.SIGINT)  # PX4 stops on SIGINT, then SIGTERM
        with contextlib.suppress(Exception):  # the namespace's teardown kills what is left
            proc.wait(timeout=10)
        console.close()


def _console(work) -> str:
    """The end of PX4's console, for a failure's message."""
    return "\n--- PX4 console (end) ---\n" + (work / "px4.txt").read_text(errors="replace")[-3000:]


def _until_armed(hil, work) -> tuple[list[str], threading.Thread]:
    """Read acv hil's stdout in a thread until it says armed (150 s at most); (its lines, the reader)."""
    lines, reader = follow_until_armed(hil)
    assert "armed\n" in lines, "".join(lines) + _console(work)
    return lines, reader


@pytest.fixture(scope="module")
def px4(tmp_path_factory):
    work = tmp_path_factory.mktemp("px4")
    with _sih(work) as ns:
        yield ns, work


def test_integer_parameters_are_read_and_set_as_px4_encodes_them(px4):
    ns, _ = px4
    assert ns.acv_params.returncode == 0, ns.acv_params.stderr
    # PX4's default threshold (an int32 sent bytewise: 30, not the float 4.2e-44 its bits make)
    assert json.loads(ns.acv_params.stdout.splitlines()[-1]) == {"before": 30.0, "after": 0.0}


def test_the_rtk_receivers_ekf2_floors_are_this_px4s_parameters_with_the_defaults_it_lowers(px4):
    """hil/px4/sensors.py's rtk receiver lowers EKF2's GNSS noise floors from PX4's defaults."""
    ns, _ = px4
    defaults = {"EKF2_GPS_P_NOISE": 0.5, "EKF2_GPS_V_NOISE": 0.3}
    assert {name for name, _ in RECEIVERS["rtk"].ekf2} == set(defaults)
    for name, value in RECEIVERS["rtk"].ekf2:
        run = ns.python("px4_gcs.py", ns.onboard, "param", name)
        assert run.returncode == 0, run.stdout + run.stderr
        assert json.loads(run.stdout.splitlines()[-1])["before"] == pytest.approx(defaults[name])
        assert value < defaults[name]


def test_acv_hil_drives_px4_in_manual(px4):
    ns, work = px4
    log = work / "drive.mcap"
    hil = ns.acv("hil", "--connect", LINK, "--autopilot", "px4", "--scenario", "vehicle", "--duration", "10",
                 "--set-failsafe", "--out", str(log))
    out, _ = hil.communicate(timeout=120)
    assert hil.returncode == 0, out + _console(work)
    assert "mode: MANUAL" in out and "armed" in out
    assert "not confirmable: output 3 is no motor on this PX4 (PWM_MAIN_FUNC3 = 0)" in out  # SIH's is on 2
    record = read_run(log)
    ticks, result = record.ticks, record.result()
    assert ticks.size + result["missed_cycles"] == 500
    assert result["stale_ticks"] <= 0.05 * ticks.size
    assert math.hypot(ticks["x"][-1] - ticks["x"][0], ticks["y"][-1] - ticks["y"][0]) > 1.0  # it drove
    ids = {decode_frame(data)[0] for _, data in record.messages["/mavlink/rx"]}
    assert ids & {8, 380, 410, 411, 436}  # ids this pymavlink does not know: logged, skipped, no crash


def test_a_mode_px4_refuses_after_accepting_is_reported(px4):
    ns, _ = px4
    run = ns.python("px4_gcs.py", LINK, "mode", "9", "0")  # no such main mode
    assert "refused: the vehicle refused to enter main 9 sub 0 mode" in run.stdout, run.stdout + run.stderr
    assert "TEMPORARILY_REJECTED" in run.stdout


def test_a_px4_without_a_stop_for_a_silent_bridge_is_refused_and_then_set(px4):
    """SIH's rover returns home when its manual input is lost (NAV_RCL_ACT 2): refused, exit 5,
    the parameter named; `--set-failsafe` writes hil/mavlink/failsafe.py's values and reads them back."""
    ns, work = px4
    assert ns.python("px4_gcs.py", ns.onboard, "param", "NAV_RCL_ACT", "2").returncode == 0
    refused = ns.acv("hil", "--connect", LINK, "--autopilot", "px4", "--duration", "2", "--out",
                     str(work / "refused.mcap"))
    out, _ = refused.communicate(timeout=120)
    assert refused.returncode == 5 and "NAV_RCL_ACT is 2, not 1 or 6" in out, out
    assert "armed" not in out.splitlines()


def test_a_killed_bridge_leaves_px4_holding_then_disarmed_by_its_own_failsafe(px4):
    """`kill -9` of acv hil mid-flight: PX4's manual-input loss (NAV_RCL_ACT 6 after COM_RC_LOSS_T,
    set by --set-failsafe) holds the rover without thrust, then disarms it after COM_FAIL_ACT_T."""
    ns, work = px4
    hil = ns.acv("hil", "--connect", LINK, "--autopilot", "px4", "--duration", "60", "--set-failsafe", "--out",
                 str(work / "killed-bridge.mcap"))
    _until_armed(hil, work)
    watcher = ns.popen(sys.executable, str(HELPERS / "px4_gcs.py"), ns.onboard, "watch", "16", text=True)
    assert watcher.stdout.readline().strip() == "watching"
    time.sleep(2.0)  # driving
    killed = time.time()
    hil.kill()
    hil.wait(timeout=30)
    samples = [json.loads(line) for line in watcher.communicate(timeout=60)[0].splitlines()]
    manual = 1 << 16  # PX4's MANUAL as HEARTBEAT.custom_mode
    assert any(s["armed"] and s["mode"] == manual for s in samples if s["t"] < killed), samples[:5]
    stopped = next((s["t"] - killed for s in samples if s["t"] > killed and (not s["armed"] or s["mode"] != manual)),
                   None)
    assert stopped is not None and stopped <= 0.5 + 1.0, f"still driving in MANUAL after the kill: {samples[-5:]}"
    assert any(not s["armed"] for s in samples if s["t"] > killed), f"PX4 never disarmed: {samples[-5:]}"


def test_a_disarm_in_the_middle_of_a_run_ends_it(tmp_path):
    """On a PX4 of its own: what the drive before it left in the SIH (a CI run once found its
    sensors stale after the drive) cannot decide this test."""
    with _sih(tmp_path) as ns:
        log = tmp_path / "disarmed.mcap"
        hil = ns.acv("hil", "--connect", LINK, "--autopilot", "px4", "--duration", "60", "--set-failsafe",
                     "--out", str(log))
        lines, reader = _until_armed(hil, tmp_path)
        time.sleep(3)  # driving
        assert ns.python("px4_gcs.py", ns.onboard, "disarm").returncode == 0
        hil.wait(timeout=60)
        reader.join(timeout=5)
        out = "".join(lines)
        assert hil.returncode == 8, out + _console(tmp_path)
        assert "the vehicle disarmed during the run" in out


# -- PX4 on our physics: `acv sitl --autopilot px4` (hil/px4/sitl.py, hil/px4/physics.py) -------------------

FLIGHT_S = 30.0


def _plant(record) -> np.ndarray:
    """(log ns, x, y, theta, u, v, r, thrust, delta) of /sitl/plant: the FMU's true state."""
    rows = sitl_plant.table(record.messages[sitl_plant.TOPIC])
    return np.delete(rows, 1, axis=1)  # without the plant time


def _px4_positions(record) -> np.ndarray:
    """(log ns, north, east) of PX4's LOCAL_POSITION_NED, decoded by pymavlink's parser."""
    parser = mavlink.MAVLink(None)
    out = []
    for ns, payload in record.messages["/mavlink/rx"]:
        if decode_frame(payload)[0] != 32:
            continue
        for msg in parser.parse_buffer(decode_frame(payload)[1]) or []:
            out.append((ns, msg.x, msg.y))
    return np.array(out)


@pytest.fixture(scope="module")
def px4_flight(tmp_path_factory):
    """One flight on the RTK receiver (`vehicle_px4_rtk`; the SBAS one, the default, is flown by
    the killed-simulator test and the NMPC's), watched live by a Foxglove client in our namespace
    (`--foxglove` carries the port out of acv sitl's: hil/sitl/netns_forward.py)."""
    work = tmp_path_factory.mktemp("px4-physics")
    log, port = work / "px4.mcap", free_port(socket.SOCK_STREAM)
    (work / "tmp").mkdir()  # its own TMPDIR, which the run must leave empty
    proc = acv("sitl", "--autopilot", "px4", "--gnss", "rtk", "--px4", str(PX4), "--duration", str(FLIGHT_S),
               "--foxglove", str(port), "--out", str(log), env={**os.environ, "TMPDIR": str(work / "tmp")})
    try:
        live = foxglove_ticks(port, proc, 100, timeout=150)
    finally:
        stdout, stderr = proc.communicate(timeout=150)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), log, work, live


def test_acv_sitl_flies_px4_on_the_fmu(px4_flight):
    run, log, work, _ = px4_flight
    assert run.returncode == 0, run.stdout + run.stderr
    for stage in ("connected to its simulator", "vehicle ready", "mode: MANUAL", "armed", "disarm confirmed",
                  "neutral confirmed (SERVO_OUTPUT_RAW)"):  # the fan's output at its minimum, read from PX4
        assert stage in run.stdout, run.stdout
    record = read_run(log)
    assert {"/acv/tick", "/sitl/plant", "/sitl/controls", "/mavlink/rx", "/mavlink/tx"} <= set(record.counts)
    assert record.metadata["acv.run"]["sensor_seed"] == 1  # the simulated sensors' noise draw, for a rerun
    assert record.metadata["acv.run"]["gnss"] == "rtk"  # and the receiver they come from
    assert record.metadata["acv.run"]["scenario"]["name"] == "vehicle_px4_rtk"  # its default there
    ticks, result = record.ticks, record.result()
    assert result["stale_ticks"] <= 0.05 * ticks.size
    late = ticks[ticks["t"] >= FLIGHT_S / 2]
    rms = math.sqrt(np.mean(late["x_e"] ** 2 + late["y_e"] ** 2))
    assert rms <= 0.3, f"RMS position error over the second half {rms:.3f} m"
    console = (work / "px4.px4.txt").read_text()
    assert re.search(r"Simulator connected on TCP port 456\d", console) and "Disarmed by external command" in console
    assert result["physics_invalid_controls"] == 0 and result["physics_other_systems"] == 0
    left = [p.name for p in (work / "tmp").iterdir()]
    assert not left, f"acv sitl --foxglove left {left} in its TMPDIR"  # the live socket's folder too


def test_px4s_estimate_follows_the_fmus_state(px4_flight):
    """EKF2 converged on our sensors: PX4's LOCAL_POSITION_NED moves with the plant's true state
    (the same displacement start to end, within 0.5 m), and tracks it all along."""
    _, log, _, _ = px4_flight
    record = read_run(log)
    plant, px4 = _plant(record), _px4_positions(record)
    armed = px4[px4[:, 0] >= record.tick_log_ns[0]]
    north = np.interp(armed[:, 0], plant[:, 0], plant[:, 2])  # the paper's y is north, x east
    east = np.interp(armed[:, 0], plant[:, 0], plant[:, 1])
    moved_plant = np.hypot(north[-1] - north[0], east[-1] - east[0])
    assert moved_plant > 1.0  # it flew
    drift = math.hypot((armed[-1, 1] - armed[0, 1]) - (north[-1] - north[0]),
                       (armed[-1, 2] - armed[0, 2]) - (east[-1] - east[0]))
    assert drift <= 0.5, f"PX4's estimate and the plant moved {drift:.2f} m apart start to end"
    err = np.hypot(armed[:, 1] - north - np.mean(armed[:, 1] - north), armed[:, 2] - east - np.mean(armed[:, 2] - east))
    # about its mean, on the RTK receiver: 0.015 m on two 30 s stretches, 0.053 m on the SBAS one
    assert np.sqrt(np.mean(err ** 2)) < 0.035


def test_a_foxglove_client_outside_watches_acv_sitl_inside_its_namespace(px4_flight):
    run, _, _, (channels, payloads, running) = px4_flight
    assert run.returncode == 0, run.stdout + run.stderr
    assert all(running) and "/mavlink/rx" in channels and "/sitl/plant" in channels
    times = [float(np.frombuffer(p[4:], "<f8")[0]) for p in payloads]
    assert (np.diff(times) > 0).all()


def test_acv_replay_verifies_a_px4_log_and_measures_its_link(px4_flight):
    _, log, _, _ = px4_flight
    replay = acv_run("replay", str(log), "--verify")
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert "reproduced bit for bit" in replay.stdout and "damaged" not in replay.stdout + replay.stderr
    found = {k: int(v) for k, v in re.findall(r"(position|rudder) (\d+) ms", replay.stdout)}
    # each axis's GNSS bias out, EKF2's position is nearly current (25-40 ms on four 60 s flights, 0 on
    # one of this suite's: EKF2 predicts over its GPS's delay itself); the rudder 35 ms after the command.
    # Far below the 120-300 ms that one offset for both axes made of the simulated GPS's 0.2 m bias.
    assert found["position"] <= 100 and 10 <= found["rudder"] <= 80, found


def test_a_lost_simulator_ends_the_px4_run_neutral_and_disarming(tmp_path):
    log = tmp_path / "lost.mcap"
    proc = acv("sitl", "--autopilot", "px4", "--px4", str(PX4), "--duration", "60", "--out", str(log))
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and "armed\n" not in lines:
        time.sleep(0.5)
    time.sleep(3)  # flying
    assert subprocess.run(["pkill", "-KILL", "-x", PHYSICS_NAME]).returncode == 0, "".join(lines)
    err = proc.stderr.read()
    proc.wait(timeout=120)
    reader.join(timeout=5)
    out = "".join(lines)
    assert proc.returncode == 10, out + err  # telemetry lost; PX4, frozen without its clock, cannot confirm
    assert "Traceback" not in out + err and "no fresh telemetry" in out + err
    # PX4 without its simulator spins its sim_rcv thread at SCHED_FIFO 99: it is killed at once
    assert "the physics process ended unasked (exit code -9): PX4 killed at once" in out, out
    record = read_run(log)
    assert record.complete
    ticks = record.ticks
    assert np.diff(ticks["t"]).max() < 0.2, "the control loop was starved after the physics died"
    assert np.all(ticks["thrust"][-10:] == 0.0) and np.all(ticks["lateness_us"][-10:] == -1)  # neutral
    sent = [m for m in mavlink_frames(record, "/mavlink/tx") if m.get_type() == "COMMAND_LONG"
            and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 0]
    assert sent, "no DISARM sent after the simulator was lost"
    assert subprocess.run(["pgrep", "-f", "bin/px4 -d"], capture_output=True).returncode != 0, "PX4 left running"
