"""Every command of the README's ten-minute tour is run by a test. Those that need no autopilot run
here, in the tour's order, in a scratch folder, with the tour's long runs made short (the realtime
run 3 s, the sweep 12 runs). Those that boot SITL or need a craft's serial port are flown by the
SITL and serial tests; for each, the test named below must run that command with every option
the tour gives it (values such as durations and ports may differ)."""

from __future__ import annotations

import ast
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

README = ROOT / "README.md"

# tour command (its first words) -> the test module and function (or fixture) that runs it, and
# the options it may leave out, with the reason
ELSEWHERE = {
    "acv replay logs/paper.mcap --foxglove": (
        "test_replay.py", "test_foxglove_websocket_client_subscribes_and_receives_ticks", {}),
    "acv sitl --duration 60 --out": ("test_ardupilot_sitl.py", "test_acv_sitl_flies_in_one_command", {}),
    "acv sitl --autopilot px4": ("test_px4_sitl.py", "px4_flight", {}),
    "acv hil --connect /dev/ttyUSB0 --baud 57600 --autopilot ardupilot --duration 3 --dry-run": (
        "test_hil_bridge.py", "test_dry_run_sends_nothing", {"--baud": "the dry run is tested over UDP; the serial "
                                                            "link and its baud rate are the next command's test"}),
    "acv hil --connect /dev/ttyUSB0 --baud 57600 --autopilot ardupilot --scenario vehicle": (
        "test_serial_link.py", "test_acv_hil_flies_real_ardupilot_over_a_57600_baud_serial_link", {}),
}
SHORTER = {"--duration 20": "--duration 3"}


def tour_commands() -> list[str]:
    text = README.read_text()
    tour = text[text.index("## A ten-minute tour"):]
    tour = tour[:tour.index("\n## ", 5)]
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", tour, flags=re.S):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if line:
                commands.append(line)
    return commands


def _elsewhere(command: str) -> tuple[str, str, dict[str, str]] | None:
    return next((where for prefix, where in ELSEWHERE.items() if command.startswith(prefix)), None)


def test_the_tour_has_the_commands_a_newcomer_runs():
    programs = {" ".join(c.split()[:2]) for c in tour_commands()}
    assert {"acv sim", "acv replay", "acv sweep", "acv sitl", "acv hil"} <= programs
    for command in tour_commands():
        assert command.startswith("acv "), command


@pytest.mark.parametrize("command", [c for c in tour_commands() if _elsewhere(c)])
def test_each_command_of_the_tour_that_flies_an_autopilot_is_flown_by_a_test(command):
    module, function, may_lack = _elsewhere(command)
    source = (ROOT / "tests" / module).read_text()
    node = next((n for n in ast.walk(ast.parse(source)) if isinstance(n, ast.FunctionDef) and n.name == function),
                None)
    assert node is not None, f"{module} has no {function}"
    body = ast.get_source_segment(source, node)
    words = command.split()
    assert f'"{words[1]}"' in body, f"{function} does not run acv {words[1]}"
    for option in (w for w in words if w.startswith("--")):
        if option not in may_lack:
            assert f'"{option}"' in body, f"{function} runs acv {words[1]} without {option}"


def test_the_tour_runs_as_written(tmp_path):
    """The commands without an autopilot, in order, where a newcomer runs them (paths under logs/)."""
    (tmp_path / "docs" / "sweeps").mkdir(parents=True)
    sweep = (ROOT / "docs" / "sweeps" / "fixed_time.toml").read_text()
    (tmp_path / "docs" / "sweeps" / "fixed_time.toml").write_text(sweep.replace("runs = 2000", "runs = 12"))
    ran = []
    for command in tour_commands():
        if _elsewhere(command):
            continue
        for long, short in SHORTER.items():
            command = command.replace(long, short)
        argv = shlex.split(command)
        result = subprocess.run([sys.executable, "-m", "controller_runtime.cli", *argv[1:]], cwd=tmp_path,
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, f"{command}\n{result.stdout}\n{result.stderr}"
        assert "Traceback" not in result.stderr, result.stderr
        ran.append(command)
    assert len(ran) >= 6, ran
    assert (tmp_path / "logs" / "paper.mcap").is_file()
    assert sorted(p.name for p in (tmp_path / "logs" / "paper").glob("*.png"))  # the paper's figures
    assert (tmp_path / "logs" / "paper-csv" / "ticks.csv").is_file()
    assert any(Path(tmp_path / "logs" / "sweep").iterdir())
