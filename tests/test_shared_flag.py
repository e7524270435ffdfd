"""hil.sitl.shared_flag: the launchers' stop and ready flags stay usable whatever happens to the
helper process polling them; a multiprocessing.Event does not (its semaphore stays taken by a
helper killed while polling it, and the launcher's set() then waits forever)."""

from __future__ import annotations

import multiprocessing as mp
import os
import random
import signal
import threading
import time

from hil.sitl.shared_flag import SharedFlag


def _poll(flag: SharedFlag, seen: SharedFlag) -> None:
    while not flag.is_set():
        pass
    seen.set()


def test_a_flag_is_set_and_seen_across_a_fork():
    ctx = mp.get_context("fork")
    flag, seen = SharedFlag(ctx), SharedFlag(ctx)
    child = ctx.Process(target=_poll, args=(flag, seen))
    child.start()
    assert not seen.wait(0.2)  # nothing set yet: the child is still polling
    flag.set()
    assert seen.wait(10) and flag.is_set()
    child.join(10)
    assert child.exitcode == 0


def test_setting_it_never_blocks_after_a_poller_is_killed_mid_poll():
    ctx = mp.get_context("fork")
    rng = random.Random(3)
    for _ in range(30):
        flag, seen = SharedFlag(ctx), SharedFlag(ctx)
        child = ctx.Process(target=_poll, args=(flag, seen))
        child.start()
        time.sleep(rng.uniform(0.001, 0.02))  # SIGKILL lands anywhere in its polling
        os.kill(child.pid, signal.SIGKILL)
        child.join(10)
        setter = threading.Thread(target=flag.set, daemon=True)
        setter.start()
        setter.join(2)
        assert not setter.is_alive(), "set() blocked after the poller was killed"
        assert flag.is_set() and flag.wait(0.0)
