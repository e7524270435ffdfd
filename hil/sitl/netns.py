"""A private network namespace for one SITL run. Both autopilots' SITL listen on 0.0.0.0, so
`acv sitl` runs itself again inside a new namespace (`unshare --net`, as root) with loopback up;
where one cannot be made it says why and starts nothing. Every temporary file of the run lives
in one folder (TEMP_ROOT_ENV), removed by the outer process whatever the inner one did."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable
from typing import TypeVar

from controller_runtime.errors import UserError
from controller_runtime.runtime import stop_signals
from hil.bridge.preflight import Refused
from hil.sitl import netns_forward
from hil.sitl.parent_death import dying_with_parent

T = TypeVar("T")

NETNS_ENV = "ACV_SITL_NETNS"
TEMP_ROOT_ENV = "ACV_SITL_TEMP"  # the folder every temporary file of one run in the namespace lives in
TEMP_PARENT_ENV = "ACV_SITL_TEMP_PARENT"  # the pid of the process that made it for its child


def in_private_netns() -> bool:
    return os.environ.get(NETNS_ENV) == "1"


def rerun_in_private_netns(argv: list[str]) -> int:
    """This command again, inside a new network namespace with loopback up; Refused where
    none can be made (no unshare or ip, or not allowed)."""
    return run_in_private_netns([sys.executable, "-m", "controller_runtime.cli", *argv])


def run_in_private_netns(command: list[str]) -> int:
    """`command` inside a new network namespace with loopback up, waited for (a Ctrl-C reaches
    it too: its orderly stop is awaited); its exit status. Refused where none can be made."""
    unshare, ip = shutil.which("unshare"), shutil.which("ip")
    if not unshare or not ip:
        raise Refused("acv sitl runs SITL in a private network namespace (it listens on 0.0.0.0) and needs "
                      "`unshare` and `ip` (util-linux, iproute2) for that; start the three processes by hand instead")
    probe = subprocess.run([unshare, "--net", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        why = probe.stderr.strip() or f"exit status {probe.returncode}"
        raise Refused(f"acv sitl will not start SITL outside a private network namespace (it listens on 0.0.0.0), "
                      f"and none can be made here: {why} (run as root)")
    cmd = [unshare, "--net", "--", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *command]
    # the child gets SIGTERM if we are killed (its orderly stop: neutral, disarmed, the log closed, the folder gone)
    temp = os.environ.get(TEMP_ROOT_ENV) or tempfile.mkdtemp(prefix="acv-sitl-")
    child = subprocess.Popen(dying_with_parent(cmd, signal.SIGTERM), env={**os.environ, NETNS_ENV: "1",
                                                                          TEMP_ROOT_ENV: temp,
                                                                          TEMP_PARENT_ENV: str(os.getpid())})
    try:
        while True:
            try:
                return child.wait()
            except KeyboardInterrupt:  # a terminal's Ctrl-C reached the child too, a `kill` only us: pass it on,
                stop_signals.forward_to(child.pid)  # then wait for the child's orderly stop
                continue
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def run_namespaced(argv: list[str], flight: Callable[[tuple[str, int] | None], T], foxglove: int | None = None,
                   on_live: Callable[[int], None] = lambda port: None) -> int | T:
    """A SITL command in a namespace of its own. Outside one: the run's temporary folder made,
    --foxglove's port carried inside (hil.sitl.netns_forward; `on_live(port)` once it listens)
    and the command run again inside; its exit status. Inside: `flight(live)`, `live` the
    address the log's Foxglove server takes (None without --foxglove); what it returns."""
    inside = in_private_netns()
    root = own_temp_root() if inside else tempfile.mkdtemp(prefix="acv-sitl-")
    if root:  # the inner process removes it too, for an outer one killed without a chance to
        os.environ[TEMP_ROOT_ENV] = tempfile.tempdir = root
    try:
        if not inside:
            if foxglove is not None:
                _carry_live_view(foxglove)
                on_live(foxglove)
            return rerun_in_private_netns(argv)
        live = None
        if foxglove is not None and os.environ.get(netns_forward.ENV):
            netns_forward.inner(os.environ[netns_forward.ENV])
            live = ("127.0.0.1", netns_forward.INNER_PORT)
        return flight(live)
    finally:
        if root:
            shutil.rmtree(root, ignore_errors=True)


def own_temp_root() -> str:
    """Inside a namespace, the run's temporary folder: the one the process that made the namespace
    made for it, or, in a namespace shared by several runs (a bench that flies one after another
    in its own), a folder of its own inside that one: a run removes only what is its own."""
    shared = os.environ.get(TEMP_ROOT_ENV)
    if shared and os.environ.get(TEMP_PARENT_ENV) == str(os.getppid()):
        return shared
    return tempfile.mkdtemp(prefix="acv-sitl-", dir=shared if shared and os.path.isdir(shared) else None)


def _carry_live_view(port: int) -> None:
    """The outer namespace's 127.0.0.1:port joined to the writer's server inside the private one,
    through a Unix socket the child learns by name."""
    path = os.path.join(tempfile.mkdtemp(prefix="acv-foxglove-"), "live.sock")
    os.environ[netns_forward.ENV] = path
    try:
        netns_forward.outer(port, path)
    except OSError as exc:
        raise UserError(f"--foxglove cannot serve on 127.0.0.1:{port}: {exc.strerror or exc}") from None
