"""A viewer never costs a run anything (log/live.py, log/replay.py): Foxglove clients that
subscribe to everything and then never read (tests/helpers/stuck_viewer.py) watch a 30 s wall-clock run
and a replay. The live run completes with its log whole and the clients counted in acv.result;
the replay ends within 30 s of the log's end, and at once on Ctrl-C."""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import acv, acv_run, free_port
from helpers.sitl_harness import HELPERS

from controller_runtime.log.reader import read_run

pytestmark = pytest.mark.slow  # real-time runs of tens of seconds

LIVE_S = 30.0  # s: the 4 KiB receive window backs the server up within a second; 30 s is many backlogs over


def _stuck(port: int, hold: float) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, str(HELPERS / "stuck_viewer.py"), str(port), str(hold)],
                            stdout=subprocess.PIPE, text=True)
    return proc


def _subscribed(viewer: subprocess.Popen) -> None:
    line = viewer.stdout.readline()
    assert line.startswith("subscribed") and int(line.split()[1]) >= 3, line


def test_a_viewer_that_never_reads_costs_a_live_run_nothing(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    log = tmp_path / "live.mcap"
    run = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", str(LIVE_S), "--foxglove", str(port),
              "--out", str(log))
    viewer = _stuck(port, LIVE_S + 120)
    try:
        _subscribed(viewer)
        out, err = run.communicate(timeout=LIVE_S + 60)
    finally:
        viewer.kill()
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, out + err
    record = read_run(log)
    assert record.complete
    result = record.result()
    assert result["live_clients"] == 1 and result["live_backlog"] == 4096
    assert record.ticks.size + result["missed_cycles"] == LIVE_S * 1000


@pytest.fixture(scope="module")
def long_log(tmp_path_factory):
    log = tmp_path_factory.mktemp("viewers") / "paper.mcap"
    run = acv_run("sim", "--scenario", "paper", "--duration", "60", "--out", str(log))
    assert run.returncode == 0, run.stderr
    return log


@contextlib.contextmanager
def _replay_with_stuck_viewers(log: Path, speed: float, viewers: int = 2):
    """`acv replay --foxglove` of `log` with `viewers` clients subscribed that never read; yields the replay."""
    port = free_port(socket.SOCK_STREAM)
    replay = acv("replay", str(log), "--foxglove", "--port", str(port), "--speed", str(speed))
    stuck = [_stuck(port, 300) for _ in range(viewers)]
    try:
        for viewer in stuck:
            _subscribed(viewer)
        yield replay
    finally:
        for viewer in stuck:
            viewer.kill()
        if replay.poll() is None:
            replay.kill()


def test_a_replay_to_viewers_that_never_read_ends_soon_after_the_log(long_log):
    speed = 20.0
    with _replay_with_stuck_viewers(long_log, speed) as replay:
        started = time.monotonic()
        out, err = replay.communicate(timeout=180)
        took = time.monotonic() - started
    assert replay.returncode == 0, out + err
    assert took <= 60.0 / speed + 30.0, f"replay ended {took - 60 / speed:.1f} s after the log's end"
    assert "messages sent to 2 client(s)" in out


def test_ctrl_c_ends_a_replay_at_once_whatever_its_viewers_do(long_log):
    with _replay_with_stuck_viewers(long_log, 1.0) as replay:
        time.sleep(3.0)
        replay.send_signal(signal.SIGINT)
        sent = time.monotonic()
        out, err = replay.communicate(timeout=60)
        took = time.monotonic() - sent
    assert replay.returncode == 130 and "Traceback" not in err, out + err
    assert took < 5.0, f"Ctrl-C took {took:.1f} s to end the replay"
