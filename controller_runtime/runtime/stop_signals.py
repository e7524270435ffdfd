"""SIGINT (Ctrl-C), SIGTERM (`kill`, systemd, `docker stop`) and SIGHUP (a closed terminal or SSH
session) end every command the same way: the first one raises `StopRequested` (a
KeyboardInterrupt, so every Ctrl-C path handles it) in the main thread; later ones are noted and
never raise again, so a second signal cannot break into the shut-down (neutral, release, disarm,
log finished) that the first one started. Exit status 128 + the signal's number, as a shell
reports a process killed by it: 130, 143, 129.

After SIGHUP the terminal is gone: standard output and error are pointed at /dev/null when they
were a terminal, so the summary printed at the end cannot fail on a dead tty (the log holds it)."""

from __future__ import annotations

import contextlib
import os
import signal
import stat

from controller_runtime.exit_status import ExitStatus

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_STATUS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated", signal.SIGHUP: "hung_up"}
_WORDS = {signal.SIGINT: "interrupted by the user (Ctrl-C)", signal.SIGTERM: "terminated (SIGTERM)",
          signal.SIGHUP: "hung up (SIGHUP: the terminal or session closed)"}


class StopRequested(KeyboardInterrupt):
    """A stop signal arrived: end the run as on Ctrl-C."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(_WORDS.get(signum, f"signal {signum}"))
        self.signum = signum

    @property
    def status(self) -> str:
        """interrupted, terminated or hung_up."""
        return _STATUS.get(self.signum, "interrupted")

    @property
    def description(self) -> str:
        return _WORDS.get(self.signum, f"stopped by signal {self.signum}")

    @property
    def exit_code(self) -> ExitStatus:
        return ExitStatus(128 + int(self.signum))


_received: list[int] = []  # the stop signals that arrived, in order


_deferring: list[bool] = []  # inside deferred(): a first signal is held, not raised
_held: list[int] = []


def _handler(signum: int, _frame) -> None:
    first = not _received
    _received.append(signum)
    if signum == signal.SIGHUP:
        _detach_from_dead_terminal()
    if first and _deferring:
        _held.append(signum)
    elif first:
        raise StopRequested(signum)


def _detach_from_dead_terminal() -> None:
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        for fd in (1, 2):
            try:
                is_tty = stat.S_ISCHR(os.fstat(fd).st_mode) and os.isatty(fd)
            except OSError:
                is_tty = True  # gone already
            if is_tty:
                os.dup2(devnull, fd)
        os.close(devnull)


def install() -> None:
    """Route the three stop signals to StopRequested (main thread, once per process)."""
    _received.clear()
    _held.clear()
    for sig in STOP_SIGNALS:
        signal.signal(sig, _handler)


def ignore_in_helper() -> None:
    """For a helper process (log writer, physics backend): its parent decides when it ends, and
    tells it; a signal to the whole process group must not cut it off mid-write."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


def received() -> int | None:
    """The first stop signal of this process, if any."""
    return _received[0] if _received else None


def stop_of(exc: BaseException) -> StopRequested:
    """A KeyboardInterrupt as a StopRequested (Python's own SIGINT handler raises the plain one)."""
    return exc if isinstance(exc, StopRequested) else StopRequested(received() or signal.SIGINT)


def forward_to(pid: int) -> None:
    """Send the first stop signal received on to a child (a re-run of this command elsewhere)."""
    signum = received()
    if signum is not None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signum)


TERMINAL_SIGNALS = (signal.SIGINT, signal.SIGHUP)  # what a terminal sends to its whole process group


def ignore_terminal_signals() -> None:
    """For a pool worker that its parent shuts down itself (Dask's, through its nanny, which ends
    it with SIGTERM): Ctrl-C and a closed terminal reach the whole group, and must not print a
    worker's traceback or kill it before the parent has the rows it holds."""
    for sig in TERMINAL_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


@contextlib.contextmanager
def spared_helpers():
    """Helper processes started inside (multiprocessing's resource tracker) ignore SIGINT and
    SIGHUP, which they inherit over exec: the tracker ignores SIGINT and SIGTERM itself but not
    SIGHUP, and killed by it leaves its semaphores in /dev/shm. The signals are blocked in this
    thread meanwhile, so one that arrives is delivered after the window, not lost."""
    from multiprocessing import resource_tracker

    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, TERMINAL_SIGNALS)
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in TERMINAL_SIGNALS}
    try:
        resource_tracker.ensure_running()
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)


@contextlib.contextmanager
def deferred():
    """A first stop signal that arrives inside is held and raised at the end, after the block has
    run (a table's last write, which a Ctrl-C must not cut short). Python runs handlers in the
    main thread whichever thread the kernel picks, so this is a flag, not a signal mask."""
    _deferring.append(True)
    try:
        yield
    finally:
        _deferring.pop()
    if _held and not _deferring:
        signum = _held.pop()
        raise StopRequested(signum)
