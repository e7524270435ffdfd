"""The README's exit-status table against the one enum every command returns through
(controller_runtime/exit_status.py): the same numbers, none missing, none extra; and each run's
status word maps to a member."""

from __future__ import annotations

import re

from conftest import ROOT

from controller_runtime.exit_status import RUN_STATUS, ExitStatus
from controller_runtime.runtime import EXIT_CODES as SIM_EXIT_CODES
from hil.bridge.bridge import EXIT_CODES as HIL_EXIT_CODES


def _readme_statuses() -> list[int]:
    text = (ROOT / "README.md").read_text()
    table = text[text.index("### Exit statuses"):]
    table = table[:table.index("\n\n", table.index("| status |"))]
    numbers = []
    for row in table.splitlines()[3:]:
        first = row.split("|")[1]
        numbers += [int(n) for n in re.findall(r"\d+", first)]
    return numbers


def test_the_readme_table_has_every_exit_status_once():
    numbers = _readme_statuses()
    assert len(numbers) == len(set(numbers)), f"a status twice in the README: {numbers}"
    enum = {int(s) for s in ExitStatus}
    assert set(numbers) == enum, f"README only: {set(numbers) - enum}; enum only: {enum - set(numbers)}"


def test_every_run_status_is_a_member():
    assert set(SIM_EXIT_CODES.values()) | set(HIL_EXIT_CODES.values()) <= set(ExitStatus)
    assert set(SIM_EXIT_CODES) | set(HIL_EXIT_CODES) <= set(RUN_STATUS)
    assert all(isinstance(code, ExitStatus) for code in RUN_STATUS.values())
