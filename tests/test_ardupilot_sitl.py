"""Against the real autopilot: ArduPilot Rover 4.7 SITL (../shared/ardupilot-sitl or
ACV_ARDUPILOT), flying the plant FMU through `acv sitl-physics` and `acv hil` (the README's
three-terminal recipe), and through `acv sitl` in one command. Skipped, with the reason, where
the binary or a network namespace is missing; CI has both."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import acv, acv_run, follow_until_armed, log_messages, mavlink_frames
from helpers.sitl_harness import HELPERS, ROOT, Netns, ardupilot_binary, netns_problem

from controller_runtime.log import sitl_plant
from controller_runtime.log.reader import as_table, read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario, with_overrides
from hil.ardupilot.sitl import HOVERCRAFT_PARM, read_parm_file

ARDUPILOT = ardupilot_binary()
REASON = ("no ArduPilot SITL binary (set ACV_ARDUPILOT or provide ../shared/ardupilot-sitl/ardurover)"
          if ARDUPILOT is None else netns_problem())
pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.skipif(REASON is not None, reason=REASON or "")]
PARM = HOVERCRAFT_PARM
DURATION = 20.0
RATE = 50.0
FACTOR = 2.0


@pytest.fixture(scope="module")
def sim_rms(fmu3) -> float:
    """acv sim on the same scenario, rate and duration."""
    ticks = read_run(run_cosim(with_overrides(load_scenario("vehicle"), duration=DURATION, rate=RATE),
                               ROOT / "logs" / "sitl-reference.mcap", fmu_path=fmu3).log_path).ticks
    return math.sqrt(np.mean(ticks["x_e"] ** 2 + ticks["y_e"] ** 2))


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    """The three-terminal recipe in one namespace: acv sitl-physics, then ardurover (booted at
    speedup 10 until ready, then at 1); yields (netns, workdir)."""
    work = tmp_path_factory.mktemp("ardupilot")
    with Netns() as ns:
        physics = ns.acv("sitl-physics", "--listen", "127.0.0.1:9002", "--duration", "600", "--out",
                         str(work / "physics.mcap"))
        console = open(work / "sitl.txt", "wb")  # noqa: SIM115 - closed at teardown
        ns.popen(str(ARDUPILOT), "--model", "JSON:127.0.0.1", "--speedup", "10", "-I0", "--defaults",
                 f"{ARDUPILOT.parent / 'rover.parm'},{PARM}", cwd=work, stdout=console)
        time.sleep(1.0)
        boot = ns.python("sitl_gcs.py", "ready", "--speedup", "1")
        assert boot.returncode == 0 and "ready" in boot.stdout, boot.stdout + boot.stderr
        yield ns, work, physics
        console.close()


def test_hovercraft_parm_names_are_all_known_to_this_ardupilot(sitl):
    ns, _, _ = sitl
    wanted = read_parm_file(PARM)
    got = json.loads(ns.python("sitl_gcs.py", "params", *wanted).stdout)
    unknown = sorted(name for name, value in got.items() if value is None)
    assert not unknown, f"ArduPilot does not know {unknown}"
    assert {name: got[name] for name in wanted} == pytest.approx(wanted)


def test_rovers_stick_disarm_stops_a_craft_held_at_full_left_unless_hovercraft_parm_turns_it_off(sitl):
    """ARMING_RUDDER 2 (Rover's default): 3 s of steering at full left with the motor idle disarm the
    vehicle, which is what a controller coasting into a turn with the rudder at its stop commands
    (an NMPC flight was disarmed so at 58 s); hovercraft.parm's 0 keeps it armed, and acv hil
    refuses 2 (tests/test_rudder_disarm.py)."""
    ns, _, _ = sitl
    held = ns.python("sitl_gcs.py", "rudder", "2")
    assert held.stdout.split()[-1:] == ["disarmed"], held.stdout + held.stderr
    off = ns.python("sitl_gcs.py", "rudder", "0")
    assert off.stdout.split()[-1:] == ["armed"], off.stdout + off.stderr
    assert json.loads(ns.python("sitl_gcs.py", "params", "ARMING_RUDDER").stdout) == {"ARMING_RUDDER": 0}


def _timing(record) -> str:
    """The loop's timing, for a failure's message: where the missed cycles went."""
    result, t = record.result(), record.ticks["t"]
    gaps = np.diff(t)
    worst = np.argsort(gaps)[-5:][::-1]
    keys = ("cycles", "missed_cycles", "skips", "cycle_overruns", "lateness_max_us", "compute_max_us")
    return (f"{ {k: result.get(k) for k in keys} }; longest gaps between ticks (at t, s): "
            f"{[(round(float(t[i]), 2), round(float(gaps[i]), 3)) for i in worst]}")


def _speeds(record) -> tuple[float, float, float]:
    """Medians over the second half: the speed the EKF reported, the same after vehicle_sitl's
    velocity trim (the flight's own controller's, run again on the logged states), and the
    plant's true speed."""
    trim = with_overrides(load_scenario("vehicle_sitl"), rate=RATE).build_controller().trim
    ticks = record.ticks
    trimmed = np.array([math.hypot(*trim.correct([float(row[k]) for k in ("x", "y", "theta", "u", "v", "r")])[3:5])
                        for row in ticks])
    half = ticks["t"] >= DURATION / 2
    start, end = record.tick_log_ns[half][0], record.tick_log_ns[-1]  # the same wall-clock span
    plant = sitl_plant.table((ns, data) for ns, data in record.messages[sitl_plant.TOPIC] if start <= ns <= end)
    true = np.hypot(plant[:, 5], plant[:, 6])  # u, v
    return (float(np.median(np.hypot(ticks["u"], ticks["v"])[half])), float(np.median(trimmed[half])),
            float(np.median(true)))


def _check_flight(log, sim_rms: float, output: str = "") -> None:
    """`output`: the command's stderr, shown with a timing failure (the bridge's watchdog writes there)."""
    record = read_run(log)
    assert record.complete
    ticks, result = record.ticks, record.result()
    assert ticks.size + result["missed_cycles"] == DURATION * RATE
    timing = _timing(record) + (f"; output: {output[-4000:]}" if output else "")
    assert result["missed_cycles"] <= 0.05 * DURATION * RATE, timing
    assert result["stale_ticks"] <= 0.05 * ticks.size
    rms = result["rms_position_error_m"]
    assert rms <= FACTOR * sim_rms, f"SITL {rms:.3f} m vs acv sim {sim_rms:.3f} m"
    assert ticks["thrust"].max() <= 2.0 and np.abs(ticks["delta"]).max() <= 0.5
    tx = mavlink_frames(record, "/mavlink/tx")
    overrides = [m for m in tx if m.get_type() == "RC_CHANNELS_OVERRIDE"]
    assert len(overrides) >= 0.95 * DURATION * RATE, timing
    assert (overrides[-1].chan1_raw, overrides[-1].chan3_raw) == (0, 0)  # released at the end
    verify = acv_run("replay", str(log), "--verify")
    assert verify.returncode == 0 and f"verify: {ticks.size} ticks reproduced bit for bit" in verify.stdout


def test_acv_hil_flies_real_ardupilot_through_acv_sitl_physics(sitl, sim_rms):
    ns, work, _ = sitl
    log = work / "hil.mcap"
    hil = ns.acv("hil", "--connect", "tcp:127.0.0.1:5760", "--autopilot", "ardupilot", "--scenario", "vehicle",
                 "--rate", str(RATE), "--duration", str(DURATION), "--out", str(log))
    out, _ = hil.communicate(timeout=DURATION + 90)
    assert hil.returncode == 0, out
    assert "telemetry: LOCAL_POSITION_NED and ATTITUDE at" in out and "armed" in out
    _check_flight(log, sim_rms, out)
    console = (work / "sitl.txt").read_text(errors="replace")
    assert "JSON received:" in console
    assert not re.search(r"Failed to parse|Did not receive|Did not contain", console), console[-2000:]
    record = read_run(log)
    assert any(m.startswith("vehicle: ") for m in log_messages(record))  # STATUSTEXT reach /acv/log


def _fly_until_armed(ns, log, connect: str = "tcp:127.0.0.1:5760"):
    hil = ns.acv("hil", "--connect", connect, "--autopilot", "ardupilot", "--duration", "60", "--out", str(log))
    for line in hil.stdout:
        if line.strip() == "armed":
            return hil
    raise AssertionError("acv hil never armed ArduPilot")


def test_sigterm_to_acv_hil_leaves_ardupilot_disarmed(sitl):
    ns, work, _ = sitl
    hil = _fly_until_armed(ns, work / "term.mcap")
    time.sleep(2.0)
    assert ns.python("sitl_gcs.py", "armed").stdout.strip() == "armed"  # a second GCS on SERIAL1 sees it flying
    hil.send_signal(signal.SIGTERM)
    out, _ = hil.communicate(timeout=60)
    assert hil.returncode == 143 and "Traceback" not in out, out
    assert "disarm confirmed (HEARTBEAT)" in out
    assert ns.python("sitl_gcs.py", "armed").stdout.strip() == "disarmed"
    assert read_run(work / "term.mcap").complete


def test_a_lost_disarm_is_sent_again_to_ardupilot(sitl):
    ns, work, _ = sitl
    relay = ns.popen(sys.executable, str(HELPERS / "mavlink_proxy.py"), "tcp", "5770", "5760", text=True,
                     stderr=subprocess.DEVNULL)
    assert relay.stdout.readline().strip() == "ready"
    hil = _fly_until_armed(ns, work / "lost.mcap", "tcp:127.0.0.1:5770")
    hil.send_signal(signal.SIGINT)
    out, _ = hil.communicate(timeout=60)
    relay.wait(timeout=20)  # it ends when acv hil closes its side
    assert hil.returncode == 130, out
    assert "dropped 1" in relay.stdout.read()
    assert "disarm confirmed (HEARTBEAT)" in out and "DISARM sent" in out
    assert ns.python("sitl_gcs.py", "armed").stdout.strip() == "disarmed"


def test_a_killed_bridge_leaves_ardupilot_disarmed_by_its_own_failsafe(sitl):
    """`kill -9` of acv hil mid-flight: nothing of ours can stop the craft, ArduPilot's GCS failsafe
    must (hil/mavlink/failsafe.py, set by hovercraft.parm). A second ground station on SERIAL1 watches
    the HEARTBEAT and the fan's output from before the kill. (Before the test that kills SITL.)"""
    ns, work, _ = sitl
    settings = json.loads(ns.python("sitl_gcs.py", "params", "FS_GCS_TIMEOUT", "FS_TIMEOUT").stdout.splitlines()[-1])
    bound = settings["FS_GCS_TIMEOUT"] + settings["FS_TIMEOUT"] + 1.0
    hil = _fly_until_armed(ns, work / "killed-bridge.mcap")
    watcher = ns.popen(sys.executable, str(HELPERS / "sitl_gcs.py"), "watch", str(bound + 6), text=True)
    assert watcher.stdout.readline().strip() == "watching"
    time.sleep(2.0)  # flying, with thrust
    killed = time.time()
    hil.kill()
    hil.communicate(timeout=30)
    samples = [json.loads(line) for line in watcher.communicate(timeout=bound + 30)[0].splitlines()]
    before = [s for s in samples if s["t"] < killed]
    assert before and before[-1]["armed"], samples[:5]
    stopped = next((s["t"] - killed for s in samples if s["t"] > killed and not s["armed"] and s["servo3"] is not None
                    and s["servo3"] <= 1500), None)
    assert stopped is not None, f"ArduPilot never disarmed with the fan at neutral after the kill: {samples[-5:]}"
    assert stopped <= bound, f"disarmed {stopped:.1f} s after the kill, beyond its failsafe's {bound - 1:g} s + 1 s"
    assert all(not s["armed"] for s in samples if s["t"] > killed + stopped)

def test_a_killed_sitl_ends_the_run_neutral_with_telemetry_lost(sitl):
    ns, work, _ = sitl
    log = work / "killed.mcap"
    hil = ns.acv("hil", "--connect", "tcp:127.0.0.1:5760", "--autopilot", "ardupilot", "--duration", "120",
                 "--out", str(log))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 200_000):
        time.sleep(0.5)  # flying: the log grows with the MAVLink traffic
    sitl_proc = ns.procs[1]
    sitl_proc.send_signal(signal.SIGKILL)
    out, _ = hil.communicate(timeout=60)
    assert hil.returncode == 10, out  # telemetry lost, and no autopilot left to confirm the disarm: said so
    assert "Traceback" not in out
    assert "no fresh telemetry" in out and "THE CRAFT MAY STILL BE ARMED" in out
    record = read_run(log)
    assert record.complete
    ticks = record.ticks
    stale = ticks["lateness_us"] == -1
    assert stale[-10:].all() and np.all(ticks["thrust"][-10:] == 0.0)  # neutral once telemetry stopped


