"""`acv export ssp` and `acv export container`: the closed loop for other FMI masters."""

from __future__ import annotations

import argparse
from pathlib import Path

from controller_runtime.cli import options as opt
from controller_runtime.errors import UserError
from controller_runtime.exit_status import ExitStatus


def _scenario(args: argparse.Namespace):
    from controller_runtime.scenario import load_scenario

    return load_scenario(args.scenario, args.config)


def _target(text: str, suffix: str) -> Path:
    out = Path(text)
    if out.suffix.lower() != suffix:
        raise UserError(f"--out {out} must end in {suffix}")
    if out.is_dir():
        raise UserError(f"--out {out} is a directory")
    return out


def _ssp(args: argparse.Namespace) -> int:
    from controller_runtime.export.ssp import write_ssp

    print(write_ssp(_scenario(args), _target(args.out, ".ssp")))
    return ExitStatus.OK


def _container(args: argparse.Namespace) -> int:
    from controller_runtime.export.container import write_container

    print(write_container(_scenario(args), _target(args.out, ".fmu")))
    return ExitStatus.OK


def add(sub) -> None:
    export = opt.command(sub, "export", "write a scenario's closed loop for other FMI tools",
                         "The controller FMU and the plant FMU connected: as an SSP file, or as one container FMU.",
                         "acv export ssp --scenario paper_circle --out loop.ssp",
                         "acv export container --scenario paper --out loop.fmu")
    export_sub = export.add_subparsers(dest="export_command", required=True)
    ssp = opt.command(export_sub, "ssp", "the closed loop as an SSP: both FMUs (FMI 2), connections, parameters",
                      "Writes SystemStructure.ssd, the plant and controller FMUs and the scenario's plant parameters "
                      "(an SSV) into one .ssp, the control period as the step; FMPy's SSP master runs it.",
                      "acv export ssp --scenario paper_circle --out loop.ssp")
    container = opt.command(export_sub, "container", "the closed loop as one FMI 3 co-simulation FMU",
                            "Packs the plant FMU and the controller FMU with FMPy's container into one FMU that "
                            "steps them in the runtime's order, the control period as its step; any FMI importer "
                            "runs it.",
                            "acv export container --scenario paper --out loop.fmu")
    for parser, func in ((ssp, _ssp), (container, _container)):
        parser.add_argument("--scenario", default="paper", help="built-in scenario (paper, paper_circle, ...)")
        parser.add_argument("--config", help="scenario TOML file (instead of --scenario)")
        parser.add_argument("--out", required=True, help="the file to write")
        parser.set_defaults(func=func)
