"""The `acv` command, the one place that joins the co-simulation (controller_runtime) and the
MAVLink side (hil): `acv fmu build`, `acv sim`, `acv sweep`, `acv replay`, `acv hil`,
`acv vehicle`, `acv sitl-physics`, `acv sitl`. Each command module parses nothing; it is called
with the parsed options."""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import os
import sys

from controller_runtime.errors import UserError
from controller_runtime.exit_status import ExitStatus

DESCRIPTION = """\
Trajectory tracking for air-cushion vehicles: the fixed-time terminal sliding mode controller
of Karami & Ghasemi (2020), co-simulated with a plant FMU, flown through ArduPilot or PX4 (SITL
or a real craft), every run logged to MCAP for Foxglove."""
EPILOG = """\
start with:
  acv sim --scenario paper --plot logs/paper   the paper's scenario, its figures and its log
  acv replay logs/RUN.mcap --foxglove          the log in Foxglove
  acv sitl --duration 60 --foxglove            the craft flown through ArduPilot SITL, live

acv COMMAND --help says what each command does and shows how to run it."""


def version() -> str:
    """The installed acv-cosim's version (pyproject.toml's)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("acv-cosim")
    except PackageNotFoundError:  # run from a checkout that is not installed
        return "unknown (not installed)"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own exit status 2, with the usage first
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from controller_runtime.cli import (
        commands_export,
        commands_hil,
        commands_identify,
        commands_sim,
        commands_sitl,
        commands_sweep,
    )

    parser = _Parser(prog="acv", description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"acv {version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    commands_sim.add(sub)
    commands_hil.add(sub)
    commands_sitl.add(sub)
    commands_sweep.add(sub)
    commands_identify.add(sub)
    commands_export.add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse, run the command; SIGINT, SIGTERM and SIGHUP end it as Ctrl-C does
    (runtime.stop_signals), with 128 + the signal's number."""
    from controller_runtime.runtime import stop_signals

    args = build_parser().parse_args(argv)
    with contextlib.suppress(AttributeError, ValueError, OSError):  # stderr may be no file
        faulthandler.enable()  # a crash in native code (a plant FMU's library) says where it happened
    stop_signals.install()
    try:
        return args.func(args)
    except UserError as exc:
        _complain(f"acv {args.command}: {exc}")
        return ExitStatus.BAD_INPUT
    except KeyboardInterrupt as exc:
        stop = stop_signals.stop_of(exc)
        _complain(f"acv {args.command}: {stop.description}")
        return stop.exit_code


def _complain(text: str) -> None:
    """To stderr, which may be a terminal that has gone (SIGHUP)."""
    with contextlib.suppress(OSError):
        print(text, file=sys.stderr)


def run() -> int:
    """The `acv` executable: main(), then the interpreter's exit skips a final collection of
    every object the run left (gc.freeze: tens of milliseconds of a short run's wall time)."""
    import gc

    try:
        status = main()
    except BrokenPipeError:  # `acv sim | head`: the reader left; the run and its log are complete
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return ExitStatus.BROKEN_PIPE  # as a shell reports SIGPIPE
    gc.freeze()
    return status
