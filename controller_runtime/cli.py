"""The ``acv`` command: ``acv fmu build``, ``acv sim``, and the commands later work adds."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controller_runtime.errors import UserError


def _fmu_build(args: argparse.Namespace) -> int:
    from fmu_plant.build import FmuBuildError, build_fmu

    versions = [args.fmi] if args.fmi else [3, 2]
    for version in versions:
        try:
            path, rebuilt = build_fmu(version, Path(args.out) if args.out else None, force=args.force)
        except FmuBuildError as exc:
            print(f"acv fmu build: {exc}", file=sys.stderr)
            return 1
        print(path if rebuilt else f"{path} (up to date)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="acv", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    fmu = sub.add_parser("fmu", help="the hovercraft plant FMU")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True)
    build = fmu_sub.add_parser("build", help="compile and pack the FMU from its C sources")
    build.add_argument("--fmi", type=int, choices=(2, 3), help="FMI version (default: both)")
    build.add_argument("--out", help="output directory (default: build/fmu of the checkout)")
    build.add_argument("--force", action="store_true", help="rebuild even when the sources have not changed")
    build.set_defaults(func=_fmu_build)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except UserError as exc:
        print(f"acv {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
