"""A bug in the loop ends the run instead of hanging it: the exception named with where it was
raised, status "failed" (exit 1), the log finished and its writer gone. Made here by a controller
that raises mid-run (the Python loop: ACV_NATIVE=0), in the process and through `acv sim`."""

from __future__ import annotations

import multiprocessing
import threading

from controller_runtime.control.sliding_mode import SlidingModeController
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario


def test_an_exception_in_the_control_tick_ends_the_run_with_the_log_finished(tmp_path, monkeypatch):
    monkeypatch.setenv("ACV_NATIVE", "0")
    real = SlidingModeController.step

    def step(self, t, state, ref):
        if t >= 0.5:
            raise RuntimeError("a bug in the controller")
        return real(self, t, state, ref)

    monkeypatch.setattr(SlidingModeController, "step", step)
    before = set(threading.enumerate())
    result = run_cosim(load_scenario("paper", overrides={"duration": 2.0}), tmp_path / "bug.mcap")
    assert result.status == "failed" and result.exit_code == 1
    assert "RuntimeError: a bug in the controller (at test_failures_end_the_run.py:" in result.message
    record = read_run(tmp_path / "bug.mcap")
    assert record.complete and record.result()["status"] == "failed"
    assert 0 < record.ticks.size < 2.0 * load_scenario("paper").rate
    assert not multiprocessing.active_children(), "the log's writer process was left running"
    left = [t for t in set(threading.enumerate()) - before if t.is_alive() and not t.daemon]
    assert not left, f"the run left threads that keep the process from exiting: {left}"


def test_acv_sim_names_the_bug_and_exits_1(tmp_path):
    """Through the command: a controller class made to raise by a sitecustomize on the path."""
    import os
    import subprocess
    import sys

    from helpers.sitl_harness import ROOT

    (tmp_path / "sitecustomize.py").write_text(
        "from controller_runtime.control.sliding_mode import SlidingModeController\n"
        "def _step(self, t, state, ref):\n    raise AttributeError('injected')\n"
        "SlidingModeController.step = _step\n")
    env = {**os.environ, "ACV_NATIVE": "0", "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}"}
    run = subprocess.run([sys.executable, "-m", "controller_runtime.cli", "sim", "--scenario", "paper", "--duration",
                          "1", "--out", str(tmp_path / "bug.mcap")], capture_output=True, text=True, timeout=120,
                         env=env, cwd=ROOT)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "AttributeError: injected" in run.stderr and "Traceback" not in run.stderr
    assert read_run(tmp_path / "bug.mcap").complete
