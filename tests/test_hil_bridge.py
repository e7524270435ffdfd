"""`acv hil` against `acv vehicle`: two real processes over UDP on loopback. Frames in the log
are decoded with pymavlink's own parser."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import acv as _acv
from conftest import counters, free_port, log_messages, mavlink_frames, wait_until_armed

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario, with_overrides

pytestmark = pytest.mark.slow  # real-time runs of tens of seconds

FACTOR = 2.0  # stated: the HIL RMS position error is within twice the simulated one at the same rate
_port = free_port
_frames = mavlink_frames


def _vehicle_counters(out: str) -> dict[str, int]:
    return counters(out.splitlines()[-1])


def test_hil_tracks_the_vehicle_scenario_and_logs_both_directions(tmp_path, fmu3):
    port = _port()
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "40")
    hil = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "15",
               "--out", str(tmp_path / "hil.mcap"))
    _out, err = hil.communicate(timeout=90)
    assert hil.returncode == 0, err
    vehicle.send_signal(signal.SIGINT)
    vehicle.communicate(timeout=30)
    record = read_run(tmp_path / "hil.mcap")
    assert record.complete
    ticks = record.ticks
    assert ticks.size + record.result()["missed_cycles"] == 750
    hil_rms = math.sqrt(np.mean(ticks["x_e"] ** 2 + ticks["y_e"] ** 2))
    sim = run_cosim(with_overrides(load_scenario("vehicle"), duration=15.0, rate=50.0), tmp_path / "sim.mcap",
                    fmu_path=fmu3)
    s = read_run(sim.log_path).ticks
    sim_rms = math.sqrt(np.mean(s["x_e"] ** 2 + s["y_e"] ** 2))
    assert hil_rms <= FACTOR * sim_rms, f"HIL {hil_rms:.3f} m vs sim {sim_rms:.3f} m"
    assert ticks["thrust"].max() <= 2.0 and np.abs(ticks["delta"]).max() <= 0.5
    tx, rx = _frames(record, "/mavlink/tx"), _frames(record, "/mavlink/rx")
    tx_kinds = {m.get_type() for m in tx}
    rx_kinds = {m.get_type() for m in rx}
    assert {"HEARTBEAT", "COMMAND_LONG", "RC_CHANNELS_OVERRIDE"} <= tx_kinds
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "COMMAND_ACK"} <= rx_kinds
    overrides = [m for m in tx if m.get_type() == "RC_CHANNELS_OVERRIDE"]
    assert len(overrides) >= 750  # streamed every tick, never only on change
    assert all(m.get_srcSystem() == 255 for m in tx)
    arm = [m for m in tx if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert [m.param1 for m in arm] == [1.0, 0.0]  # armed at the start, disarmed at the end
    assert overrides[-1].chan1_raw == 0 and overrides[-1].chan3_raw == 0  # released at the end
    # nothing but our own HEARTBEAT (a GCS announcing itself) leaves before the vehicle's heartbeat
    first_vehicle_beat = min(ns for (ns, _), m in zip(record.messages["/mavlink/rx"], rx, strict=True)
                             if m.get_type() == "HEARTBEAT")
    early = [m.get_type() for (ns, _), m in zip(record.messages["/mavlink/tx"], tx, strict=True)
             if ns < first_vehicle_beat]
    assert early and set(early) == {"HEARTBEAT"}


def test_hil_tracks_the_paper_scenario_at_1_khz(tmp_path, fmu3):
    port = _port()
    # physics at 1250 Hz: like Rover, acv vehicle grants telemetry up to 0.8 x its loop rate, 1 kHz here
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--scenario", "paper_mavlink", "--rate", "1250",
                   "--duration", "40")
    hil = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--scenario",
               "paper_mavlink", "--rate", "1000", "--duration", "5", "--out", str(tmp_path / "paper.mcap"))
    _, err = hil.communicate(timeout=90)
    vehicle.send_signal(signal.SIGINT)
    vehicle.communicate(timeout=30)
    assert hil.returncode == 0, err
    record = read_run(tmp_path / "paper.mcap")
    ticks = record.ticks
    assert ticks.size + record.result()["missed_cycles"] == 5000  # every period ran or was dropped and counted
    hil_rms = math.sqrt(np.mean(ticks["x_e"] ** 2 + ticks["y_e"] ** 2))
    sim = run_cosim(with_overrides(load_scenario("paper_mavlink"), duration=5.0), tmp_path / "sim.mcap",
                    fmu_path=fmu3)
    s = read_run(sim.log_path).ticks
    sim_rms = math.sqrt(np.mean(s["x_e"] ** 2 + s["y_e"] ** 2))
    assert hil_rms <= FACTOR * sim_rms, f"HIL {hil_rms:.4f} m vs sim {sim_rms:.4f} m"
    late = ticks["t"] >= 4.0
    assert np.hypot(ticks["x_e"], ticks["y_e"])[late].max() < 0.01  # converged over the link too


def test_bridge_goes_neutral_when_the_vehicle_goes_away(tmp_path):
    port = _port()
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "8")
    hil = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "30",
               "--out", str(tmp_path / "lost.mcap"))
    _out, err = hil.communicate(timeout=90)
    vehicle.communicate(timeout=30)
    # telemetry lost (exit 4), and with the vehicle gone nobody can confirm the disarm: exit 10 says so
    assert hil.returncode == 10, err
    assert "no fresh telemetry" in err and "THE CRAFT MAY STILL BE ARMED" in err
    record = read_run(tmp_path / "lost.mcap")
    assert record.complete
    ticks = record.ticks
    fresh = np.flatnonzero(ticks["y"] != 0.0)  # stale ticks carry no state
    last_fresh = fresh[-1]
    after = ticks[last_fresh + 1:]
    assert after.size > 0
    assert np.all(after["thrust"] == 0.0) and np.all(after["delta"] == 0.0)
    tx = [(m.chan1_raw, m.chan3_raw) for m in _frames(record, "/mavlink/tx") if m.get_type() == "RC_CHANNELS_OVERRIDE"]
    assert tx[-3:] == [(0, 0)] * 3 and tx[-4] == (1500, 1500)  # neutral, then released
    assert any("no fresh, plausible telemetry" in m for m in log_messages(record))


def test_vehicle_override_times_out_when_the_bridge_goes_away(tmp_path):
    port = _port()
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "12", "--override-timeout", "1")
    hil = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "30",
               "--out", str(tmp_path / "killed.mcap"))
    wait_until_armed(hil)
    time.sleep(2)  # ~100 overrides at 50 Hz
    hil.kill()  # no neutral, no release, no disarm: the vehicle must fend for itself
    hil.communicate(timeout=30)
    out, err = vehicle.communicate(timeout=30)
    assert vehicle.returncode == 0, err
    counters = _vehicle_counters(out)
    assert counters["overrides"] > 50 and counters["override_timeouts"] >= 1


def test_dry_run_sends_nothing(tmp_path):
    port = _port()
    # the vehicle streams to the bridge unasked (as MAVProxy forwards to a udp output)
    hil = _acv("hil", "--connect", f"udpin:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "3",
               "--dry-run", "--out", str(tmp_path / "dry.mcap"))
    time.sleep(1.0)
    vehicle = _acv("vehicle", "--listen", f"udpout:127.0.0.1:{port}", "--duration", "8")
    _out, err = hil.communicate(timeout=60)
    assert hil.returncode == 0, err
    vout, _ = vehicle.communicate(timeout=30)
    assert _vehicle_counters(vout)["received"] == 0
    record = read_run(tmp_path / "dry.mcap")
    assert record.counts.get("/mavlink/tx", 0) == 0 and record.counts["/mavlink/rx"] > 0
    assert record.ticks.size + record.result()["missed_cycles"] == 150
    assert np.all(np.isfinite(record.ticks["thrust"]))
    assert np.any(record.ticks["thrust"] != 0.0)  # it did compute


@pytest.mark.parametrize(("autopilot", "method"), [("px4", "manual_control"), ("px4", "set_actuator"),
                                                  ("px4", "actuator_control_target"), ("ardupilot", "manual_control")])
def test_other_methods_drive_the_vehicle(tmp_path, autopilot, method):
    port = _port()
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--autopilot", autopilot, "--duration", "30")
    hil = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", autopilot, "--method", method,
               "--duration", "6", "--out", str(tmp_path / "px4.mcap"))
    _out, err = hil.communicate(timeout=60)
    vehicle.send_signal(signal.SIGINT)
    vehicle.communicate(timeout=30)
    assert hil.returncode == 0, err
    ticks = read_run(tmp_path / "px4.mcap").ticks
    moved = math.hypot(ticks["x"][-1] - ticks["x"][0], ticks["y"][-1] - ticks["y"][0])
    assert moved > 0.3  # the commands reached the plant


def test_ctrl_c_goes_neutral_releases_and_disarms(tmp_path):
    port = _port()
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "30")
    hil = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "30",
               "--out", str(tmp_path / "ctrl-c.mcap"))
    wait_until_armed(hil)
    time.sleep(1)
    hil.send_signal(signal.SIGINT)
    _, err = hil.communicate(timeout=30)
    vehicle.send_signal(signal.SIGINT)
    vehicle.communicate(timeout=30)
    assert hil.returncode == 130, err
    record = read_run(tmp_path / "ctrl-c.mcap")
    assert record.complete
    tx = _frames(record, "/mavlink/tx")
    tail = [m for m in tx if m.get_type() in ("RC_CHANNELS_OVERRIDE", "COMMAND_LONG")][-5:]
    assert (tail[0].chan1_raw, tail[0].chan3_raw) == (1500, 1500)  # neutral (streamed until confirmed)
    assert [(m.chan1_raw, m.chan3_raw) for m in tail[1:4]] == [(0, 0)] * 3  # released
    assert tail[4].get_type() == "COMMAND_LONG" and tail[4].param1 == 0.0  # disarmed, once: the ACK came


def test_signed_link_works_and_an_unsigned_bridge_is_refused(tmp_path):
    key = tmp_path / "key"
    key.write_text(os.urandom(32).hex())
    port = _port()
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "30", "--signing-key", str(key))
    hil = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "3",
               "--signing-key", str(key), "--out", str(tmp_path / "signed.mcap"))
    _, err = hil.communicate(timeout=60)
    assert hil.returncode == 0, err
    unsigned = _acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "3",
                    "--out", str(tmp_path / "unsigned.mcap"))
    _, err = unsigned.communicate(timeout=60)
    vehicle.send_signal(signal.SIGINT)
    vehicle.communicate(timeout=30)
    assert unsigned.returncode == 5 and "the vehicle does not answer commands" in err
    signed = read_run(tmp_path / "signed.mcap")
    assert signed.ticks.size + signed.result()["missed_cycles"] == 150


def test_a_bug_in_flight_still_ends_neutral_released_and_disarmed(tmp_path, monkeypatch):
    """A fault in the command path (as a bad channel once raised IndexError on every send, the
    shut-down's neutral included): the run ends 'failed' naming it, and the disarm still goes out."""
    from hil.bridge import actuator_messages
    from hil.bridge.bridge import BridgeConfig, HilBridge

    port = _port()
    vehicle = _acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "30")
    sends = {"n": 0}
    real_send = actuator_messages.ActuatorSender.send

    def failing_send(self, thrust, delta):
        sends["n"] += 1
        if sends["n"] > 100:
            raise IndexError("list index out of range (injected)")
        real_send(self, thrust, delta)

    def failing_neutral(self):
        raise IndexError("list index out of range (injected)")

    monkeypatch.setattr(actuator_messages.ActuatorSender, "send", failing_send)
    scenario = load_scenario("vehicle")
    bridge = HilBridge(scenario, BridgeConfig(url=f"udpout:127.0.0.1:{port}", autopilot="ardupilot", rate=50.0,
                                              duration=10.0), tmp_path / "bug.mcap", say=lambda _: None)
    original_prepare = bridge._prepare

    def prepare_then_break_neutral(sender):
        original_prepare(sender)
        monkeypatch.setattr(actuator_messages.ActuatorSender, "neutral", failing_neutral)

    bridge._prepare = prepare_then_break_neutral
    result = bridge.run()
    vehicle.send_signal(signal.SIGINT)
    vehicle.communicate(timeout=30)
    assert result.status == "failed" and result.exit_code == 1 and "IndexError" in result.message
    assert 100 <= result.ticks < 150  # it stopped at the fault, not at the end of the run
    record = read_run(tmp_path / "bug.mcap")
    assert record.complete
    tx, rx = _frames(record, "/mavlink/tx"), _frames(record, "/mavlink/rx")
    last = [m for m in tx if m.get_type() in ("RC_CHANNELS_OVERRIDE", "COMMAND_LONG")][-2:]
    assert (last[0].chan1_raw, last[0].chan3_raw) == (0, 0)  # released: the vehicle's own neutral takes over
    assert last[1].command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and last[1].param1 == 0.0
    acks = [m for m in rx if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert acks[-1].result == mavlink.MAV_RESULT_ACCEPTED  # the vehicle confirmed the disarm


def test_the_loop_watchdog_names_the_call_a_stuck_loop_is_in_and_a_loop_that_comes_round_stays_quiet():
    """hil.bridge.loop.arm_watchdog, as the bridge re-arms it at every heartbeat, in a process of
    its own: a call that keeps the loop 2 s is named on stderr; re-armed in time, nothing is written."""
    stuck = ("import time\nfrom hil.bridge.loop import arm_watchdog\n"
             "def stuck_in_a_call():\n    time.sleep(2.0)\nassert arm_watchdog(0.5)\nstuck_in_a_call()\n")
    r = subprocess.run([sys.executable, "-c", stuck], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and "Timeout (0:00:00.500000)!" in r.stderr and "stuck_in_a_call" in r.stderr, r.stderr
    rearmed = ("import time, faulthandler\nfrom hil.bridge.loop import arm_watchdog\n"
               "for _ in range(20):\n    assert arm_watchdog(0.5)\n    time.sleep(0.1)\n"
               "faulthandler.cancel_dump_traceback_later()\ntime.sleep(1.0)\n")
    r = subprocess.run([sys.executable, "-c", rearmed], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_a_late_loop_that_drops_cycles_never_drops_the_heartbeat():
    """Cycles a late loop drops (on_skip) are those a heartbeat was due on as often as any: our
    HEARTBEAT is due from a cycle on, so one goes out within a second of cycles whatever is
    dropped (a fixed `k % rate == 0` fell silent into the vehicle's failsafe on a loaded machine)."""
    from types import SimpleNamespace

    from hil.bridge.loop import BridgeLoop

    loop = BridgeLoop(SimpleNamespace(cfg=SimpleNamespace(rate=1000.0, duration=10.0)), sender=None)
    run = [k for k in range(10_000) if not 995 <= k % 1000 <= 1004 and k % 1000 >= 5]  # every 1000th dropped
    beats = [k for k in run if loop.beat_due(k)]
    assert beats[0] == 5 and len(beats) >= 9 and np.diff(beats).max() <= 1000 + 10, beats
    assert not [k for k in run if k % 1000 == 0]  # the old rule would have sent none
