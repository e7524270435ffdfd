"""Shared fixtures and helpers: the FMUs (built from source once per session when missing or
stale), the `acv` command as a process, free ports, and readers of what logs and commands
print, so every test reads them the same way."""

from __future__ import annotations

import asyncio
import json
import os
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.records import Schema

from fmu_plant.build import ensure_fmu

ROOT = Path(__file__).resolve().parent.parent
COUNTER = re.compile(r"([a-z ]+?) (\d+)")
# The virtual craft's disk cache (control.virtual_craft) in the checkout's build/, not the user's
# home: shared by the suite's workers and the acv processes its tests start.
os.environ.setdefault("ACV_CACHE_DIR", str(ROOT / "build" / "cache"))


@pytest.fixture(scope="session")
def fmu3() -> Path:
    return ensure_fmu(3)


@pytest.fixture(scope="session")
def fmu2() -> Path:
    return ensure_fmu(2)


@pytest.fixture(scope="session", params=[2, 3], ids=["fmi2", "fmi3"])
def fmu_any(request) -> Path:
    return ensure_fmu(request.param)


def acv(*args: str, **kwargs) -> subprocess.Popen:
    """`acv ARGS` as its own process, with stdout and stderr captured as text."""
    return subprocess.Popen([sys.executable, "-m", "controller_runtime.cli", *args], cwd=kwargs.pop("cwd", ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def fly_plant(plant, inputs, n: int, dt: float) -> np.ndarray:
    """The states (x..r) of an open PlantFMU at k*dt, k = 0..n, inputs(k*dt) held over each step."""
    states = np.empty((n + 1, 6))
    states[0] = list(plant.read_outputs())[:6]
    for k in range(n):
        plant.set_inputs(*inputs(k * dt))
        plant.advance_to((k + 1) * dt)
        states[k + 1] = list(plant.read_outputs())[:6]
    return states


def wait_until_armed(proc: subprocess.Popen) -> None:
    """Read `acv hil`'s stdout until it says it armed (the run is flying from there), however long
    preflight takes on a loaded machine; returns at the end of its output too."""
    for line in proc.stdout:
        if line.strip() == "armed":
            return


def follow_until_armed(proc: subprocess.Popen, timeout: float = 150.0) -> tuple[list[str], threading.Thread]:
    """Read a command's stdout in a thread until it says armed (`timeout` s at most, or until it
    exits); (its lines so far, growing, and the reader, to join once the process has ended)."""
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and "armed\n" not in lines and proc.poll() is None:
        time.sleep(0.2)
    return lines, reader


def acv_run(*args: str, timeout: float = 120, **kwargs) -> subprocess.CompletedProcess:
    """`acv ARGS` run to completion."""
    return subprocess.run([sys.executable, "-m", "controller_runtime.cli", *args], cwd=kwargs.pop("cwd", ROOT),
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def counters(line: str) -> dict[str, int]:
    """`received 12, malformed 0, wrong system id 3` -> {"received": 12, ...} (underscores for blanks)."""
    return {k.strip().replace(" ", "_"): int(v) for k, v in COUNTER.findall(line)}


def log_messages(record, topic: str = "/acv/log") -> list[str]:
    """The text of a log's foxglove.Log events, decoded with the log's own protobuf schema."""
    from mcap_protobuf.decoder import DecoderFactory

    name, encoding, data, message_encoding = record.topics[topic]
    decode = DecoderFactory().decoder_for(message_encoding, Schema(id=0, name=name, encoding=encoding, data=data))
    return [decode(payload).message for _, payload in record.messages.get(topic, [])]


def mavlink_frames(record, topic: str) -> list:
    """The frames of /mavlink/rx or /mavlink/tx decoded by pymavlink's own parser."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = []
    for _, payload in record.messages.get(topic, []):
        n = int.from_bytes(payload[12:16], "little")
        out += parser.parse_buffer(payload[16:16 + n]) or []
    return out


async def _foxglove_client(port: int, proc, n: int) -> tuple[dict, list[bytes], list[bool]]:
    """Subscribe to /acv/tick on ws://127.0.0.1:port; (channels advertised until the n-th payload,
    n payloads, whether `proc` still ran when each came)."""
    import websockets

    for _ in range(2400):
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"])
            break
        except (OSError, EOFError, websockets.exceptions.WebSocketException):  # not up yet (or not inside)
            await asyncio.sleep(0.05)
    channels: dict = {}
    while "/acv/tick" not in channels:
        msg = json.loads(await ws.recv())
        if msg["op"] == "advertise":
            channels.update({c["topic"]: c for c in msg["channels"]})
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId":
                                                                    channels["/acv/tick"]["id"]}]}))
    payloads, running = [], []
    while len(payloads) < n:
        msg = await asyncio.wait_for(ws.recv(), 60)
        if isinstance(msg, str):  # the server advertises each channel as it is made: a client that
            msg = json.loads(msg)  # came between two of them hears of the rest later
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        elif msg[0] == 1:  # message data: op, subscription, log time, payload
            sub, _ = struct.unpack_from("<IQ", msg, 1)
            assert sub == 7
            payloads.append(msg[13:])
            running.append(proc.poll() is None)
    await ws.close()
    return channels, payloads, running


def foxglove_ticks(port: int, proc, n: int, timeout: float = 60) -> tuple[dict, list[bytes], list[bool]]:
    """A Foxglove WebSocket client (the `websockets` package speaking foxglove.sdk.v1, not our
    code) on ws://127.0.0.1:port: subscribe to /acv/tick and take n of its payloads."""
    return asyncio.run(asyncio.wait_for(_foxglove_client(port, proc, n), timeout))


def read_if_ready(path: Path):
    """The log as read_run reads it, or None while it is not written far enough."""
    from controller_runtime.errors import UserError
    from controller_runtime.log.reader import read_run

    try:
        return read_run(path)
    except UserError:  # not written far enough yet
        return None


def wait_for_ticks(path: Path, ticks: int = 200, timeout: float = 30.0) -> None:
    """Until the log's flushed chunks hold `ticks` ticks (the loop is running)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        record = read_if_ready(path) if path.exists() else None
        if record is not None and record.ticks.size >= ticks:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} never held {ticks} ticks")


# Tests over 5 s in a fresh-clone run on 2 CPUs (their fixtures' setup counted), marked `slow` here in
# one list (`make test-fast` leaves them out); whole modules where most of their tests are.
SLOW_MODULES = {"test_identify.py", "test_nmpc.py", "test_optimal_bound.py", "test_replay.py", "test_stop_signals.py",
                "test_sweep.py", "test_sweep_attacks.py", "test_vehicle_controller.py", "test_vehicle_sim.py"}
SLOW_TESTS = {
    "test_bounded_memory.py::test_sim_and_replay_peak_memory_does_not_grow_with_the_run",
    "test_fmu.py::test_model_exchange_with_fmpy_cvode_matches_independent_solution",
    "test_foxglove_readers.py::test_foxglove_reads_a_hil_and_a_sitl_physics_log",
    "test_link_emulator.py::test_a_rate_cap_holds_the_bytes_a_second",
    "test_listener_fuzz.py::test_acv_hil_survives_a_fuzz_in_flight_and_completes",
    "test_live_view.py::test_a_foxglove_client_watches_a_realtime_run_live",
    "test_log_destinations.py::test_a_second_run_on_the_same_out_is_refused_while_the_first_writes",
    "test_px4_physics.py::test_a_log_of_two_connections_is_described_as_two_runs_of_the_clock",
    "test_readme_tour.py::test_the_tour_runs_as_written",
    "test_sim_log.py::test_the_flown_path_is_drawn_at_least_every_2_s_in_bounded_memory",
    "test_sitl_physics.py::test_bad_packets_are_refused_and_counted",
    "test_sitl_physics.py::test_acv_sitl_physics_command_answers_and_logs",
    "test_sweep_sensitivity.py::test_a_sweep_with_an_analysis_table_writes_indices_and_an_unused_key_explains_nothing",
    "test_virtual_craft.py::test_the_virtual_craft_flies_the_figure_eight_and_is_consistent",
    "test_virtual_craft.py::test_the_bridge_checks_the_vehicle_while_the_virtual_craft_is_computed_and_a_second_flight_reads_it",
}


# The longest modules of a whole-suite run on 2 CPUs [s], run first: `make test` hands each module to
# one worker, so a long one collected late ends the suite alone (longest first, the rest as collected).
LONG_MODULES = {"test_ardupilot_sitl.py": 237, "test_hil_bridge.py": 177, "test_identify_sitl.py": 127,
                "test_px4_sitl.py": 126, "test_identify.py": 110, "test_stop_signals.py": 100}


def pytest_collection_modifyitems(items) -> None:
    for item in items:
        name = f"{item.path.name}::{item.originalname}"
        if item.path.name in SLOW_MODULES or name in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
    items.sort(key=lambda item: -LONG_MODULES.get(item.path.name, 0))  # stable: each module's order kept
