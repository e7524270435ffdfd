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
import os
import platform
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FLAG = "--write-page"


class _FdTee:
    """Standard output at the file-descriptor level, so a bench's child processes (one that
    reruns itself in a network namespace) are captured too: what reaches fd 1 still reaches the
    terminal, and is kept."""

    def __init__(self) -> None:
        sys.stdout.flush()
        self.saved = os.dup(1)
        read, write = os.pipe()
        os.dup2(write, 1)
        os.close(write)
        self.chunks: list[bytes] = []
        self.thread = threading.Thread(target=self._copy, args=(read,), daemon=True)
        self.thread.start()

    def _copy(self, read: int) -> None:
        while chunk := os.read(read, 65536):
            os.write(self.saved, chunk)
            self.chunks.append(chunk)
        os.close(read)

    def stop(self) -> str:
        sys.stdout.flush()
        os.dup2(self.saved, 1)  # the pipe's last writer closed: the copier sees its end
        self.thread.join(10.0)
        os.close(self.saved)
        return b"".join(self.chunks).decode(errors="replace")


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
    tee = _FdTee()
    started = datetime.datetime.now(datetime.UTC)
    try:
        yield
    except SystemExit as exc:  # `sys.exit(main())`: a page for a bench that succeeded, none for one that failed
        output = tee.stop()
        if exc.code in (None, 0):
            _write(name, title, command, started, output)
        raise
    except BaseException:
        tee.stop()
        raise
    _write(name, title, command, started, tee.stop())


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
               if not line[3:].startswith("docs/") and not line[3:].endswith((".md", "mkdocs.yml"))]  # code only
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
