"""Peak memory against the run's length: `acv sim --scenario paper` (1 kHz, full logging) for
60 s, 600 s and 1200 s, then `acv replay LOG` and `acv replay LOG --verify` on each log, every one
a whole process whose peak RSS (its own and its waited-for children's, as wait4 reports it) is
printed beside the log's size. Goal: the 1200 s figures within 1.25 x the 60 s ones.

usage: python bench/memory.py [--durations 60,600,1200]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def peak_rss_mb(*args: str) -> tuple[float, float]:
    """(peak RSS [MB], wall [s]) of `acv ARGS` as its own process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "controller_runtime.cli", *args], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"acv {' '.join(args)} failed: {proc.stderr.read().decode()[-2000:]}")
    proc.returncode = 0
    return usage.ru_maxrss / 1024, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", default="60,600,1200")
    args = parser.parse_args()
    durations = [float(d) for d in args.durations.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for d in durations:
            log = Path(tmp) / f"run{d:g}.mcap"
            sim = peak_rss_mb("sim", "--scenario", "paper", "--duration", f"{d:g}", "--out", str(log))
            size = log.stat().st_size
            summary = peak_rss_mb("replay", str(log))
            verify = peak_rss_mb("replay", str(log), "--verify")
            rows.append((d, sim, summary, verify, size))
            log.unlink()
    print("duration   acv sim            replay (summary)   replay --verify    log size")
    for d, sim, summary, verify, size in rows:
        print(f"{d:6g} s  " + "  ".join(f"{mb:6.1f} MB {s:6.1f} s" for mb, s in (sim, summary, verify))
              + f"   {size / 1e6:7.1f} MB ({size / (d * 1000):.0f} B/tick)")
    first, last = rows[0], rows[-1]
    ratios = [last[i][0] / first[i][0] for i in (1, 2, 3)]
    print(f"peak RSS {last[0]:g} s / {first[0]:g} s: sim {ratios[0]:.2f}, replay {ratios[1]:.2f}, verify "
          f"{ratios[2]:.2f}  (goal <= 1.25: {'met' if max(ratios) <= 1.25 else 'NOT met'})")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("memory", "Peak memory of acv sim and acv replay by run length"):
        main()
