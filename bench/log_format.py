"""The log's size against its alternatives: the same ticks (a real `acv sim --scenario paper`
run, 1 kHz) written by the project's own writer (log/writer_process.py: /acv/tick CDR, /tf at
50 Hz, a flush every 0.5 s of ticks as the writer does) with each chunk compression and chunk
size, then read back by the project's streaming reader. Prints bytes per tick, MB per hour at
1 kHz, the writer's CPU time per tick (what it costs the control machine) and the read speed.

usage: python bench/log_format.py [--seconds S]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from controller_runtime.log.reader import LogStream, Ticks, read_run
from controller_runtime.log.writer import LogSpec
from controller_runtime.log.writer_process import CHUNK_SIZE, COMPRESSION, FLUSH_EVERY_S, _Writer

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = [("none", 256 * 1024), ("lz4", 64 * 1024), ("lz4", 256 * 1024), ("lz4", 1024 * 1024),
           ("zstd", 64 * 1024), ("zstd", 256 * 1024), ("zstd", 1024 * 1024)]


def write(rows, path: Path, compression: str, chunk_size: int, rate: float) -> float:
    """Writer CPU seconds for all rows, flushing every FLUSH_EVERY_S of ticks."""
    per_flush = max(1, round(FLUSH_EVERY_S * rate))
    with open(path, "wb") as stream:
        t0 = time.process_time()
        w = _Writer(LogSpec(path=path, start_ns=0, metadata={"bench": True}), stream, compression, chunk_size)
        for i in range(0, len(rows), per_flush):
            w.ticks_out(rows[i:i + per_flush])
            w.mcap.flush()
        w.finish({})
        return time.process_time() - t0


def read_seconds(path: Path) -> float:
    t0 = time.perf_counter()
    n = sum(item.rows.size for item in LogStream(path) if isinstance(item, Ticks))
    assert n > 0
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "source.mcap"
        subprocess.run([sys.executable, "-m", "controller_runtime.cli", "sim", "--scenario", "paper", "--duration",
                        f"{args.seconds:g}", "--out", str(source)], check=True, capture_output=True, cwd=ROOT)
        ticks = read_run(source).ticks
        rows = ticks.view((float, len(ticks.dtype.names))) if ticks.dtype.names else ticks
        n = len(rows)
        print(f"{n} ticks of the paper scenario at 1 kHz; the writer uses {COMPRESSION}, {CHUNK_SIZE // 1024} KiB "
              f"chunks, a flush every {FLUSH_EVERY_S} s")
        print("compression  chunk     bytes/tick  MB/hour   writer us/tick   read M ticks/s")
        for compression, chunk in CONFIGS:
            path = Path(tmp) / f"{compression}-{chunk}.mcap"
            cpu = write(rows, path, compression, chunk, 1000.0)
            size = path.stat().st_size
            read = read_seconds(path)
            print(f"{compression:11s}  {chunk // 1024:4d} KiB  {size / n:9.1f}  {size / n * 3.6e6 / 1e6:7.0f}   "
                  f"{cpu / n * 1e6:12.2f}   {n / read / 1e6:12.2f}")
            path.unlink()


if __name__ == "__main__":
    from results_page import results_page

    with results_page("log_format", "The log's size, writer CPU and read speed by compression"):
        main()
