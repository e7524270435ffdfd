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
from controller_runtime.runtime import stop_signals
from controller_runtime.sweep.runs import COLUMNS, run_rows, warm_worker
from controller_runtime.sweep.scheduler import check_scheduler
from controller_runtime.sweep.spec import SweepSpec

PARQUET_EVERY_S = 2.0
MAX_RUNS_PER_TASK = 10  # what a kill can lose of a task in flight; at least 4 tasks a worker
IN_FLIGHT_PER_WORKER = 4  # tasks handed out ahead of the results: workers never wait, memory stays flat
# A worker's statistical profiler samples every thread's stack each 10 ms, its event loop wakes each
# 20 ms to check itself, and its memory and system monitors poll psutil every 100 and 500 ms, all
# taking the GIL from the run: 20 % of a run's time, then 8 % with the first two quiet
# (bench/sweep.py). Runs are small: a memory check each 2 s still pauses a worker in time.
QUIET_WORKERS = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "500ms",
                 "distributed.worker.memory.monitor-interval": "2s", "distributed.admin.system-monitor.interval": "2s"}


class ResultsNotWritten(Exception):
    """DIR's journal or table could not be written during the sweep (exit 6, as a log that cannot be)."""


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


def _claim(out_dir: Path, spec: SweepSpec) -> tuple[dict[int, dict[str, Any]], Any]:
    """Make DIR this sweep's (locked, sweep.toml), or check it is; the rows already done whose
    scenario is still the one they ran (a row without a digest is run again). Returns (rows, lock)."""
    stamp = out_dir / "sweep.toml"
    if stamp.exists() and not stamp.is_file():
        raise UserError(f"--out {out_dir}: {stamp} is not a file; choose another --out")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        lock = folder_lock(out_dir)
        if stamp.exists() and not same_rows(stamp.read_text(), spec.text):
            lock.close()
            raise UserError(f"{out_dir} holds the results of another sweep (its sweep.toml differs): choose another "
                            "--out")
        stamp.write_text(spec.text)
    except OSError as exc:
        raise UserError(f"--out {out_dir}: {exc.strerror or exc}") from None
    try:
        return _still_valid(out_dir, spec, read_rows(out_dir, spec)), lock
    except UserError:
        lock.close()
        raise


def same_rows(old: str, new: str) -> bool:
    """Whether two sweep files give the same rows: equal as TOML, [analysis] aside (an analysis
    may be added to, or changed on, a sweep that has run)."""
    import tomllib

    if old == new:
        return True
    try:
        a, b = tomllib.loads(old), tomllib.loads(new)
    except tomllib.TOMLDecodeError:
        return False
    a.pop("analysis", None)
    b.pop("analysis", None)
    return a == b


def folder_lock(out_dir: Path):
    """An exclusive lock on DIR/.lock (held until the sweep's process ends, whatever ends it);
    UserError naming the holder when another sweep has it."""
    import fcntl

    f = open(out_dir / ".lock", "a+")  # noqa: SIM115 - held for the sweep's life
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "?"
        f.close()
        raise UserError(f"{out_dir} is in use by another acv sweep (pid {holder}): wait for it to end or choose "
                        "another --out") from None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    return f


def _still_valid(out_dir: Path, spec: SweepSpec, rows: dict[int, dict[str, Any]]) -> dict[int, dict[str, Any]]:
    changed = sorted(run for run, row in rows.items() if "scenario_sha" in row and row["scenario_sha"] !=
                     spec.digest(run))
    if changed:
        raise UserError(f"{len(changed)} finished runs of {out_dir} (first: run {changed[0]}) ran another scenario "
                        f"than this one: {spec.source_file} or a file it extends has changed since. Choose another "
                        f"--out, or delete {out_dir / 'rows.jsonl'} to run them all again")
    return {run: row for run, row in rows.items() if "scenario_sha" in row}


def read_rows(out_dir: Path, spec: SweepSpec) -> dict[int, dict[str, Any]]:
    """The rows DIR/rows.jsonl holds, by run (a line cut short by a kill is skipped)."""
    done: dict[int, dict[str, Any]] = {}
    rows = Path(out_dir) / "rows.jsonl"
    if rows.exists():
        with open(rows) as f:
            for line in f:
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
        columns[key] = spec.rows.column(key, columns["run"])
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
    _quiet_once_stopped()
    if scheduler:
        try:
            return Client(scheduler, timeout="10s"), None
        except Exception as exc:  # whatever the scheduler did, the sweep has not started
            raise UserError(f"cannot use the Dask scheduler at {scheduler}: {type(exc).__name__}: {exc}") from None
    dashboard = ":0" if _has_bokeh() else None
    with stop_signals.spared_helpers():
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               silence_logs=logging.ERROR, dashboard_address=dashboard,
                               preload=["controller_runtime.sweep.runs"])
    return Client(cluster), cluster


class _QuietOnceStopped(logging.Filter):
    """Drops this process's Dask and Tornado log records once a stop signal has come. A signal
    interrupts a blocking call of the client, whose sync() then schedules a cancel that can fail
    inside Tornado's loop (a NameError in distributed.utils.sync's cancel, logged with its
    traceback, seen under SIGTERM); the sweep says itself how it stopped. The signal handler marks
    the stop before the call is interrupted, so the filter is in place before any such record."""

    def filter(self, record: logging.LogRecord) -> bool:
        return stop_signals.received() is None


_QUIET = _QuietOnceStopped()


