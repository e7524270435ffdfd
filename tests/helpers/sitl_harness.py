"""Running the real autopilots of ../shared in tests: finding them (ACV_ARDUPILOT / ACV_PX4 or
the shared folder), a private network namespace of their own (they listen on 0.0.0.0), and the
processes started in it, all stopped when the test ends. Tests skip, saying why, where the
binaries or namespaces are missing."""

from __future__ import annotations

import itertools
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HELPERS = Path(__file__).resolve().parent  # the scripts the tests run as processes
SHARED = ROOT.parent / "shared"
_names = itertools.count()


def ardupilot_binary() -> Path | None:
    for candidate in (os.environ.get("ACV_ARDUPILOT"), SHARED / "ardupilot-sitl" / "ardurover"):
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return Path(candidate).resolve()
    return None


def px4_dir() -> Path | None:
    for candidate in (os.environ.get("ACV_PX4"), SHARED / "px4-sitl"):
        if candidate and (Path(candidate) / "bin" / "px4").is_file():
            return Path(candidate).resolve()
    return None


def netns_problem() -> str | None:
    """Why no network namespace can be made here (None: one can)."""
    if not shutil.which("ip") or not shutil.which("unshare"):
        return "no `ip`/`unshare` to make a private network namespace"
    probe = subprocess.run(["unshare", "--net", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"cannot make a network namespace here ({probe.stderr.strip() or probe.returncode}; needs root)"
    return None


class Netns:
    """A named network namespace with loopback up; `popen` starts a process inside it."""

    def __init__(self) -> None:
        self.name = f"acvtest{os.getpid()}x{next(_names)}"
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> Netns:
        subprocess.run(["ip", "netns", "add", self.name], check=True)
        subprocess.run(["ip", "-n", self.name, "link", "set", "lo", "up"], check=True)
        return self

    def popen(self, *cmd: str, **kwargs) -> subprocess.Popen:
        kwargs.setdefault("stdout", subprocess.PIPE)
        kwargs.setdefault("stderr", subprocess.STDOUT)
        proc = subprocess.Popen(["ip", "netns", "exec", self.name, *cmd], start_new_session=True, **kwargs)
        self.procs.append(proc)
        return proc

    def acv(self, *args: str, **kwargs) -> subprocess.Popen:
        return self.popen(sys.executable, "-m", "controller_runtime.cli", *args, cwd=ROOT, text=True, **kwargs)

    def python(self, script: str, *args: str, timeout: float = 180) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", self.name, sys.executable, str(HELPERS / script), *args],
                              cwd=ROOT, capture_output=True, text=True, timeout=timeout)

    def __exit__(self, *exc) -> None:
        for proc in reversed(self.procs):  # the autopilot before its physics, as they must stop
            if proc.poll() is None:
                with _suppress():
                    os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    with _suppress():
                        os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=10)
        subprocess.run(["ip", "netns", "delete", self.name], check=False)


def _suppress():
    import contextlib

    return contextlib.suppress(ProcessLookupError, PermissionError)


def px4_rootfs(work: Path) -> dict[str, str]:
    """A scratch rootfs for PX4 SITL: etc/ linked from the shared folder, bin/ with the px4-*
    command links its start-up script calls (the shared copy holds them as plain files). Nothing
    is ever written into the shared folder. Returns the environment to start `px4 -d` with."""
    shared = px4_dir()
    assert shared is not None
    bin_dir = work / "bin"
    bin_dir.mkdir(parents=True, exist_ok=True)
    (work / "etc").symlink_to(shared / "etc")
    for entry in (shared / "bin").iterdir():
        target = entry if entry.name.endswith(".sh") else shared / "bin" / "px4"  # scripts as they are, commands -> px4
        (bin_dir / entry.name).symlink_to(target)
    return {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "PX4_SIMULATOR": "sihsim",
            "PX4_SIM_MODEL": "sihsim_rover_ackermann"}
