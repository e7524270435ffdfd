"""`acv sweep`: Monte Carlo and parameter sweeps on Dask (controller_runtime.sweep)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controller_runtime.exit_status import ExitStatus


def _sweep(args: argparse.Namespace) -> int:
    from controller_runtime.runtime.stop_signals import stop_of
    from controller_runtime.sweep import load_sweep, run_sweep
    from controller_runtime.sweep.engine import ResultsNotWritten

    spec = load_sweep(args.sweep)
    for warning in spec.rows.warnings:
        print(f"acv sweep: warning: {warning}", file=sys.stderr)
    tty = sys.stderr.isatty()
    marks = {"next": 0.1}

    def on_start(dashboard: str, todo: int) -> None:
        where = args.scheduler or f"{args.workers or 'all'} local workers"
        print(f"acv sweep: {len(spec.rows)} runs ({len(spec.rows) - todo} already in {args.out}), {todo} to run on "
              f"{where}" + (f"; Dask dashboard {dashboard}" if dashboard else ""), flush=True)

    def progress(p) -> None:
        line = (f"{p.done}/{p.total} done, {p.failed} failed, {p.rate:.2f} runs/s, ETA {p.eta_s:.0f} s")
        if tty:
            bar = "#" * int(30 * p.done / p.total)
            sys.stderr.write(f"\r[{bar:<30}] {line}   ")
            sys.stderr.flush()
        elif p.done / p.total >= marks["next"]:
            print(f"  {line}", flush=True)
            marks["next"] += 0.1

    try:
        report = run_sweep(spec, Path(args.out), args.workers, args.scheduler, args.keep_logs, progress, on_start)
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP: the table was rewritten from the journal
        stop = stop_of(exc)
        print(f"\nacv sweep: {stop.description}; every finished run is in {Path(args.out) / 'results.parquet'} "
              "(run it again to finish)", file=sys.stderr)
        return stop.exit_code
    except ResultsNotWritten as exc:
        print(f"\nacv sweep: {exc}", file=sys.stderr)
        return ExitStatus.LOG_FAILED
    if tty:
        sys.stderr.write("\n")
    if report.ran == 0:
        print(f"acv sweep: all {report.total} runs were already in {args.out}")
    print(f"acv sweep: {report.ran} runs in {report.wall_s:.1f} s, {report.failed} not completed (their status and "
          f"message are rows of the table)")
    from controller_runtime.sweep.engine import read_rows

    rows = read_rows(Path(args.out), spec)  # every run in the folder, this session's and earlier ones
    _print_table(spec, rows)
    if spec.analysis:
        _sensitivity(spec, rows, Path(args.out))
    print(f"results: {(Path(args.out) / 'results.parquet').resolve()}")
    print(f"summary: {(Path(args.out) / 'summary.png').resolve()}")
    return ExitStatus.OK


def _print_table(spec, rows: dict) -> None:
    """The settling table of the folder's runs."""
    from controller_runtime.sweep.summary import settling_table

    if rows:
        print("settling (< 1e-3) by the initial error:")
        print("\n".join(settling_table(spec, rows)))


def _sensitivity(spec, rows: dict, out: Path) -> None:
    """[analysis] sobol_indices: DIR/sensitivity.csv and .png once every row is in."""
    from controller_runtime.sweep.sensitivity import table, write_sensitivity

    if len(rows) < len(spec.rows):
        print(f"sensitivity: not computed, {len(rows)} of {len(spec.rows)} rows are in (run the sweep again)")
        return
    results = write_sensitivity(spec, rows, out)
    print("Sobol' indices (first order S1 and total ST, 95 % bootstrap intervals):")
    print("\n".join(table(results)))
    print(f"sensitivity: {(out / 'sensitivity.csv').resolve()}, {(out / 'sensitivity.png').resolve()}")


def add(sub) -> None:
    from controller_runtime.cli import options as opt

    sweep = opt.command(sub, "sweep", "run many closed-loop simulations on Dask: Monte Carlo or a grid",
                        "A sweep file names the scenario and what varies; each run's metrics go to a table in the "
                        "results folder, and rerunning into it finishes a sweep that was stopped.",
                        "acv sweep my_sweep.toml --out logs/sweep --workers 4")
    sweep.add_argument("sweep", help="sweep file (TOML): scenario, [overrides], [sweep] mode, runs, seed, vary")
    sweep.add_argument("--out", required=True, help="results folder (rerun into it to finish a sweep)")
    sweep.add_argument("--workers", type=opt.integer(1, 4096),
                       help="local worker processes, one thread each (default: the CPUs)")
    sweep.add_argument("--scheduler", help="a Dask scheduler to use instead, tcp://HOST:8786")
    sweep.add_argument("--keep-logs", action="store_true", help="keep every run's MCAP log in DIR/runs/")
    sweep.set_defaults(func=_sweep)
