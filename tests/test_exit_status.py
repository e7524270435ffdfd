"""The exit-status enum every command returns through (controller_runtime/exit_status.py): each
member says what it means (the documentation's generated table), and each run's status word maps
to a member."""

from __future__ import annotations

from controller_runtime.exit_status import MEANING, RUN_STATUS, ExitStatus
from controller_runtime.exit_status import markdown as exit_markdown
from controller_runtime.runtime import EXIT_CODES as SIM_EXIT_CODES
from hil.bridge.bridge import EXIT_CODES as HIL_EXIT_CODES


def test_every_exit_status_says_what_it_means_and_where():
    assert set(MEANING) == set(ExitStatus)
    assert all(meaning and commands for meaning, commands in MEANING.values())
    page = exit_markdown()
    for status in ExitStatus:  # one row each on the generated page
        assert page.count(f"\n| {int(status)} | `{status.name}` |") == 1, status


def test_every_run_status_is_a_member():
    assert set(SIM_EXIT_CODES.values()) | set(HIL_EXIT_CODES.values()) <= set(ExitStatus)
    assert set(SIM_EXIT_CODES) | set(HIL_EXIT_CODES) <= set(RUN_STATUS)
    assert all(isinstance(code, ExitStatus) for code in RUN_STATUS.values())
