"""Processes that die with the one that started them (Linux's PR_SET_PDEATHSIG): what keeps `acv
sitl` from leaving an armed autopilot, its physics or its folders behind when it is killed
without a chance to stop (SIGKILL, the OOM killer). A started program gets it through util-linux's
`setpriv --pdeathsig` (set between fork and exec, kept across exec: no code of ours runs in a
forked child of a threaded process); a forked Python child sets it first thing, through a libc
handle opened before the fork."""

from __future__ import annotations

import ctypes
import shutil
import signal

PR_SET_PDEATHSIG = 1

try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):  # not Linux
    _prctl = None


def dying_with_parent(command: list[str], signum: signal.Signals = signal.SIGKILL) -> list[str]:
    """`command`, started so that it gets `signum` when the process that starts it exits."""
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", signum.name.removeprefix("SIG"), "--", *command] if setpriv else command


def die_with_parent(signum: int = signal.SIGKILL) -> None:
    """In a forked child: `signum` to this process when its parent exits."""
    if _prctl is not None:
        _prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
