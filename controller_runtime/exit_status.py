"""Every status an `acv` command exits with, in one place: the commands return these members,
the run results map their status words to them, and tests/test_exit_status.py checks the
README's table against this enum, so the two cannot drift."""

from __future__ import annotations

import signal
from enum import IntEnum


class ExitStatus(IntEnum):
    OK = 0  # done (replay: and every check passed)
    FAILED = 1  # a fault in the command itself, or a replay check that differs
    BAD_INPUT = 2  # an option, a scenario key, a file: named; nothing started
    DIVERGED = 3  # the closed loop diverged
    TELEMETRY_LOST = 4  # no fresh telemetry for 5 s, or the bridge itself stalled
    REFUSED = 5  # the vehicle refused, or would not stop the craft if the bridge died
    LOG_FAILED = 6  # the log (or a sweep's journal) could not be written
    MODE_CHANGED = 7  # the vehicle left MANUAL
    DISARMED = 8  # the vehicle disarmed during the run
    FAILSAFE = 9  # the vehicle reported a failsafe
    UNSAFE = 10  # the craft may still be armed: outranks every other status
    DAMAGED_LOG = 11  # acv replay: the log is damaged or truncated
    PLANT_FAILED = 12  # the plant FMU failed: an error status, a non-finite output, a terminate request
    HUNG_UP = 128 + signal.SIGHUP  # 129
    INTERRUPTED = 128 + signal.SIGINT  # 130, Ctrl-C
    BROKEN_PIPE = 128 + signal.SIGPIPE  # 141, the reader of stdout left
    TERMINATED = 128 + signal.SIGTERM  # 143


# how a run ends (its acv.result "status") -> the command's exit status
RUN_STATUS = {"completed": ExitStatus.OK, "failed": ExitStatus.FAILED, "diverged": ExitStatus.DIVERGED,
              "plant_failed": ExitStatus.PLANT_FAILED,
              "telemetry_lost": ExitStatus.TELEMETRY_LOST, "refused": ExitStatus.REFUSED,
              "log_failed": ExitStatus.LOG_FAILED, "mode_changed": ExitStatus.MODE_CHANGED,
              "disarmed": ExitStatus.DISARMED, "failsafe": ExitStatus.FAILSAFE, "unsafe": ExitStatus.UNSAFE,
              "interrupted": ExitStatus.INTERRUPTED, "terminated": ExitStatus.TERMINATED,
              "hung_up": ExitStatus.HUNG_UP}
