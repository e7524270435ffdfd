"""`acv replay`: what a log says (summary), whether it can be trusted (--verify, --resimulate),
and the log again as figures, CSV, a live Foxglove stream, or MAVLink frames on a link."""

from __future__ import annotations

import csv
import json
import math
import time
import tomllib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller_runtime.controller_factory import make_controller
from controller_runtime.errors import UserError
from controller_runtime.log_reader import RunRecord
from controller_runtime.mcap_log import TICK_FIELDS
from controller_runtime.metrics import run_metrics
from controller_runtime.references import make_reference
from controller_runtime.report import summary_lines
from controller_runtime.vehicle_model import ActuatorLimits, VehicleModel

STALE = -1.0  # lateness_us of a HIL tick without fresh telemetry (the controller did not run)
STATE = ("x", "y", "theta", "u", "v", "r")


def _resolved(record: RunRecord) -> dict:
    scenario = record.scenario()
    if not scenario:
        raise UserError(f"{record.path} has no acv.run metadata with a scenario: not an acv log")
    return scenario


def rebuild_controller(record: RunRecord):
    """The controller and reference exactly as the run had them, from the acv.run metadata."""
    s = _resolved(record)
    c = dict(s["controller"])
    dt = c.pop("dt")
    model = VehicleModel(**c.pop("model"))
    limits = ActuatorLimits(**c.pop("limits"))
    return make_controller(c, dt, model, limits), make_reference(dict(s["reference"]))


def is_hil(record: RunRecord) -> bool:
    return "link" in record.metadata.get("acv.run", {})


def mavlink_traffic(record: RunRecord) -> dict[str, Counter]:
    """Message names per direction, decoded from the logged frames' msgid."""
    from hil.mavlink_setup import mavlink

    out = {}
    for topic in ("/mavlink/rx", "/mavlink/tx"):
        counts: Counter = Counter()
        for _, data in record.messages.get(topic, []):
            (msgid,) = np.frombuffer(data[4:8], "<u4")
            cls = mavlink.mavlink_map.get(int(msgid))
            counts[cls.msgname if cls else f"id {int(msgid)}"] += 1
        if counts:
            out[topic] = counts
    return out


def summary(record: RunRecord) -> list[str]:
    meta = record.metadata.get("acv.run", {})
    s = record.scenario()
    t = record.ticks["t"]
    lines = [f"log: {record.path}"]
    if s:
        lines.append(f"scenario: {s.get('name')} ({s.get('description', '')}); controller "
                     f"{s.get('controller', {}).get('type')}; clock {meta.get('clock', '?')}")
    if t.size:
        rate = (t.size - 1) / (t[-1] - t[0]) if t.size > 1 and t[-1] > t[0] else math.nan
        lines.append(f"ticks: {t.size}, t = {t[0]:.3f} .. {t[-1]:.3f} s, {rate:.4g} Hz")
    if record.complete:
        lines.append("file: complete")
    else:
        last = f"{t[-1]:.3f} s" if t.size else "nothing"
        lines.append(f"file: TRUNCATED ({record.error}); recovered {t.size} ticks, up to {last}")
    lines.append("channels:")
    for topic, n in sorted(record.counts.items()):
        name, enc = record.schema_of(topic)
        lines.append(f"  {topic:<22} {n:>8}  {name} ({enc})")
    stale = int(np.sum(record.ticks["lateness_us"] == STALE)) if t.size else 0
    ticks = record.ticks[record.ticks["lateness_us"] != STALE] if t.size else record.ticks
    bound = None
    if s and s.get("controller", {}).get("type") == "fxtsmc":
        from controller_runtime.bounds import theorem3_bound

        controller, _ = rebuild_controller(record)
        bound = theorem3_bound(controller.params)
    lines.append("metrics:")
    lines += summary_lines(run_metrics(ticks), bound)
    if stale:
        lines.append(f"  ticks without fresh telemetry (neutral)  {stale}")
    for topic, counts in mavlink_traffic(record).items():
        lines.append(f"MAVLink {topic.rsplit('/', 1)[1]}: " + ", ".join(f"{k} {v}" for k, v in counts.most_common()))
    return lines


@dataclass
class Divergence:
    tick: int
    t: float
    field: str
    logged: float
    recomputed: float

    def __str__(self) -> str:
        return (f"tick {self.tick} (t = {self.t:.6f} s): {self.field} logged {self.logged!r}, "
                f"recomputed {self.recomputed!r}")


def verify(record: RunRecord) -> tuple[int, Divergence | None]:
    """Feed the logged states and references to a rebuilt controller, tick by tick; the commands
    must come out bit for bit. Returns (ticks checked, first divergence or None)."""
    controller, reference = rebuild_controller(record)
    s = _resolved(record)
    bounded = is_hil(record)  # the bridge bounds commands by the calibration (T_max, delta_max)
    t_max, d_max = s["limits"]["T_max"], s["limits"]["delta_max"]
    ref = [0.0] * 6
    checked = 0
    fields = [list(record.ticks[f]) for f in (*STATE, "t", "thrust", "delta", "lateness_us")]
    *state_cols, ts, thrusts, deltas, lates = fields
    for k in range(len(ts)):
        if lates[k] == STALE:
            continue
        t = ts[k]
        reference.sample(t, ref)
        thrust, delta, _ = controller.step(t, [c[k] for c in state_cols], ref)
        if bounded:
            thrust = max(-t_max, min(t_max, thrust))
            delta = max(-d_max, min(d_max, delta))
        checked += 1
        for name, logged, mine in (("thrust", thrusts[k], thrust), ("delta", deltas[k], delta)):
            if logged != mine:
                return checked, Divergence(k, t, name, logged, mine)
    return checked, None


