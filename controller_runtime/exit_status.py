"""Every status an `acv` command exits with, in one place: the commands return these members,
the run results map their status words to them, and MEANING says what each means to a user:
docs/generate_reference.py writes the documentation's exit-status page from it
(tests/test_docs_site.py checks the page), so the two cannot drift."""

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


# what each status tells a user, and which commands give it: the documentation's table
MEANING: dict[ExitStatus, tuple[str, str]] = {
    ExitStatus.OK: ("done (replay: and every check passed)", "all"),
    ExitStatus.FAILED: (
        "`fmu build`: the compiler failed (its last lines are shown); `replay --verify/--resimulate`: a command or a "
        "position differs (named: tick, field, both values); `sim`: a fault in the loop itself (the exception and "
        "where it was raised named; the log is finished); `hil`/`sitl`: a fault in the bridge itself (named; the "
        "craft is still left neutral, released and disarmed)", "fmu build, replay, sim, hil, sitl"),
    ExitStatus.BAD_INPUT: (
        "bad input: an option, a scenario key, a file, a log that is no MCAP, an unwritable or busy `--out`; the "
        "message names it; nothing is started or written", "all"),
    ExitStatus.DIVERGED: ("the closed loop diverged (tick and signal named; the log up to there is finished)", "sim"),
    ExitStatus.TELEMETRY_LOST: (
        "telemetry lost for 5 s in flight, or the bridge itself stalled longer than `--telemetry-timeout` (neutral "
        "is sent, overrides released)", "hil, sitl"),
    ExitStatus.REFUSED: (
        "refused before flying: the vehicle did not arm, refused MANUAL, never got ready, sends telemetry too "
        "slowly, ignores our system id, or its autopilot would not stop the craft if `acv hil` died (the failsafe "
        "parameter named)", "hil, sitl"),
    ExitStatus.LOG_FAILED: (
        "the log could not be written (disk full, file system gone): the run stops, what reached the disk is kept "
        "and `acv replay` reads it; `sweep`: its journal or table could not be written, every journaled row is "
        "kept", "sim, hil, sitl, sitl-physics, sweep"),
    ExitStatus.MODE_CHANGED: ("the vehicle left MANUAL during the run", "hil, sitl"),
    ExitStatus.DISARMED: ("the vehicle disarmed itself during the run", "hil, sitl"),
    ExitStatus.FAILSAFE: ("the vehicle reported a failsafe during the run", "hil, sitl"),
    ExitStatus.UNSAFE: (
        "**the craft may still be armed**: the shut-down sent DISARM again and again and no HEARTBEAT from the "
        "vehicle said disarmed within 6 s (the vehicle or the link is gone, or it refuses); outranks every other "
        "status, and the message names what ended the run", "hil, sitl"),
    ExitStatus.DAMAGED_LOG: (
        "the log is damaged or truncated (a chunk, attachment, the data section or the summary failing its CRC, "
        "chunks moved or duplicated, message counts that disagree with the summary, no footer, bytes after its "
        "end, metadata no acv run writes): what could be recovered is used and printed; `--verify` and "
        "`--resimulate` stop at the first gap instead of reporting a false divergence; 10 alone outranks it",
        "replay (every mode), identify"),
    ExitStatus.PLANT_FAILED: (
        "the plant FMU failed: an error status from one of its calls, an output that is not finite, or a request "
        "to terminate; its own log message is shown and the log up to there is finished", "sim, sweep (a row's "
        "status)"),
    ExitStatus.HUNG_UP: ("SIGHUP (a closed terminal or SSH session): stopped as for SIGINT", "all"),
    ExitStatus.INTERRUPTED: (
        "SIGINT (Ctrl-C), to the process or its whole group: the log is finished, the craft neutral, released and "
        "disarmed (confirmed, else 10), helper processes gone, nothing left in /dev/shm; a second signal never "
        "interrupts that shut-down. `acv vehicle`, `acv sitl-physics` and `acv px4-physics`, servers whose normal "
        "end is a signal, exit 0 after the same orderly stop", "all"),
    ExitStatus.BROKEN_PIPE: (
        "the reader of standard output went away (`acv sim` piped into `head`): the run and its log are complete, as a "
        "shell reports SIGPIPE", "all"),
    ExitStatus.TERMINATED: ("SIGTERM (`kill`, systemd, `docker stop`): stopped as for SIGINT", "all"),
}


def markdown() -> str:
    """The exit-status page: one row per member, in the order of the numbers."""
    rows = [f"| {int(s)} | `{s.name}` | {MEANING[s][0]} | {MEANING[s][1]} |" for s in sorted(ExitStatus)]
    return "\n".join([
        "# Exit statuses", "",
        "Every `acv` command ends with one of these statuses. This page is generated from the enum the commands "
        "return through (`controller_runtime/exit_status.py`): `python docs/generate_reference.py` writes it.", "",
        "| status | name | meaning | commands |", "|---|---|---|---|", *rows]) + "\n"
