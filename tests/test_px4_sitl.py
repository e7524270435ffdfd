"""Against the real PX4 (../shared/px4-sitl or ACV_PX4: PX4 main with its SIH Ackermann rover):
`acv hil --autopilot px4` reaches MANUAL, arms, drives the rover for 20 s; a mode PX4 refuses
(acknowledged ACCEPTED first, then refused) is reported as refused; a disarm in the middle of a
run ends it with its own status. Skipped, with the reason, where PX4 or a network namespace is
missing; CI has both."""

from __future__ import annotations

import contextlib
import json
import math
import signal
import time

import pytest
from sitl_harness import Netns, netns_problem, px4_dir, px4_rootfs

from controller_runtime.log.reader import read_run
from hil.mavlink import decode_frame

PX4 = px4_dir()
REASON = ("no PX4 SITL (set ACV_PX4 or provide ../shared/px4-sitl)" if PX4 is None else netns_problem())
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or "")
LINK = "udpin:127.0.0.1:14550"  # PX4's ground-station link sends here


@pytest.fixture(scope="module")
def px4(tmp_path_factory):
    work = tmp_path_factory.mktemp("px4")
    env = px4_rootfs(work)
    with Netns() as ns:
        console = open(work / "px4.txt", "wb")  # noqa: SIM115 - closed at teardown
        proc = ns.popen("px4", "-d", cwd=work, env=env, stdout=console)
        # PX4's imbalanced-propeller detector reads the SIH rover's motion as a bad propeller and
        # then refuses every arming until a reboot (what `acv hil` warns of): off, as on a real craft
        ns.acv_params = ns.python("px4_gcs.py", "udpin:127.0.0.1:14540", "param", "FD_IMB_PROP_THR", "0")
        yield ns, work
        proc.send_signal(signal.SIGINT)  # PX4 stops on SIGINT, then SIGTERM
        with contextlib.suppress(Exception):  # the namespace's teardown kills what is left
            proc.wait(timeout=10)
        console.close()


def test_integer_parameters_are_read_and_set_as_px4_encodes_them(px4):
    ns, _ = px4
    assert ns.acv_params.returncode == 0, ns.acv_params.stderr
    # PX4's default threshold (an int32 sent bytewise: 30, not the float 4.2e-44 its bits make)
    assert json.loads(ns.acv_params.stdout.splitlines()[-1]) == {"before": 30.0, "after": 0.0}


def test_acv_hil_drives_px4_in_manual(px4):
    ns, work = px4
    log = work / "drive.mcap"
    hil = ns.acv("hil", "--connect", LINK, "--autopilot", "px4", "--scenario", "vehicle", "--duration", "20",
                 "--out", str(log))
    out, _ = hil.communicate(timeout=120)
    assert hil.returncode == 0, out
    assert "mode: MANUAL" in out and "armed" in out
    record = read_run(log)
    ticks, result = record.ticks, record.result()
    assert ticks.size + result["missed_cycles"] == 1000
    assert result["stale_ticks"] <= 0.05 * ticks.size
    assert math.hypot(ticks["x"][-1] - ticks["x"][0], ticks["y"][-1] - ticks["y"][0]) > 1.0  # it drove
    ids = {decode_frame(data)[0] for _, data in record.messages["/mavlink/rx"]}
    assert ids & {8, 380, 410, 411, 436}  # ids this pymavlink does not know: logged, skipped, no crash


def test_a_mode_px4_refuses_after_accepting_is_reported(px4):
    ns, _ = px4
    run = ns.python("px4_gcs.py", LINK, "mode", "9", "0")  # no such main mode
    assert "refused: the vehicle refused to enter main 9 sub 0 mode" in run.stdout, run.stdout + run.stderr
    assert "TEMPORARILY_REJECTED" in run.stdout


def test_a_disarm_in_the_middle_of_a_run_ends_it(px4):
    ns, work = px4
    log = work / "disarmed.mcap"
    hil = ns.acv("hil", "--connect", LINK, "--autopilot", "px4", "--duration", "60", "--out", str(log))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 100_000):
        time.sleep(0.5)
    assert ns.python("px4_gcs.py", "udpin:127.0.0.1:14540", "disarm").returncode == 0  # the onboard link
    out, _ = hil.communicate(timeout=60)
    assert hil.returncode == 8, out
    assert "the vehicle disarmed during the run" in out
