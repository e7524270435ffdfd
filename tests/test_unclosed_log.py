"""A process that ends without closing its log (an error between opening it and the run) does not
hang at its exit waiting on the writer, and leaves a whole file that says so; and one SITL run
inside a namespace several runs share (a bench flying one after another) removes only its own
temporary folder, not the shared one the next run needs."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from controller_runtime.log.reader import read_run
from hil.sitl import netns

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = """
import sys
from pathlib import Path
from controller_runtime.log.writer import LogSpec, RunLog
log = RunLog(LogSpec(path=Path(sys.argv[1]), start_ns=0, metadata={"scenario": {}}), realtime=True)
for _ in range(10):
    log.push()
raise SystemExit("an error before the run: the log is never closed")
"""


def test_an_unclosed_log_is_finished_at_exit_instead_of_hanging(tmp_path):
    path = tmp_path / "unclosed.mcap"
    run = subprocess.run([sys.executable, "-c", SCRIPT, str(path)], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 1 and "never closed" in run.stderr, run.stderr
    record = read_run(path)
    assert record.complete and not record.damaged and record.ticks.size == 10
    assert record.result()["status"] == "failed" and "without closing its log" in record.result()["message"]


def test_a_run_in_a_shared_namespace_takes_a_folder_of_its_own(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    monkeypatch.setenv(netns.TEMP_ROOT_ENV, str(shared))
    monkeypatch.setenv(netns.TEMP_PARENT_ENV, str(os.getppid()))  # made for this process by its parent
    assert netns.own_temp_root() == str(shared)
    monkeypatch.setenv(netns.TEMP_PARENT_ENV, str(os.getppid() + 1))  # made for another (this one's parent's)
    own = netns.own_temp_root()
    assert Path(own).parent == shared and Path(own).is_dir()
    monkeypatch.delenv(netns.TEMP_ROOT_ENV)
    alone = Path(netns.own_temp_root())
    alone.rmdir()
    assert alone.parent == Path(tempfile.gettempdir())
