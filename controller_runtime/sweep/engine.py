"""Runs a sweep on Dask (a LocalCluster of single-threaded worker processes, or any scheduler)
and keeps its table: each finished row is appended to DIR/rows.jsonl at once (a killed sweep
loses only the runs in flight), DIR/results.parquet is rewritten from it as rows come, and a
sweep run again into the same DIR runs only the rows it lacks."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.sweep.runs import COLUMNS, run_rows, warm_worker
from controller_runtime.sweep.spec import SweepSpec

PARQUET_EVERY_S = 2.0
MAX_RUNS_PER_TASK = 10  # what a kill can lose of a task in flight; at least 4 tasks a worker
# A worker's statistical profiler samples every thread's stack each 10 ms, its event loop wakes each
# 20 ms to check itself, and its memory and system monitors poll psutil every 100 and 500 ms, all
# taking the GIL from the run: 20 % of a run's time, then 8 % with the first two quiet
# (bench/sweep.py). Runs are small: a memory check each 2 s still pauses a worker in time.
QUIET_WORKERS = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "500ms",
                 "distributed.worker.memory.monitor-interval": "2s", "distributed.admin.system-monitor.interval": "2s"}


@dataclass
class SweepReport:
    total: int
    done_before: int
    ran: int
    failed: int
    wall_s: float
    out_dir: Path
    dashboard: str = ""


@dataclass
class Progress:
    done: int
    failed: int
    total: int
    rate: float  # runs per second in this session
    eta_s: float


def _claim(out_dir: Path, spec: SweepSpec) -> dict[int, dict[str, Any]]:
    """Make DIR this sweep's (sweep.toml), or check it is; the rows already done."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stamp = out_dir / "sweep.toml"
    if stamp.exists() and stamp.read_text() != spec.text:
        raise UserError(f"{out_dir} holds the results of another sweep (its sweep.toml differs): choose another --out")
    stamp.write_text(spec.text)
    return read_rows(out_dir, spec)


def read_rows(out_dir: Path, spec: SweepSpec) -> dict[int, dict[str, Any]]:
    """The rows DIR/rows.jsonl holds, by run (a line cut short by a kill is skipped)."""
    done: dict[int, dict[str, Any]] = {}
    rows = Path(out_dir) / "rows.jsonl"
    if rows.exists():
        for line in rows.read_text().splitlines():
            with contextlib.suppress(ValueError, KeyError, TypeError):
                row = json.loads(line)
                if 0 <= int(row["run"]) < len(spec.rows):
                    done[int(row["run"])] = row
    return done


def write_results(out_dir: Path, spec: SweepSpec, rows: dict[int, dict[str, Any]]) -> Path:
    """DIR/results.parquet: one row a run, a column per varied key (its dotted name); atomic."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    ordered = [rows[i] for i in sorted(rows)]
    columns: dict[str, list] = {"run": [r["run"] for r in ordered]}
    for key in spec.keys:
        columns[key] = [spec.rows[r["run"]][key] for r in ordered]
    for name in COLUMNS[1:]:
        columns[name] = [r.get(name) for r in ordered]
    path = out_dir / "results.parquet"
    tmp = path.with_suffix(".parquet.part")
    pq.write_table(pa.table(columns), tmp)
    os.replace(tmp, path)
    return path


def _finish(out_dir: Path, spec: SweepSpec, rows: dict[int, dict[str, Any]]) -> None:
    from controller_runtime.sweep.summary import plot_summary

    write_results(out_dir, spec, rows)
    if rows:
        plot_summary(spec, rows, out_dir)


def _client(workers: int | None, scheduler: str | None):
    import dask
    from dask.distributed import Client, LocalCluster

    dask.config.set(QUIET_WORKERS)  # before the cluster starts: its workers are given this config
    if scheduler:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError) as exc:
            raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    dashboard = ":0" if _has_bokeh() else None
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           silence_logs=logging.ERROR, dashboard_address=dashboard)
    return Client(cluster), cluster


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def run_sweep(spec: SweepSpec, out_dir: Path, workers: int | None = None, scheduler: str | None = None,
              keep_logs: bool = False, progress: Callable[[Progress], None] | None = None,
              on_start: Callable[[str, int], None] | None = None) -> SweepReport:
    """Run the rows DIR lacks; returns what was done. Ctrl-C keeps every finished row."""
    out_dir = Path(out_dir)
    rows = _claim(out_dir, spec)
    done_before = len(rows)
    todo = [i for i in range(len(spec.rows)) if i not in rows]
    t0 = time.perf_counter()
    report = SweepReport(len(spec.rows), done_before, 0, 0, 0.0, out_dir)
    if not todo:
        _finish(out_dir, spec, rows)
        return report
    if keep_logs:
        (out_dir / "runs").mkdir(exist_ok=True)
    tables = [spec.scenario_for(spec.rows[i]).table for i in todo]  # decoded here: the worker only runs
    logs = [str((out_dir / "runs" / f"{i}.mcap").resolve()) if keep_logs else None for i in todo]
    client, cluster = _client(workers, scheduler)
    report.dashboard = client.dashboard_link if _has_bokeh() else ""
    if on_start is not None:
        on_start(report.dashboard, len(todo))
    try:
        _collect(client, todo, tables, logs, rows, out_dir, spec, report, progress, t0)
    finally:
        _finish(out_dir, spec, rows)
        client.close()
        if cluster is not None:
            cluster.close()
        report.wall_s = time.perf_counter() - t0
    return report


def _collect(client, todo, tables, logs, rows, out_dir, spec, report, progress, t0) -> None:
    from dask.distributed import as_completed

    client.run(warm_worker)
    workers = max(1, len(client.scheduler_info().get("workers", {})))
    size = max(1, min(MAX_RUNS_PER_TASK, len(todo) // (4 * workers)))
    chunks = [slice(i, i + size) for i in range(0, len(todo), size)]
    futures = client.map(run_rows, [todo[c] for c in chunks], [tables[c] for c in chunks], [logs[c] for c in chunks],
                         pure=False)
    last_write = time.monotonic()
    try:
        with open(out_dir / "rows.jsonl", "a") as journal:
            for future in as_completed(futures):
                done = future.result()
                future.release()  # the worker forgets the result: 2000 held rows slowed a sweep by a third
                for row in done:
                    journal.write(json.dumps(row) + "\n")
                    rows[row["run"]] = row
                    report.ran += 1
                    report.failed += row["status"] != "completed"
                journal.flush()
                if time.monotonic() - last_write >= PARQUET_EVERY_S:
                    write_results(out_dir, spec, rows)
                    last_write = time.monotonic()
                if progress is not None:
                    elapsed = time.perf_counter() - t0
                    rate = report.ran / elapsed if elapsed > 0 else 0.0
                    left = len(todo) - report.ran
                    progress(Progress(len(rows), report.failed, report.total, rate, left / rate if rate else 0.0))
    except BaseException:
        for future in futures:
            future.cancel()
        raise
