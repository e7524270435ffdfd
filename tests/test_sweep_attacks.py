"""`acv sweep` tried as an attacker would, each case a whole process: a resume after the scenario
changed underneath, two sweeps into one folder, sizes that would exhaust memory, scheduler
addresses that are not one, bad output folders, a disk that fills up, and every stop signal to
the terminal's process group; then the same table from a real remote `dask scheduler`."""

from __future__ import annotations

import http.server
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import ROOT, acv, acv_run, free_port

SWEEP = """scenario = "{scenario}"
[overrides]
duration = {duration}
[sweep]
mode = "random"
runs = {runs}
seed = 5
[sweep.vary]
"initial.u" = {{ uniform = [-1.0, 1.0] }}
"""


def _file(tmp_path: Path, runs: int = 4, duration: float = 0.5, scenario: str = "paper", name: str = "s") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(SWEEP.format(scenario=scenario, duration=duration, runs=runs))
    return path


def _refused(result, *words: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in result.stderr, result.stderr


def test_a_resume_after_the_scenario_changed_is_refused_naming_the_file(tmp_path):
    (tmp_path / "mid.toml").write_text('extends = "paper"\n[controller]\nalpha = 2.0\n')
    (tmp_path / "base.toml").write_text('extends = "mid.toml"\n')
    sweep = _file(tmp_path, scenario="base.toml")
    first = acv_run("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "1", timeout=300)
    assert first.returncode == 0, first.stderr
    journal = (tmp_path / "out" / "rows.jsonl").read_text()
    again = acv_run("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "1")
    assert again.returncode == 0 and "all 4 runs were already in" in again.stdout  # unchanged: nothing reruns
    (tmp_path / "mid.toml").write_text('extends = "paper"\n[controller]\nalpha = 2.5\n')  # the file it extends
    changed = acv_run("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "1")
    _refused(changed, "ran another scenario", "base.toml", "or a file it extends")
    assert (tmp_path / "out" / "rows.jsonl").read_text() == journal


def test_a_second_sweep_into_a_folder_in_use_is_refused_naming_the_holder(tmp_path):
    sweep = _file(tmp_path, runs=40, duration=2.0)
    first = acv("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "1", start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (tmp_path / "out" / "rows.jsonl").exists():
            time.sleep(0.1)
        second = acv_run("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "1")
        _refused(second, "in use by another acv sweep", f"pid {first.pid}")
    finally:
        os.killpg(first.pid, signal.SIGINT)
        first.communicate(timeout=60)
    lines = (tmp_path / "out" / "rows.jsonl").read_text().splitlines()
    runs = [json.loads(line)["run"] for line in lines]
    assert len(runs) == len(set(runs))  # every row ran once


@pytest.mark.parametrize(("vary", "words"), [
    ('"initial.u" = { linspace = [0, 1, 1000] }\n"initial.v" = { linspace = [0, 1, 1000] }\n'
     '"initial.r" = { linspace = [0, 1, 1000] }', ("the grid has 1000000000 runs",)),
    ('"initial.u" = { linspace = [0, 1, 1e300] }', ("whole n in 1..1000000",)),
    ('"initial.u" = { linspace = [0, 1, 1e12] }', ("whole n in 1..1000000",)),
])
def test_a_grid_too_large_is_refused_before_it_is_built(tmp_path, vary, words):
    path = tmp_path / "big.toml"
    path.write_text(f'scenario = "paper"\n[sweep]\nmode = "grid"\n[sweep.vary]\n{vary}\n')
    t0 = time.monotonic()
    result = acv_run("sweep", str(path), "--out", str(tmp_path / "out"))
    assert time.monotonic() - t0 < 10  # counted, not built (1e9 rows took 3 GB and a MemoryError)
    _refused(result, *words)
    assert not (tmp_path / "out").exists()


def test_too_many_random_runs_are_refused_at_once(tmp_path):
    t0 = time.monotonic()
    result = acv_run("sweep", str(_file(tmp_path, runs=1_000_001)), "--out", str(tmp_path / "out"))
    assert time.monotonic() - t0 < 10
    _refused(result, "sweep.runs must be 1..1000000")


class _Http(http.server.BaseHTTPRequestHandler):
    def do_GET(self) -> None:
        self.send_response(200)
        self.end_headers()

    def log_message(self, *args) -> None:
        pass


def test_a_scheduler_address_that_is_no_scheduler_is_refused_creating_nothing(tmp_path):
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Http)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    sweep = _file(tmp_path)
    try:
        cases = [(f"tcp://127.0.0.1:{server.server_address[1]}", "not a Dask scheduler"),
                 ("bogus://x", "no scheduler address"), ("tcp://[::1", "no scheduler address"),
                 (f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}", "cannot reach the Dask scheduler")]
        for url, words in cases:
            result = acv_run("sweep", str(sweep), "--out", str(tmp_path / "out"), "--scheduler", url, timeout=60)
            _refused(result, words)
            assert not (tmp_path / "out").exists(), url
    finally:
        server.shutdown()


def test_bad_output_folders_are_refused_by_name(tmp_path):
    sweep = _file(tmp_path)
    (tmp_path / "a-file").write_text("x")
    _refused(acv_run("sweep", str(sweep), "--out", str(tmp_path / "a-file")), "exists and is not a directory")
    (tmp_path / "odd" / "sweep.toml").mkdir(parents=True)
    _refused(acv_run("sweep", str(sweep), "--out", str(tmp_path / "odd")), "sweep.toml is not a file")
    _refused(acv_run("sweep", str(sweep), "--out", "/proc/acv"), "kernel interface")


def _mount_namespace_problem() -> str | None:
    if not shutil.which("unshare"):
        return "no unshare (util-linux)"
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=1m none /mnt"], capture_output=True,
                           text=True)
    return None if probe.returncode == 0 else f"cannot mount a tmpfs in a mount namespace: {probe.stderr.strip()}"


@pytest.mark.skipif(_mount_namespace_problem() is not None, reason=str(_mount_namespace_problem()))
def test_a_disk_that_fills_during_the_sweep_ends_it_with_exit_6_keeping_the_journal(tmp_path):
    """In a private mount namespace: DIR on an 8 MB tmpfs, filled up once the first rows are in."""
    sweep = _file(tmp_path, runs=60, duration=1.0)
    script = f"""
mount -t tmpfs -o size=8m none {tmp_path}/disk || exit 99
{sys.executable} -m controller_runtime.cli sweep {sweep} --out {tmp_path}/disk/out --workers 1 \
  > {tmp_path}/out.txt 2> {tmp_path}/err.txt &
pid=$!
while [ ! -s {tmp_path}/disk/out/rows.jsonl ] && kill -0 $pid 2>/dev/null; do sleep 0.05; done
dd if=/dev/zero of={tmp_path}/disk/fill bs=64k 2>/dev/null
wait $pid; rc=$?
cp {tmp_path}/disk/out/rows.jsonl {tmp_path}/journal.jsonl
echo $rc
"""
    (tmp_path / "disk").mkdir()
    done = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    err = (tmp_path / "err.txt").read_text()
    assert done.stdout.strip().splitlines()[-1] == "6", done.stdout + err
    assert "No space left on device" in err and "rows.jsonl" in err and "Traceback" not in err
    rows = [json.loads(line) for line in (tmp_path / "journal.jsonl").read_text().splitlines() if line.endswith("}")]
    assert rows and all(r["status"] == "completed" for r in rows)


def _mapped_semaphores() -> set[Path]:
    """The /dev/shm semaphores some live process has mapped (another test's sweep, running beside),
    matched by inode: glibc maps a semaphore under a temporary name before linking it to its own."""
    held = set()
    for maps in Path("/proc").glob("[0-9]*/maps"):
        try:
            held |= {int(line.split()[4]) for line in maps.read_text().splitlines() if "/dev/shm/sem." in line}
        except (OSError, ValueError, IndexError):
            continue  # the process has gone, or is not ours to read
    found = set()
    for sem in Path("/dev/shm").glob("sem.mp-*"):
        try:
            if sem.stat().st_ino in held:
                found.add(sem)
        except OSError:
            continue
    return found


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["int", "term", "hup"])
def test_any_signal_to_the_group_keeps_the_table_whole_and_leaves_nothing(tmp_path, signum):
    shm_before = set(Path("/dev/shm").glob("sem.mp-*"))
    sweep = _file(tmp_path, runs=100, duration=1.5)
    proc = acv("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "2", start_new_session=True)
    deadline = time.monotonic() + 60
    journal = tmp_path / "out" / "rows.jsonl"
    while time.monotonic() < deadline and not (journal.exists() and journal.read_text().count("\n") >= 20):
        time.sleep(0.1)
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    journaled = {json.loads(line)["run"] for line in journal.read_text().splitlines()}
    table = pq.read_table(tmp_path / "out" / "results.parquet").to_pydict()
    assert sorted(table["run"]) == sorted(journaled) and len(journaled) >= 20  # the parquet is the journal
    deadline, left = time.monotonic() + 10, ["?"]
    while left and time.monotonic() < deadline:  # the resource tracker cleans up and ends once its parent has gone
        left = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()
        time.sleep(0.2)
    assert not left, f"processes of the sweep were left: {left}"
    leaked = set(Path("/dev/shm").glob("sem.mp-*")) - shm_before - _mapped_semaphores()
    assert not leaked, f"semaphores no live process holds were left in /dev/shm: {leaked}"
    resumed = acv_run("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "2", timeout=600)
    assert resumed.returncode == 0 and f"({len(journaled)} already in" in resumed.stdout, resumed.stderr


def test_a_remote_scheduler_gives_the_table_of_one_local_worker(tmp_path):
    sweep = _file(tmp_path, runs=12)
    local = acv_run("sweep", str(sweep), "--out", str(tmp_path / "local"), "--workers", "1", timeout=300)
    assert local.returncode == 0, local.stderr
    port = free_port(socket.SOCK_STREAM)
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}
    scheduler = subprocess.Popen([*dask, "--port", str(port), "--dashboard-address", ":0"], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                               "--nthreads", "1", "--nworkers", "2", "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    try:
        time.sleep(3.0)
        remote = acv_run("sweep", str(sweep), "--out", str(tmp_path / "remote"), "--scheduler",
                         f"tcp://127.0.0.1:{port}", timeout=300)
        assert remote.returncode == 0, remote.stderr
    finally:
        for proc in (worker, scheduler):
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=60)
    a = pq.read_table(tmp_path / "local" / "results.parquet").to_pydict()
    b = pq.read_table(tmp_path / "remote" / "results.parquet").to_pydict()
    for column in a:
        if column != "wall_s":
            assert a[column] == b[column], column