def test_acv_sitl_flies_in_one_command(tmp_path, sim_rms):
    log = tmp_path / "sitl.mcap"
    result = acv_run("sitl", "--ardupilot", str(ARDUPILOT), "--duration", str(DURATION), "--rate", str(RATE),
                     "--out", str(log), timeout=DURATION + 150)
    assert result.returncode == 0, result.stdout + result.stderr
    for stage in ("booting at speedup 10", "vehicle ready", "speedup 1 for the run", "armed"):
        assert stage in result.stdout
    _check_flight(log, sim_rms, result.stderr)
    assert "Timeout (" not in result.stderr, result.stderr  # the bridge's watchdog never fired
    record = read_run(log)
    late = record.ticks[record.ticks["t"] >= DURATION / 2]  # vehicle_sitl: the state predicted over the delays
    at_stop = np.mean(np.abs(late["delta"]) >= 0.5 - 1e-9)
    # The limit cycle this guards against holds the rudder at a stop 76 % of the time; a sound flight 0.3 % on
    # an idle machine and 11 % beside the rest of the suite on two CPUs (the link's delays grow with the load)
    assert at_stop < 0.3, f"the rudder sits at a stop {at_stop:.0%} of the time: the yaw-rate loop limit-cycles"
    reported, trimmed, true = _speeds(record)
    # The velocity trim on the real EKF: it reads the speed about 9 % low; what the controller acted on is the plant's
    assert reported < 0.96 * true and abs(trimmed - true) < 0.03 * true, (reported, trimmed, true)
    replay = acv_run("replay", str(log))
    assert replay.returncode == 0, replay.stderr
    found = {k: int(v) for k, v in re.findall(r"(position|yaw rate|rudder) (\d+) ms", replay.stdout)}
    # what vehicle_sitl assumes (135, 50, 45 ms), measured again by acv replay on this flight
    assert 60 <= found["position"] <= 250 and 20 <= found["yaw rate"] <= 100 and 20 <= found["rudder"] <= 90, found
    assert {"/acv/tick", "/sitl/servo", "/sitl/plant", "/mavlink/rx", "/mavlink/tx", "/acv/log"} <= set(record.counts)
    assert (tmp_path / "sitl.sitl.txt").read_text().count("Starting sketch 'Rover'") == 1
    counters = record.result()  # the physics's counters, as the one flight routine reports them for both autopilots
    assert counters["physics_frames"] > 20 * 400 * 0.9 and counters["physics_refused"] == "", counters
    left = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split()
    assert not left, "acv sitl left processes behind"


