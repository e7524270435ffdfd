"""The fixed-rate loop of `acv hil`: one executive task that reads the link, watches the vehicle,
runs the closed loop's control tick on fresh telemetry (neutral otherwise) and logs the tick.
A watchdog (faulthandler's own thread, which needs no interpreter) prints where every thread is
when the loop has not come round for WATCHDOG_S: a loop stuck in a call says which call."""

from __future__ import annotations

import faulthandler
import sys
import time

from controller_runtime.errors import DivergenceError
from controller_runtime.log.messages import COMPUTE, DELTA, LATENESS, STALE, THRUST
from controller_runtime.runtime import Executive, Task, WallClock
from hil.bridge.actuator_messages import ActuatorSender

WATCHDOG_S = 3.0  # re-armed at every heartbeat (1 s): two missed beats and more


class RunEnded(Exception):
    """The vehicle ended the run (mode changed, disarmed, failsafe, telemetry lost)."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status


def arm_watchdog(timeout_s: float = WATCHDOG_S) -> bool:
    """Every thread's traceback to stderr unless re-armed or cancelled within timeout_s; False
    where stderr is no file (nothing armed)."""
    try:
        faulthandler.dump_traceback_later(timeout_s, file=sys.__stderr__)
    except (AttributeError, ValueError, OSError, RuntimeError):
        return False
    return True


class BridgeLoop:
    def __init__(self, bridge, sender: ActuatorSender) -> None:
        self.bridge, self.sender = bridge, sender
        cfg = bridge.cfg
        self.dt = 1.0 / cfg.rate
        self.cycles = round(cfg.duration * cfg.rate)
        self.beat_every = max(1, round(cfg.rate))
        self.next_beat = 0  # the cycle from which the next HEARTBEAT is due
        self.stale_since: float | None = None
        self.task = Task("bridge", self.cycle, budget_us=self.dt * 1e6)
        self.executive = Executive(self.dt, [self.task], WallClock(), on_skip=self.on_skip)
        self.skips_logged = 0

    def run(self) -> int:
        self.bridge.log.start_ticks_now()  # the ticks' t = 0 is the loop's start, after the preflight
        try:
            return self.executive.run(self.cycles)
        finally:
            faulthandler.cancel_dump_traceback_later()

    def on_skip(self, k: int, missed: int, late_ns: int) -> None:
        """A late cycle is logged; one later than the telemetry timeout ends the run: the process
        itself was stalled (SIGSTOP, swapping, a starved CPU), so the craft went uncommanded and
        what it does now was decided by nobody."""

        timeout = self.bridge.cfg.telemetry_timeout
        if late_ns > timeout * 1e9:
            raise RunEnded("telemetry_lost", f"cycle {k}: acv hil itself was stalled for {late_ns / 1e9:.2f} s, "
                                             f"longer than --telemetry-timeout {timeout:g} s: the craft went "
                                             "uncommanded; stopped, neutral")
        if self.skips_logged < 1000:
            self.bridge.log.event(k * self.dt, "warning", f"cycle {k} started {late_ns / 1e6:.3f} ms late: {missed} "
                                                           f"period{'s' if missed > 1 else ''} dropped")
        self.skips_logged += 1

    def beat_due(self, k: int) -> bool:
        """Once a second of cycles: our HEARTBEAT, the watchdog re-armed, the log checked. Due from
        a cycle on, not at one: a cycle dropped while the loop was late (on_skip) does not take the
        heartbeat with it, so a loaded machine does not fall silent into the vehicle's failsafe."""
        if k < self.next_beat:
            return False
        self.next_beat = k + self.beat_every
        return True

    def cycle(self, k: int) -> None:

        b, sender, row = self.bridge, self.sender, self.bridge.log.row
        b.link.receive()
        if self.beat_due(k):
            arm_watchdog()
            b.link.heartbeat()
            b.log.check()
        b.watch()
        t = k * self.dt
        state = b.state()
        if state is None:  # stale, absent or implausible telemetry: neutral, and give up if it lasts
            sender.neutral()
            b.stale += 1
            now = time.monotonic()
            if self.stale_since is None:
                self.stale_since = now
                b.log.event(t, "warning", f"tick {k}: no fresh, plausible telemetry (older than "
                                          f"{b.cfg.telemetry_timeout:g} s or out of range): neutral")
            elif now - self.stale_since > b.cfg.abort_after:
                raise RunEnded("telemetry_lost", f"tick {k}: no fresh telemetry for {b.cfg.abort_after:g} s: "
                                                 "stopped, neutral, overrides released")
            thrust = delta = 0.0
            row[:] = b.zero_row
        else:
            self.stale_since = None
            try:
                thrust, delta, d = b.loop.command(k, t, state)  # bounded by the calibration
            except DivergenceError as exc:
                sender.neutral()
                raise RunEnded("failed", f"controller output unusable: {exc}") from None
            sender.send(thrust, delta)
            b.loop.fill_row(row, t, d, thrust, delta)
        row[0] = t
        row[THRUST], row[DELTA] = thrust, delta
        # lateness_us = -1 marks a tick without fresh telemetry: the controller did not run
        row[LATENESS] = STALE if state is None else self.executive.stats.last_lateness_ns * 1e-3
        row[COMPUTE] = self.task.last_compute_ns * 1e-3
        b.log.push()
