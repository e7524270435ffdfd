"""ArduPilot SITL against the plant FMU (../shared/ardupilot-sitl or --ardupilot / ACV_ARDUPILOT):

(1) physics frames per second `acv sitl-physics` sustains against SITL at speedup 1 and higher:
    SITL's own frame rate (SIM_RATE_HZ x speedup) is the ceiling; lockstep holds while the
    achieved rate stays at it, and the highest such speedup is printed;
(2) the bridge's telemetry-to-command latency at the rate Rover grants: `acv hil` flies 20 s and
    the log gives, for every RC_CHANNELS_OVERRIDE sent, the age of the newest LOCAL_POSITION_NED
    received before it (p50, p99).

Runs itself inside a private network namespace (SITL listens on 0.0.0.0); needs root.
usage: python bench/sitl.py [--ardupilot PATH] [--seconds S]
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hil.ardupilot.sitl import default_parm_files, sitl_command
from hil.sitl.netns import run_in_private_netns

ROOT = Path(__file__).resolve().parent.parent
FRAME_RATE = 400  # SIM_RATE_HZ of hovercraft.parm


def _acv(*args: str) -> list[str]:
    return [sys.executable, "-m", "controller_runtime.cli", *args]


def frames_per_second(binary: Path, speedup: float, seconds: float, work: Path) -> float:
    physics = subprocess.Popen(_acv("sitl-physics", "--duration", str(seconds + 8), "--out", str(work / "p.mcap")),
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(2.0)
    sitl = subprocess.Popen(sitl_command(binary, speedup, default_parm_files(binary, [])), cwd=work,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):  # SITL starts its firmware (and its frames) once a client connects
            try:
                client = socket.create_connection(("127.0.0.1", 5760))
                break
            except OSError:
                time.sleep(0.1)
        time.sleep(2.0)  # past the start-up ramp
        before = _frames_counted(work / "p.mcap")
        t0 = time.monotonic()
        time.sleep(seconds)
        n = _frames_counted(work / "p.mcap") - before
        rate = n / (time.monotonic() - t0)
        client.close()
    finally:
        sitl.terminate()
        sitl.wait(timeout=20)
        physics.terminate()
        physics.wait(timeout=30)
    return rate


def _frames_counted(log: Path) -> int:
    """Servo frames in the log so far (the writer flushes every 0.5 s)."""
    from controller_runtime.log.reader import LogStream

    stream = LogStream(log)
    for _ in stream:
        pass
    return stream.counts.get("/sitl/servo", 0)


def latency(binary: Path, seconds: float, work: Path) -> np.ndarray:
    out = work / "hil.mcap"
    run = subprocess.run(_acv("sitl", "--ardupilot", str(binary), "--duration", str(seconds), "--out", str(out)),
                         cwd=ROOT, capture_output=True, text=True, timeout=seconds + 180)
    if run.returncode != 0:
        raise SystemExit(f"acv sitl failed:\n{run.stdout}\n{run.stderr}")
    from controller_runtime.log import mavlink_frames
    from controller_runtime.log.reader import read_run
    from hil.mavlink.dialect import mavlink

    record = read_run(out)
    rx = [ns for ns, data in record.messages["/mavlink/rx"]
          if mavlink_frames.decode(data)[0] == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED]
    tx = [ns for ns, data in record.messages["/mavlink/tx"]
          if mavlink_frames.decode(data)[0] == mavlink.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE]
    rx_times = np.array(rx)
    ages = []
    for ns in tx[50:]:
        i = np.searchsorted(rx_times, ns) - 1
        if i >= 0:
            ages.append((ns - rx_times[i]) / 1e6)
    return np.array(ages)


def inner(args: argparse.Namespace) -> None:
    binary = Path(args.ardupilot).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        print(f"(1) physics frames per second against SITL ({FRAME_RATE} Hz frames x speedup)")
        print(f"    {'speedup':>8}{'ceiling':>10}{'achieved':>10}{'of ceiling':>12}")
        best = 1
        for speedup in (1, 5, 10, 20, 40):
            rate = frames_per_second(binary, speedup, args.seconds, work)
            ceiling = FRAME_RATE * speedup
            print(f"    {speedup:>8}{ceiling:>10}{rate:>10.0f}{100 * rate / ceiling:>11.1f}%", flush=True)
            if rate >= 0.95 * ceiling:
                best = speedup
        print(f"    highest speedup kept at SITL's own frame rate: {best}")
        ages = latency(binary, 20.0, work)
        print("(2) telemetry-to-command latency of acv hil at 50 Hz (Rover grants 50 Hz with SCHED_LOOP_RATE 100)")
        print(f"    {ages.size} commands: p50 {np.percentile(ages, 50):.2f} ms, p99 {np.percentile(ages, 99):.2f} ms, "
              f"max {ages.max():.2f} ms (includes the wait for the next 20 ms control tick)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ardupilot", default=os.environ.get("ACV_ARDUPILOT",
                                                             str(ROOT.parent / "shared/ardupilot-sitl/ardurover")))
    parser.add_argument("--seconds", type=float, default=5.0, help="measuring window per speedup")
    parser.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inner:
        inner(args)
        return
    sys.exit(run_in_private_netns([sys.executable, __file__, "--inner", "--ardupilot", args.ardupilot,
                                   "--seconds", str(args.seconds)]))


if __name__ == "__main__":
    from results_page import results_page

    with results_page("sitl", "ArduPilot SITL's physics frame rate and the bridge's latency"):
        main()