def _descendant(pid: int, name: str) -> int | None:
    """The process called `name` among pid's descendants (its children's children...), if any."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            comm = stat.read_text().split("(", 1)[1].rsplit(")", 1)[0]
        except (OSError, IndexError):
            continue
        parents[int(stat.parent.name)] = (int(fields[1]), comm)
    for child, (parent, comm) in parents.items():
        p = parent
        while p > 1 and p != pid:
            p = parents.get(p, (0, ""))[0]
        if p == pid and comm == name:
            return child
    return None


def test_a_lost_physics_ends_the_ardupilot_run_and_stops_sitl(tmp_path):
    """The physics watch of the one flight routine, on ArduPilot: its physics killed mid-flight,
    SITL is killed at once, the run ends on lost telemetry, neutral, its log complete."""
    log = tmp_path / "lost.mcap"
    proc = acv("sitl", "--ardupilot", str(ARDUPILOT), "--duration", "60", "--out", str(log))
    lines, reader = follow_until_armed(proc)
    time.sleep(3)  # flying
    physics = _descendant(proc.pid, "acv-ap-physics")
    assert physics is not None, "".join(lines)
    os.kill(physics, signal.SIGKILL)
    err = proc.stderr.read()
    proc.wait(timeout=120)
    reader.join(timeout=5)
    out = "".join(lines)
    assert proc.returncode == 10, out + err  # telemetry lost; SITL, killed, cannot confirm the disarm
    assert "Traceback" not in out + err and "no fresh telemetry" in out + err
    assert "the physics process ended unasked (exit code -9): SITL killed at once" in out, out
    record = read_run(log)
    assert record.complete
    ticks = record.ticks
    assert np.all(ticks["thrust"][-10:] == 0.0) and np.all(ticks["lateness_us"][-10:] == -1)  # neutral
    left = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split()
    assert not left, "acv sitl left processes behind"


@pytest.mark.parametrize(("link", "loss"), [("delay 80ms 20ms loss 5%", 0.05)], ids=["80ms-5pct"])
def test_acv_sitl_flies_through_an_emulated_degraded_link(tmp_path, link, loss):
    """`acv sitl --emulate-link` (hil/sitl/link_emulator.py): 30 s on the circle through netem's words,
    the delay added to what the controller predicts over; the emulator's own counts in the result
    match what was asked, and the bridge still tracks."""
    log, duration = tmp_path / "link.mcap", 30
    result = acv_run("sitl", "--ardupilot", str(ARDUPILOT), "--duration", str(duration), "--emulate-link", link,
                     "--out", str(log), timeout=duration + 150)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"through an emulated link: {link}" in result.stdout
    record = read_run(log)
    run, res = as_table(record.metadata.get("acv.run")), record.result()
    assert run["emulate_link"] == link
    for way in ("up", "down"):  # binomial: within 4 standard deviations of the loss asked for
        n, lost = res[f"link_{way}_frames"], res[f"link_{way}_dropped"]
        assert n > 1000 and abs(lost - n * loss) < 4 * math.sqrt(n * loss * (1 - loss)) + 1, (way, n, lost)
    assert 30 <= res["link_down_delay_mean_ms"] <= 130
    late = record.ticks[(record.ticks["t"] >= duration / 2) & (record.ticks["lateness_us"] >= 0)]
    rms = math.sqrt(float(np.mean((late["x"] - late["x_d"]) ** 2 + (late["y"] - late["y_d"]) ** 2)))
    print(f"{link}: RMS {rms:.3f} m over the second half, stale ticks {res['stale_ticks']}")
    assert rms <= 0.25, f"{link}: RMS {rms:.3f} m over the second half"
    assert res["stale_ticks"] <= 0.2 * record.ticks.size


@pytest.mark.parametrize(("signum", "group"), [(signal.SIGTERM, False), (signal.SIGHUP, True),
                                             (signal.SIGKILL, False)], ids=["sigterm", "sighup-group", "sigkill"])
def test_a_signal_to_acv_sitl_stops_everything_it_started(tmp_path, signum, group):
    """The whole command: SIGTERM to the outer process alone (`kill PID`: it must reach the child in
    the network namespace), SIGHUP to the process group as a closed SSH session sends it (the
    outer process, its netns child, the physics process, ardurover and the log writer at once), and
    SIGKILL to the outer process, which cannot pass anything on: its death reaches the child
    (hil.sitl.parent_death), which stops in order. Nothing is left running, in /dev/shm or in /tmp."""
    log = tmp_path / "stopped.mcap"
    rings = set(Path("/dev/shm").glob("acv_ring_*"))
    temp = tmp_path / "tmp"  # its own TMPDIR: another test's run beside it cannot decide this one
    temp.mkdir()
    proc = acv("sitl", "--ardupilot", str(ARDUPILOT), "--duration", "60", "--out", str(log), start_new_session=True,
               env={**os.environ, "TMPDIR": str(temp)})
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if line.strip() == "armed":
            break
    assert seen and seen[-1].strip() == "armed", "".join(seen)
    time.sleep(3.0)
    if group:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    out, err = proc.communicate(timeout=90)  # the child shares the pipes: they close when it is done too
    assert proc.returncode == (-9 if signum == signal.SIGKILL else 128 + signum), "".join(seen) + out + err
    assert "Traceback" not in out + err
    assert "disarm confirmed (HEARTBEAT)" in out
    record = read_run(log)
    assert record.complete and record.result()["status"] == ("hung_up" if group else "terminated")
    assert not list(temp.iterdir()), f"acv sitl left {[p.name for p in temp.iterdir()]} in its TMPDIR"
    assert record.counts.get("/sitl/plant", 0) > 100
    left = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split()
    assert not left, "acv sitl left processes behind"
    orphans = [r.name for r in set(Path("/dev/shm").glob("acv_ring_*")) - rings
               if not Path(f"/proc/{r.name.split('_')[2]}").exists()]  # its process is gone, the ring stayed
    assert not orphans, f"shared-memory rings were left in /dev/shm: {orphans}"