def _quiet_once_stopped() -> None:
    for name in ("tornado", "tornado.application", "distributed"):
        logger = logging.getLogger(name)  # records logged on it, and its children's that reach its handlers
        for target in (logger, *logger.handlers):
            target.addFilter(_QUIET)  # once: addFilter keeps one of each


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def run_sweep(spec: SweepSpec, out_dir: Path, workers: int | None = None, scheduler: str | None = None,
              keep_logs: bool = False, progress: Callable[[Progress], None] | None = None,
              on_start: Callable[[str, int], None] | None = None) -> SweepReport:
    """Run the rows DIR lacks; returns what was done. Any stop (Ctrl-C, SIGTERM, SIGHUP, a full
    disk) keeps every finished row: DIR/results.parquet is rewritten from the journal."""
    from controller_runtime.log.destinations import check_output_dir

    out_dir = Path(out_dir)
    check_output_dir(out_dir, "--out")
    if scheduler:
        check_scheduler(scheduler)  # before DIR is made: a wrong address creates nothing
    rows, lock = _claim(out_dir, spec)
    try:
        return _run_claimed(spec, out_dir, rows, workers, scheduler, keep_logs, progress, on_start)
    finally:
        lock.close()


def _run_claimed(spec, out_dir, rows, workers, scheduler, keep_logs, progress, on_start) -> SweepReport:
    done_before = len(rows)
    todo = [i for i in range(len(spec.rows)) if i not in rows]
    t0 = time.perf_counter()
    report = SweepReport(len(spec.rows), done_before, 0, 0, 0.0, out_dir)
    if not todo:
        _finish(out_dir, spec, rows)
        return report
    if keep_logs:
        (out_dir / "runs").mkdir(exist_ok=True)
    client, cluster = _client(workers, scheduler)
    report.dashboard = client.dashboard_link if _has_bokeh() else ""
    if on_start is not None:
        on_start(report.dashboard, len(todo))
    try:
        _collect(client, todo, keep_logs, rows, out_dir, spec, report, progress, t0)
    except BaseException:
        _close(client, cluster, out_dir, spec, rows)  # the table as the journal has it; the stop goes on
        raise
    report.wall_s = time.perf_counter() - t0
    failed = _close(client, cluster, out_dir, spec, rows)
    if failed is not None:
        raise ResultsNotWritten(f"{out_dir}: writing the results table failed ({failed.strerror or failed}); every "
                                f"row is kept in {out_dir / 'rows.jsonl'} and a rerun into it rewrites the table")
    return report


def _close(client, cluster, out_dir: Path, spec: SweepSpec, rows: dict[int, dict[str, Any]]) -> OSError | None:
    """The table rewritten from the rows, the workers gone; a second signal waits until both are
    done. Returns the OSError that stopped the table's write (a full disk), if one did."""
    with stop_signals.deferred():
        failed = None
        try:
            _finish(out_dir, spec, rows)
        except OSError as exc:
            failed = exc
        if cluster is not None:  # our workers would log the scheduler closing first as an ERROR traceback
            with contextlib.suppress(Exception):
                client.run(_quiet_at_shutdown)
        client.close()
        if cluster is not None:
            cluster.close()
    return failed


def _quiet_at_shutdown() -> None:  # in a worker of our own cluster, as the sweep closes it
    logging.getLogger("distributed").setLevel(logging.CRITICAL)


def _shipped_fmu(client, spec):
    """A user's plant FMU, sent to every worker once (a remote one has no copy of the file):
    (its name, a future of its bytes); None for the built-in plant, which each worker builds."""
    path = spec.scenario_for(spec.rows[0]).fmu.path if spec.rows else ""
    if not path:
        return None
    return Path(path).name, client.scatter(Path(path).read_bytes(), broadcast=True)


def _collect(client, todo, keep_logs, rows, out_dir, spec, report, progress, t0) -> None:
    """Tasks of up to MAX_RUNS_PER_TASK runs, at most IN_FLIGHT_PER_WORKER a worker at a time:
    each task's scenario tables are built as it is handed out, so memory does not grow with the
    sweep; each finished row is journaled (with its scenario's digest) at once."""
    from dask.distributed import as_completed

    client.run(warm_worker)
    fmu = _shipped_fmu(client, spec)
    workers = max(1, len(client.scheduler_info().get("workers", {})))
    size = max(1, min(MAX_RUNS_PER_TASK, len(todo) // (4 * workers)))
    chunks = iter(range(0, len(todo), size))
    log_dir = (out_dir / "runs").resolve()
    pending = as_completed()
    futures = set()

    def hand_out() -> None:
        start = next(chunks, None)
        if start is None:
            return
        runs = todo[start:start + size]
        tables = [spec.scenario_for(spec.rows[i]).table for i in runs]  # decoded here: the worker only runs
        logs = [str(log_dir / f"{i}.mcap") if keep_logs else None for i in runs]
        future = client.submit(run_rows, runs, tables, logs, fmu, pure=False)
        futures.add(future)
        pending.add(future)

    for _ in range(IN_FLIGHT_PER_WORKER * workers):
        hand_out()
    last_write = time.monotonic()
    try:
        with open(out_dir / "rows.jsonl", "a") as journal:
            for future in pending:
                done = future.result()
                futures.discard(future)
                future.release()  # the worker forgets the result: 2000 held rows slowed a sweep by a third
                hand_out()
                for row in done:
                    row["scenario_sha"] = spec.digest(row["run"])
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
    except OSError as exc:  # the journal or the table cannot be written (a full disk): stop, keep what is there
        raise ResultsNotWritten(f"{out_dir}: writing the results failed ({exc.strerror or exc}); every row "
                                f"journaled before is kept in {out_dir / 'rows.jsonl'}") from None
    except BaseException:
        for future in futures:
            future.cancel()
        raise
