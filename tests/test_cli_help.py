"""`acv --help`, each command's help and `acv --version`, as a user reads them: what each command
does and an example of it, every example a command line `acv` parses, and nothing of how the
code is laid out."""

from __future__ import annotations

import argparse
import shlex
import tomllib
from pathlib import Path

import pytest
from conftest import acv_run

from controller_runtime.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """(words, parser) for every command and sub-command."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name), sub
                yield from _commands(sub, (*prefix, name))


COMMANDS = list(_commands(build_parser()))


def test_version_is_the_packages():
    run = acv_run("--version")
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert run.returncode == 0 and run.stdout.strip() == f"acv {version}", run.stdout + run.stderr


def test_the_top_level_help_lists_every_command_for_a_user():
    run = acv_run("--help")
    assert run.returncode == 0
    for words, _ in COMMANDS:
        if len(words) == 1:
            assert f"    {words[0]}" in run.stdout, words
    for internal in ("controller_runtime", "hil.", "issue", "joins"):
        assert internal not in run.stdout, internal


@pytest.mark.parametrize(("words", "parser"), COMMANDS, ids=[" ".join(w) for w, _ in COMMANDS])
def test_each_commands_help_says_what_it_does_and_shows_a_command_acv_parses(words, parser):
    text = parser.format_help()
    assert parser.description and len(parser.description) > 40, words
    examples = [line.strip() for line in text.split("example")[-1].splitlines()[1:] if line.strip()]
    assert examples, f"acv {' '.join(words)} --help shows no example"
    for example in examples:
        argv = shlex.split(example)
        assert argv[0] == "acv" and tuple(argv[1:1 + len(words)]) == words, example
        build_parser().parse_args(argv[1:])  # exits 2 (SystemExit) where an option is wrong
    assert "controller_runtime" not in text and "issue" not in text.lower()
