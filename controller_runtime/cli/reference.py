"""The command reference page: `acv --help` and each command's help, as the parser prints them
(docs/generate_reference.py writes it to docs/reference/cli.md)."""

from __future__ import annotations

import argparse
import os

WIDTH = 100  # columns of the help text on the page, whatever the terminal that writes it


def markdown() -> str:
    from controller_runtime.cli import build_parser

    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)
    try:
        parser = build_parser()
        out = ["# Command reference", "",
               "What `acv --help` and each command's `--help` print. This page is generated from the parser itself: "
               "`python docs/generate_reference.py` writes it.", "", "## acv", "", "```text",
               parser.format_help().rstrip(), "```", ""]
        for name, sub in _commands(parser):
            out += [f"## acv {name}", "", "```text", sub.format_help().rstrip(), "```", ""]
    finally:
        if previous is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = previous
    return "\n".join(out)


def _commands(parser: argparse.ArgumentParser, prefix: str = "") -> list[tuple[str, argparse.ArgumentParser]]:
    found = []
    for action in parser._actions:  # argparse keeps its subcommands here, and nowhere public
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                full = f"{prefix}{name}"
                found.append((full, sub))
                found += _commands(sub, f"{full} ")
    return found