def resimulate(record: RunRecord, out: Path, tolerance: float) -> tuple[float, int]:
    """Rerun the closed loop with the FMU from the logged initial state; (max position
    difference [m], ticks compared)."""
    from controller_runtime.cosim import run_cosim
    from controller_runtime.log_reader import read_run
    from controller_runtime.scenario import parse_scenario, with_overrides

    s = _resolved(record)
    source = next((data for name, data in record.attachments.items() if name.endswith(".toml")), None)
    if source is None:
        raise UserError(f"{record.path} carries no scenario file to resimulate")
    data = tomllib.loads(source.decode())
    if record.ticks.size:
        data["initial"] = {k: float(record.ticks[k][0]) for k in STATE}
    scenario = with_overrides(parse_scenario(data), duration=s["duration"], rate=s["rate"])
    result = run_cosim(scenario, out)
    again = read_run(result.log_path).ticks
    mine = record.ticks[record.ticks["lateness_us"] != STALE]
    n = min(mine.size, again.size)
    diff = np.hypot(mine["x"][:n] - again["x"][:n], mine["y"][:n] - again["y"][:n])
    return float(diff.max()) if n else math.nan, n


def export_csv(record: RunRecord, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    ticks_path = out_dir / "ticks.csv"
    with open(ticks_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TICK_FIELDS)
        for row in record.ticks:
            w.writerow([repr(float(v)) for v in row])
    events_path = out_dir / "events.csv"
    with open(events_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["log_time_ns", "level", "message"])
        for ns, data in record.messages.get("/acv/log", []):
            m = json.loads(data)
            w.writerow([ns, m["level"], m["message"]])
    return [ticks_path, events_path]


def _timeline(record: RunRecord) -> list[tuple[int, str, bytes]]:
    from controller_runtime.mcap_log import encode_tick

    items = [(int(ns), "/acv/tick", encode_tick(np.array(list(row), dtype="<f8")))
             for ns, row in zip(record.tick_log_ns, record.ticks, strict=True)]
    for topic, msgs in record.messages.items():
        items += [(ns, topic, data) for ns, data in msgs]
    items.sort(key=lambda item: item[0])
    return items


def serve_foxglove(record: RunRecord, speed: float = 1.0, port: int = 8765, host: str = "127.0.0.1",
                   on_ready=None, stop=lambda: False) -> int:
    """Serve the log over the Foxglove WebSocket protocol (foxglove-sdk), paced at `speed` times
    the recorded rate, from the first subscription on. Returns the number of messages sent."""
    try:
        import foxglove
    except ImportError:
        raise UserError("--foxglove needs foxglove-sdk: pip install foxglove-sdk") from None
    if not speed > 0:
        raise UserError(f"--speed must be > 0, got {speed}")
    import threading

    subscribed = threading.Event()

    class Listener(foxglove.ServerListener):
        def on_subscribe(self, client, channel) -> None:
            subscribed.set()

    server = foxglove.start_server(host=host, port=port, name=f"acv replay {record.path.name}",
                                   server_listener=Listener())
    channels = {}
    for topic in record.counts:
        name, schema_encoding, data = record.schema_records.get(topic, ("", "", b""))
        schema = foxglove.Schema(name=name, encoding=schema_encoding, data=data) if name else None
        channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding=record.channel_encodings[topic])
    if on_ready is not None:
        on_ready(server.port)
    sent = 0
    try:
        while not subscribed.wait(0.1):  # play from the start once someone is watching
            if stop():
                return 0
        timeline = _timeline(record)
        if not timeline:
            return 0
        t0_log, t0_wall = timeline[0][0], time.monotonic()
        for ns, topic, data in timeline:
            if stop():
                break
            due = t0_wall + (ns - t0_log) / 1e9 / speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            channels[topic].log(data, log_time=ns)
            sent += 1
    finally:
        server.stop()
    return sent


def send_mavlink(record: RunRecord, url: str, speed: float = 1.0) -> int:
    """Send the log's recorded outgoing MAVLink frames onto a link again, paced as recorded."""
    from hil.mavlink_setup import connect

    frames = record.messages.get("/mavlink/tx", [])
    if not frames:
        raise UserError(f"{record.path} holds no /mavlink/tx frames (not an acv hil log)")
    conn = connect(url, source_system=255, source_component=190)
    t0_log, t0_wall = frames[0][0], time.monotonic()
    try:
        for ns, data in frames:
            delay = t0_wall + (ns - t0_log) / 1e9 / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            (n,) = np.frombuffer(data[12:16], "<u4")
            conn.write(data[16:16 + int(n)])
    finally:
        conn.close()
    return len(frames)
