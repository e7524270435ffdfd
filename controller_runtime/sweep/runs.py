"""One run of a sweep: exactly `acv sim`'s closed loop (runtime.run_cosim) on a scenario table,
turned into a row of the results table. Whatever happens in it becomes the row's status and
message; nothing a run does stops the sweep."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

METRICS = {  # results column -> acv.result key
    "settling_surfaces_s": "settling_surfaces_s",
    "settling_s2_s": "settling_s2_s",
    "settling_velocity_s": "settling_velocity_s",
    "settling_position_s": "settling_position_s",
    "rms_position_m": "rms_position_error_m",
    "max_position_m": "max_position_error_m",
    "rms_velocity_mps": "rms_velocity_error_mps",
    "peak_thrust": "peak_thrust_N",
    "peak_delta": "peak_rudder_rad",
    "initial_velocity_error_mps": "initial_velocity_error_mps",
    "initial_position_error_m": "initial_position_error_m",
}
COLUMNS = ["run", "status", "message", *METRICS, "wall_s"]


def run_row(run: int, table: dict[str, Any], log_path: str | None = None) -> dict[str, Any]:
    """The row of run `run`: its status, message and metrics (NaN where a failed run has none)."""
    from controller_runtime.runtime import run_cosim
    from controller_runtime.scenario import parse_scenario

    t0 = time.perf_counter()
    row: dict[str, Any] = {"run": run, "status": "failed", "message": ""}
    try:
        result = run_cosim(parse_scenario(table), Path(log_path) if log_path else None, log=log_path is not None)
        row["status"], row["message"] = result.status, result.message
        metrics = result.result
    except Exception as exc:  # a bug or a bad value a worker met: a row, not a crashed sweep
        row["message"] = f"{type(exc).__name__}: {exc}"
        metrics = {}
    for column, key in METRICS.items():
        value = metrics.get(key)
        row[column] = float(value) if isinstance(value, int | float) else float("nan")
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_rows(runs: list[int], tables: list[dict[str, Any]], log_paths: list[str | None],
             fmu: tuple[str, bytes] | None = None) -> list[dict[str, Any]]:
    """Several runs in one Dask task, one after another: a task per run keeps the worker's event
    loop busy beside the run (15 % slower runs, bench/sweep.py). `fmu`: a user's plant FMU as the
    client sent it (name, bytes), flown from this worker's own copy of it."""
    if fmu is not None:
        local = worker_copy(*fmu)
        tables = [{**t, "fmu": {**t.get("fmu", {}), "path": str(local)}} for t in tables]
    return [run_row(run, table, log) for run, table, log in zip(runs, tables, log_paths, strict=True)]


def worker_copy(name: str, data: bytes) -> Path:
    """The FMU's bytes in this worker's folder, written once per content (a digest in the name)."""
    import hashlib
    import tempfile

    digest = hashlib.sha256(data).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / "acv-sweep-fmus" / f"{digest}-{Path(name).name}"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_suffix(f".{os.getpid()}.part")
        part.write_bytes(data)
        os.replace(part, path)
    return path


def warm_worker() -> None:
    """Import what a run needs once per worker, before the first run (a per-sweep cost, like the
    cluster's start, not one of the first run's)."""
    import fmpy.fmi2
    import fmpy.fmi3  # noqa: F401

    from controller_runtime.runtime import run_cosim  # noqa: F401
    from controller_runtime.scenario import parse_scenario  # noqa: F401


def dask_setup(worker) -> None:
    """Dask's preload hook, run in each local worker process as it starts: the terminal's signals
    are the parent's to handle (runtime.stop_signals.ignore_terminal_signals)."""
    from controller_runtime.runtime.stop_signals import ignore_terminal_signals

    ignore_terminal_signals()
