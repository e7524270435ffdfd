"""Every kind of acv log read by Foxglove's own TypeScript libraries (tests/js/read_log.mjs:
@mcap/core with CRCs checked, each schema parsed as the Foxglove app's channel parser does:
protobufjs for the foxglove.* channels, @foxglove/rosmsg + rosmsg2-serialization for CDR), and
compared with what the log holds. Skipped, with the reason, where Node.js or the packages are
missing (`make test` installs them with npm)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess

import pytest
from conftest import ROOT, acv_run

from controller_runtime.log.reader import read_run

NODE_MODULES = ROOT / "tests" / "js" / "node_modules"
REASON = ("no Node.js" if shutil.which("node") is None else None if (NODE_MODULES / "@mcap" / "core").is_dir()
          else "tests/js has no node_modules (npm ci --prefix tests/js)")
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or "")


def foxglove_read(log) -> dict:
    run = subprocess.run(["node", str(ROOT / "tests" / "js" / "read_log.mjs"), str(log)], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    log = tmp_path_factory.mktemp("fox") / "sim.mcap"
    assert acv_run("sim", "--duration", "2", "--out", str(log)).returncode == 0
    return log


def test_foxglove_reads_every_channel_of_a_sim_log(sim_log):
    got = foxglove_read(sim_log)
    ours = read_run(sim_log)
    assert got["footer"]
    assert {t: v["count"] for t, v in got["topics"].items() if v["count"]} == dict(ours.counts)
    assert got["topics"]["/tf"]["schema"] == "foxglove.FrameTransform"
    tick = got["topics"]["/acv/tick"]["first"]
    assert [tick[name] for name in ours.ticks.dtype.names] == [float(ours.ticks[name][0]) for name in
                                                              ours.ticks.dtype.names]
    tf = got["topics"]["/tf"]["first"]
    assert 2 * math.atan2(tf["rotation"]["z"], tf["rotation"]["w"]) == pytest.approx(float(ours.ticks["theta"][0]))
    line = got["topics"]["/acv/reference_path"]["first"]["entities"][0]["lines"][0]
    assert line["type"] == "LINE_STRIP" and len(line["points"]) == 401  # the reference shows in the 3D panel
    assert all(json.loads(v) is not None for meta in got["metadata"].values() for v in meta.values())


def test_foxglove_reads_a_hil_and_a_sitl_physics_log(tmp_path):
    import socket
    import struct
    import time

    from conftest import acv, free_port

    port = free_port()
    physics = acv("sitl-physics", "--listen", f"127.0.0.1:{port}", "--duration", "4", "--out", str(tmp_path / "s.mcap"))
    sitl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sitl.settimeout(0.5)
    n, deadline = 0, time.monotonic() + 15
    while n < 2000 and time.monotonic() < deadline:  # 5 s of SITL frames at 400 Hz
        sitl.sendto(struct.pack("<HHI16H", 18458, 400, n, 1500, 0, 1700, *[0] * 13), ("127.0.0.1", port))
        try:
            sitl.recv(65536)
            n += 1
        except (TimeoutError, ConnectionRefusedError):
            time.sleep(0.1)
    physics.communicate(timeout=30)
    got = foxglove_read(tmp_path / "s.mcap")
    ours = read_run(tmp_path / "s.mcap")
    assert {t: v["count"] for t, v in got["topics"].items() if v["count"]} == dict(ours.counts)
    assert got["topics"]["/sitl/servo"]["first"]["frame_rate"] == 400
    assert ours.counts["/tf"] <= 50 * 5.5  # /tf at most 50 Hz however fast the frames come
    assert any(name.endswith(".fmu") for name in ours.attachments)  # the plant it used
