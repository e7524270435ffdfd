"""Where a log goes and what happens when it cannot go there: a full disk (a real one: a 1 MiB
tmpfs in a private mount namespace, skipped where none can be made) ends the run with exit 6 and
keeps what reached the disk; a second run on the same --out is refused while the first writes."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time

import pytest
from conftest import ROOT, acv
from helpers.sitl_harness import HELPERS

from controller_runtime.log.reader import read_run


def _private_tmpfs_problem() -> str | None:
    if shutil.which("unshare") is None:
        return "no unshare"
    probe = subprocess.run(["unshare", "--mount", "sh", "-c", "mount -t tmpfs -o size=64k none /mnt"],
                           capture_output=True, text=True)
    return None if probe.returncode == 0 else f"cannot mount a private tmpfs: {probe.stderr.strip()}"


@pytest.mark.parametrize("command", ["sim", "sitl-physics"])
def test_a_full_disk_ends_the_run_with_exit_6_and_keeps_what_was_written(tmp_path, command):
    if problem := _private_tmpfs_problem():
        pytest.skip(problem)
    full = tmp_path / "full"
    full.mkdir()
    if command == "sim":
        run = f"{sys.executable} -m controller_runtime.cli sim --duration 60 --out {full}/x.mcap"
    else:  # SITL frames from a small sender, fast enough to fill 1 MiB within seconds
        run = (f"{sys.executable} -m controller_runtime.cli sitl-physics --listen 127.0.0.1:39102 --duration 60 "
               f"--out {full}/x.mcap & P=$!; {sys.executable} {HELPERS}/sitl_sender.py 127.0.0.1:39102 30 & S=$!; "
               f"wait $P; rc=$?; kill $S 2>/dev/null; (exit $rc)")
    script = (f"mount -t tmpfs -o size=1m none {full} && cd {ROOT} && {{ {run}; }} > {tmp_path}/out.txt "
              f"2> {tmp_path}/err.txt; echo $? > {tmp_path}/rc; cp {full}/x.mcap {tmp_path}/kept.mcap")
    subprocess.run(["unshare", "--mount", "sh", "-c", script], timeout=180, check=True)
    err = (tmp_path / "err.txt").read_text()
    assert (tmp_path / "rc").read_text().strip() == "6", err
    assert "No space left on device" in err and "Traceback" not in err
    kept = read_run(tmp_path / "kept.mcap")
    assert not kept.complete and kept.ticks.size > 1000  # what reached the disk before it filled
    assert "nan" not in (tmp_path / "out.txt").read_text()  # no metrics made up for a run the log lost


def test_a_second_run_on_the_same_out_is_refused_while_the_first_writes(tmp_path):
    out = tmp_path / "same.mcap"
    first = acv("sim", "--scenario", "vehicle", "--realtime", "--duration", "6", "--out", str(out))
    deadline = time.monotonic() + 30
    while not out.exists() or out.stat().st_size == 0:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    second = acv("sim", "--duration", "1", "--out", str(out))
    _, err = second.communicate(timeout=60)
    assert second.returncode == 2 and "is being written by another run" in err
    _, err = first.communicate(timeout=60)
    assert first.returncode == 0, err
    record = read_run(out)
    assert record.complete  # the first run's log, whole: every tick it ran (a wall-clock run may skip some)
    assert record.ticks.size + record.result()["missed_cycles"] == 6000 == record.result()["ticks"] + \
        record.result()["missed_cycles"]


@pytest.mark.parametrize("where", ["read-only", "full", "proc", "dev-null", "a-file"])
def test_figures_and_exports_into_a_place_that_cannot_take_them_are_refused_first(tmp_path, where):
    """replay --export/--plot and sim --plot: exit 2 naming the folder, before any work."""
    if where in ("read-only", "full") and (problem := _private_tmpfs_problem()):
        pytest.skip(problem)
    log = tmp_path / "run.mcap"
    assert subprocess.run([sys.executable, "-m", "controller_runtime.cli", "sim", "--duration", "0.5", "--out",
                           str(log)], cwd=ROOT, capture_output=True).returncode == 0
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    (tmp_path / "file").write_text("x")
    target = {"read-only": mnt / "out", "full": mnt / "out", "proc": "/proc/acv-out", "dev-null": "/dev/null",
              "a-file": tmp_path / "file"}[where]
    mount = {"read-only": f"mount -t tmpfs -o ro,size=1m none {mnt} && ",
             "full": f"mount -t tmpfs -o size=64k none {mnt} && (head -c 1m /dev/zero > {mnt}/fill || true) && "}
    cli = f"{sys.executable} -m controller_runtime.cli"
    for i, command in enumerate((f"replay {log} --export csv {target}", f"replay {log} --plot {target}",
                                 f"sim --duration 0.5 --out {tmp_path}/x{where}.mcap --plot {target}")):
        script = (f"{mount.get(where, '')}cd {ROOT} && {cli} {command} > {tmp_path}/o{i} 2> {tmp_path}/e{i}; "
                  f"echo $? > {tmp_path}/rc{i}")
        subprocess.run(["unshare", "--mount", "sh", "-c", script], timeout=120, check=True)
        err = (tmp_path / f"e{i}").read_text()
        assert (tmp_path / f"rc{i}").read_text().strip() == "2", err
        assert str(target) in err and "Traceback" not in err, err
    assert not (tmp_path / f"x{where}.mcap").exists()  # sim refused before it ran
