"""`acv identify`: eq. (3)'s parameters from flight logs, as a scenario file (controller_runtime.identify)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controller_runtime.errors import UserError
from controller_runtime.exit_status import ExitStatus


def _identify(args: argparse.Namespace) -> int:
    from controller_runtime.identify.flight_data import DamagedLog
    from controller_runtime.identify.report import identify, plot, report_lines, write_scenario

    names = [n.strip() for n in args.fit.split(",") if n.strip()] if args.fit else None
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: its folder does not exist")
    paths = [Path(p) for p in args.logs]
    try:
        flight, result, validation = identify(paths, names, args.t_from, args.t_to)
    except DamagedLog as exc:
        print(f"acv identify: {exc}", file=sys.stderr)
        return ExitStatus.DAMAGED_LOG
    print("\n".join(report_lines(flight, result, validation)))
    write_scenario(out, flight, result, paths)
    print(f"scenario: {out.resolve()} (acv sim --config {out})")
    if args.plot:
        print(f"figure: {plot(Path(args.plot), validation).resolve()}")
    return ExitStatus.OK


def add(sub) -> None:
    from controller_runtime.cli import options as opt

    p = opt.command(sub, "identify", "fit the plant's parameters of eq. (3) to flight logs, as a scenario file",
                    "Reads the commands sent and the state measured of acv sim, hil or sitl logs (fly the built-in "
                    "scenario identify), prints each parameter with its 95 % interval and a held-out validation, "
                    "and writes a scenario every command takes.",
                    "acv identify logs/identify.mcap --out craft.toml --plot logs/identify")
    p.add_argument("logs", nargs="+", help="MCAP logs of acv sim, acv hil or acv sitl (the commands and the state)")
    p.add_argument("--fit", help="parameters to fit, comma-separated (default m,J,d_u,d_v,d_r,d_us,d_vs,d_rs; "
                                 "b_f and a held: eq. (3) holds the rest only over them)")
    p.add_argument("--from", dest="t_from", type=float, help="use the ticks from this time [s]")
    p.add_argument("--to", dest="t_to", type=float, help="use the ticks up to this time [s]")
    p.add_argument("--out", required=True, help="the fitted scenario file (TOML)")
    p.add_argument("--plot", metavar="DIR", help="a figure of the held-out windows, measured against predicted")
    p.set_defaults(func=_identify)
