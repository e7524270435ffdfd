"""Verification speed of `acv replay --verify`: ticks recomputed per second, beside the
recording's own tick rate (a 10 s paper run at 1 kHz: 1000 ticks per second of recording).

usage: python bench/replay.py [--duration S]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from controller_runtime.log.reader import LogStream
from controller_runtime.runtime import run_cosim, verify
from controller_runtime.scenario import load_scenario, with_overrides


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = with_overrides(load_scenario("paper"), duration=args.duration)
        log = run_cosim(scenario, Path(tmp) / "bench.mcap").log_path
        t0 = time.perf_counter()
        for _ in LogStream(log):
            pass
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        checked, divergence, _ = verify(LogStream(log))
        t_verify = time.perf_counter() - t0
    assert divergence is None, divergence
    print(f"log: {checked} ticks recorded at {scenario.rate:g} ticks/s ({args.duration:g} s)")
    print(f"read:   {t_read:.3f} s  ({checked / t_read:,.0f} ticks/s)")
    print(f"verify: {t_verify:.3f} s  ({checked / t_verify:,.0f} ticks/s, "
          f"{checked / t_verify / scenario.rate:.1f}x the recording's speed)")


if __name__ == "__main__":
    from results_page import results_page

    with results_page("replay", "acv replay --verify beside the recording"):
        main()
