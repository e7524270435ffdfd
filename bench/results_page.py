"""A bench's results page: with `--write-page` on its command line, a bench prints as always and
writes what it printed to docs/results/<name>.md, under the date, the git revision, the machine
and the exact command, so rerunning that command regenerates the page.

    if __name__ == "__main__":
        with results_page("fmu_step", "The plant FMU's cost per tick"):
            main()
"""

from __future__ import annotations

import contextlib
import datetime
import io
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FLAG = "--write-page"


class _Tee(io.TextIOBase):
    def __init__(self, terminal: io.TextIOBase) -> None:
        self.terminal, self.text = terminal, io.StringIO()

    def write(self, s: str) -> int:
        self.terminal.write(s)
        return self.text.write(s)

    def flush(self) -> None:
        self.terminal.flush()


@contextlib.contextmanager
def results_page(name: str, title: str) -> Iterator[None]:
    """Run the bench; with --write-page (taken off sys.argv before the bench parses it), write its
    standard output to docs/results/<name>.md when it ends without an exception."""
    write = FLAG in sys.argv
    command = " ".join(["python", os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]])
    if not write:
        yield
        return
    sys.argv.remove(FLAG)
    tee = _Tee(sys.stdout)
    sys.stdout = tee
    started = datetime.datetime.now(datetime.UTC)
    try:
        yield
    except SystemExit as exc:  # `sys.exit(main())`: a page for a bench that succeeded, none for one that failed
        sys.stdout = tee.terminal
        if exc.code in (None, 0):
            _write(name, title, command, started, tee.text.getvalue())
        raise
    finally:
        sys.stdout = tee.terminal
    _write(name, title, command, started, tee.text.getvalue())


def _write(name: str, title: str, command: str, started: datetime.datetime, output: str) -> None:
    path = ROOT / "docs" / "results" / f"{name}.md"
    path.write_text(page(title, command, started, output))
    print(f"wrote {path.relative_to(ROOT)}")


def page(title: str, command: str, started: datetime.datetime, output: str) -> str:
    return "\n".join([
        f"# {title}", "",
        "| | |", "|---|---|",
        f"| command | `{command}` |",
        f"| date | {started:%Y-%m-%d %H:%M} UTC |",
        f"| revision | `{revision()}` |",
        f"| machine | {machine()} |", "",
        "This page is what the command printed; running it again rewrites the page.", "",
        "```text", output.rstrip(), "```", ""])


def revision() -> str:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    rev = git("rev-parse", "--short=10", "HEAD") or "unknown"
    changed = [line for line in git("status", "--porcelain", "--untracked-files=no").splitlines()
               if not line[3:].startswith("docs/results/")]
    return rev + (" with uncommitted changes" if changed else "")


def machine() -> str:
    model = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (f"{model or platform.machine()}, {cpus} CPUs, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}")
