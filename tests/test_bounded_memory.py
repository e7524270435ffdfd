"""Memory that does not grow with the run: `acv sim` and `acv replay` of a 300 s run at 1 kHz
(300,000 ticks) peak within a few MB of the same for a 70 s run, as whole processes (peak RSS as
wait4 reports it, the log writer included). 70 s: the tick ring (65,536 rows, 11 MB of shared
memory, allocated once) has then been written through once, so both runs have touched all of it.
At the 770 bytes a tick once kept in memory, the long run would need 177 MB more.
bench/memory.py gives the figures for 60, 600 and 1200 s."""

from __future__ import annotations

import os
import subprocess
import sys

from conftest import ROOT

GROWTH_MB = 8.0


def _peak_mb(*args: str) -> float:
    proc = subprocess.Popen([sys.executable, "-m", "controller_runtime.cli", *args], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    assert proc.returncode == 0, f"acv {' '.join(args)} exited {proc.returncode}"
    return usage.ru_maxrss / 1024


def test_sim_and_replay_peak_memory_does_not_grow_with_the_run(tmp_path):
    peaks = {}
    for seconds in (70, 300):
        log = tmp_path / f"run{seconds}.mcap"
        peaks[seconds] = (_peak_mb("sim", "--scenario", "paper", "--duration", str(seconds), "--out", str(log)),
                          _peak_mb("replay", str(log)))
    (sim_short, replay_short), (sim_long, replay_long) = peaks[70], peaks[300]
    assert sim_long <= sim_short + GROWTH_MB, peaks
    assert replay_long <= replay_short + GROWTH_MB, peaks
