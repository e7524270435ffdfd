"""`acv hil` over a 57600-baud serial link to real ArduPilot Rover SITL (SERIAL1 on one end of a
pseudo-terminal pair, the bridge on the other, tests/helpers/pty_relay.py the wire between them at 5760
B/s each way): the bridge says what it asks for and switches off the rest, the log's /mavlink/rx
and /mavlink/tx stay within the wire's 5760 B/s in every second of the flight, and the circle is
flown. The rate planning itself (hil/mavlink/link_budget.py) is checked against the frame sizes of a
MAVLink reader we did not write (pymavlink's own encoder)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import acv, acv_run
from helpers.pty_relay import PtyRelay
from helpers.sitl_harness import ROOT, Netns, ardupilot_binary, netns_problem

from controller_runtime.log.mavlink_frames import decode as decode_frame
from controller_runtime.log.reader import read_run
from hil.mavlink.dialect import mavlink
from hil.mavlink.link_budget import frame_bytes, plan_link

pytestmark = pytest.mark.slow  # real-time runs of tens of seconds

ARDUPILOT = ardupilot_binary()
PARM = ROOT / "hil" / "ardupilot" / "hovercraft.parm"
BAUD = 57600
DURATION = 15


def test_the_plan_fits_the_wire_and_counts_frames_as_pymavlink_encodes_them():
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    msg = mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    assert len(msg.pack(mav)) <= frame_bytes("ATTITUDE")  # MAVLink 2 trims trailing zeros: at most
    full = mavlink.MAVLink_attitude_message(1, 1, 1, 1, 1, 1, 1)
    assert len(full.pack(mav)) == frame_bytes("ATTITUDE")
    for baud in (9600, 19200, 57600, 115200):
        plan = plan_link(baud, 50.0, "rc_override")
        assert plan.rx_bytes_s <= 0.8 * baud / 10 and plan.tx_bytes_s <= 0.8 * baud / 10
        assert plan.rate_hz == 50.0 or plan_link(baud, plan.rate_hz + 1, "rc_override").rate_hz == plan.rate_hz
    assert plan_link(57600, 50.0, "rc_override").rate_hz == 50.0
    assert plan_link(19200, 50.0, "rc_override").rate_hz < 50.0
    with pytest.raises(ValueError, match="1200 baud cannot carry"):
        plan_link(1200, 50.0, "rc_override")


def test_acv_vehicle_and_acv_hil_over_a_19200_baud_wire_lower_the_rate_to_fit(tmp_path):
    """At 19200 baud (1920 B/s) 50 Hz does not fit: the bridge says so, flies at the rate that
    does, and every second of the flight stays within the wire."""
    wire = PtyRelay(19200)
    log = tmp_path / "slow.mcap"
    vehicle = acv("vehicle", "--listen", f"{wire.paths[0]},19200", "--duration", "90")
    try:
        time.sleep(1.5)
        hil = acv_run("hil", "--connect", wire.paths[1], "--baud", "19200", "--autopilot", "ardupilot",
                      "--duration", "12", "--out", str(log), timeout=120)
    finally:
        vehicle.terminate()
        vehicle.communicate(timeout=20)
        wire.close()
    plan = plan_link(19200, 50.0, "rc_override")
    assert hil.returncode == 0, hil.stdout + hil.stderr
    assert f"at {plan.rate_hz:g} Hz (asked 50 Hz: it does not fit)" in hil.stdout
    record = read_run(log)
    assert record.scenario()["rate"] == plan.rate_hz
    first, last = record.tick_log_ns[0], record.tick_log_ns[-1]
    for topic in ("/mavlink/rx", "/mavlink/tx"):
        got = [(ns, len(decode_frame(data)[1])) for ns, data in record.messages.get(topic, []) if first <= ns <= last]
        assert _per_second(got).max() <= 1920, topic
    assert record.result()["stale_ticks"] <= 0.05 * record.ticks.size


def _per_second(frames: list[tuple[int, int]]) -> np.ndarray:
    """Bytes in each whole second of log time."""
    t = np.array([ns for ns, _ in frames], dtype=np.int64)
    size = np.array([n for _, n in frames])
    second = (t - t[0]) // 1_000_000_000
    return np.bincount(second, weights=size)[:-1]  # the last second is partial


REASON = ("no ArduPilot SITL (set ACV_ARDUPILOT or provide ../shared/ardupilot-sitl)"
          if ARDUPILOT is None else netns_problem())


@pytest.mark.sitl
@pytest.mark.skipif(REASON is not None, reason=REASON or "")
def test_acv_hil_flies_real_ardupilot_over_a_57600_baud_serial_link(tmp_path):
    wire = PtyRelay(BAUD)
    serial_parm = tmp_path / "serial1.parm"
    serial_parm.write_text("SERIAL1_PROTOCOL 2\nSERIAL1_BAUD 57\n")
    log = tmp_path / "hil.mcap"
    try:
        with Netns() as ns:
            ns.acv("sitl-physics", "--listen", "127.0.0.1:9002", "--duration", "600", "--out",
                   str(tmp_path / "physics.mcap"))
            console = open(tmp_path / "sitl.txt", "wb")  # noqa: SIM115 - closed below
            ns.popen(str(ARDUPILOT), "--model", "JSON:127.0.0.1", "--speedup", "10", "-I0", "--serial1",
                     f"uart:{wire.paths[0]}:{BAUD}", "--defaults",
                     f"{ARDUPILOT.parent / 'rover.parm'},{PARM},{serial_parm}", cwd=tmp_path, stdout=console)
            time.sleep(1.0)
            boot = ns.python("sitl_gcs.py", "ready", "--speedup", "1")  # holds SERIAL0 so that SITL boots
            assert boot.returncode == 0 and "ready" in boot.stdout, boot.stdout + boot.stderr
            hil = ns.acv("hil", "--connect", wire.paths[1], "--baud", str(BAUD), "--autopilot", "ardupilot",
                         "--scenario", "vehicle", "--duration", str(DURATION), "--out", str(log))
            out, _ = hil.communicate(timeout=DURATION + 150)
            console.close()
    finally:
        wire.close()
    assert hil.returncode == 0, out
    assert f"link: {BAUD} baud, 5760 B/s each way; LOCAL_POSITION_NED and ATTITUDE at 50 Hz" in out, out
    assert "link: switched off on this link:" in out and "armed" in out
    print("\n".join(line for line in out.splitlines() if line.startswith("link:")))
    record = read_run(log)
    first, last = record.tick_log_ns[0], record.tick_log_ns[-1]  # the flight (before it, the vehicle's
    frames = {"/mavlink/rx": [], "/mavlink/tx": []}  # default streams fill the wire until switched off)
    for topic, got in frames.items():
        got += [(ns, len(decode_frame(data)[1])) for ns, data in record.messages.get(topic, []) if first <= ns <= last]
    for topic, got in frames.items():
        rates = _per_second(got)
        print(f"{topic}: {rates.mean():.0f} B/s on average, {rates.max():.0f} at most over {len(rates)} s")
        assert len(rates) >= DURATION - 2 and rates.max() <= BAUD / 10, f"{topic}: {rates.max():.0f} B/s at most"
    result = record.result()
    assert result["stale_ticks"] <= 0.05 * record.ticks.size
    assert result["rms_position_error_m"] <= 0.5  # the circle flown from 0.3 m off, over 20 s
