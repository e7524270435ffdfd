"""A degraded MAVLink link between SITL and the bridge, for `acv sitl --emulate-link`.

The kernels here have no netem (`tc qdisc ... netem` answers "Specified qdisc kind is unknown"),
so this is a relay of ours in acv sitl's network namespace, in netem's words: `delay D [J]`
(each frame D late, plus a normal jitter of standard deviation J, never early), `loss P%` (each
frame dropped with probability P), `reorder P%` (that share of frames sent at once, past the
ones waiting: reordered, as netem does it), `rate Rbit` (a wire of R bits a second, frames
queued behind each other). It relays MAVLink frames, not bytes: SITL's MAVLink port is TCP,
where a lost segment is sent again, so a lost radio frame is a lost MAVLink frame. It listens
for the bridge on one TCP port, connects to SITL's on the other (which lets SITL boot), seeds its
draws for each direction, and counts what it did, so its claims can be checked in the log.
"""

from __future__ import annotations

import heapq
import math
import random
import re
import select
import socket
import threading
import time
from dataclasses import dataclass

from controller_runtime.errors import UserError

_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
_NUMBER = r"(\d+(?:\.\d*)?|\.\d+)"  # 40, 40., 0.5, .5: never "." or "1.2.3"
_RATE_UNITS = {"bit": 1.0, "kbit": 1e3, "mbit": 1e6, "bps": 8.0, "kbps": 8e3}


@dataclass(frozen=True)
class Impairment:
    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    reorder: float = 0.0
    rate_bps: float = math.inf
    text: str = ""

    @classmethod
    def parse(cls, text: str) -> Impairment:
        """netem's words; UserError naming the word that is not understood."""
        words, values = text.split(), {}
        i = 0
        while i < len(words):
            word = words[i]
            if word == "delay" and i + 1 < len(words):
                values["delay_s"] = _duration(words[i + 1], text)
                if i + 2 < len(words) and re.fullmatch(_NUMBER + r"(s|ms|us)", words[i + 2]):
                    values["jitter_s"] = _duration(words[i + 2], text)
                    i += 1
                i += 2
            elif word in ("loss", "reorder") and i + 1 < len(words):
                values[word] = _share(words[i + 1], word, text)
                i += 2
            elif word == "rate" and i + 1 < len(words):
                values["rate_bps"] = _rate(words[i + 1], text)
                i += 2
            else:
                raise UserError(f"--emulate-link {text!r}: {word!r} is not understood (delay D [J], loss P%, "
                                "reorder P%, rate Rbit)")
        return cls(**values, text=" ".join(words))


def _duration(word: str, text: str) -> float:
    m = re.fullmatch(_NUMBER + r"(s|ms|us)", word)
    if not m or float(m[1]) * _UNITS[m[2]] > 10.0:
        raise UserError(f"--emulate-link {text!r}: {word!r} is not a duration up to 10 s (e.g. 40ms)")
    return float(m[1]) * _UNITS[m[2]]


def _share(word: str, name: str, text: str) -> float:
    m = re.fullmatch(_NUMBER + r"%", word)
    if not m or not 0.0 <= float(m[1]) <= 100.0:
        raise UserError(f"--emulate-link {text!r}: {name} {word!r} is not a percentage (e.g. 3%)")
    return float(m[1]) / 100.0


def _rate(word: str, text: str) -> float:
    m = re.fullmatch(_NUMBER + r"([a-z]+)", word.lower())
    if not m or m[2] not in _RATE_UNITS or float(m[1]) <= 0:
        raise UserError(f"--emulate-link {text!r}: rate {word!r} is not a rate (e.g. 57600bit, 64kbit)")
    return float(m[1]) * _RATE_UNITS[m[2]]


def _frames(buffer: bytearray) -> list[bytes]:
    """Whole MAVLink 1 and 2 frames off the front of `buffer`; bytes before a start sign dropped."""
    out = []
    while buffer:
        start = next((i for i, b in enumerate(buffer) if b in (0xFD, 0xFE)), None)
        if start is None:
            buffer.clear()
            break
        del buffer[:start]
        if len(buffer) < 3:
            break
        signed = buffer[0] == 0xFD and buffer[2] & 0x01  # MAVLink 2's signature flag
        size = (12 + buffer[1] + (13 if signed else 0)) if buffer[0] == 0xFD else 8 + buffer[1]
        if len(buffer) < size:
            break
        out.append(bytes(buffer[:size]))
        del buffer[:size]
    return out


class _Direction:
    def __init__(self, imp: Impairment, seed: int) -> None:
        self.imp, self.rng = imp, random.Random(seed)
        self.buffer = bytearray()
        self.queue: list[tuple[float, int, bytes]] = []
        self.wire_free = 0.0
        self.frames = self.dropped = self.sent = self.reordered = 0
        self.delay_total = 0.0

    def take(self, data: bytes, now: float) -> None:
        self.buffer += data
        for frame in _frames(self.buffer):
            self.frames += 1
            imp, rng = self.imp, self.rng
            if rng.random() < imp.loss:
                self.dropped += 1
                continue
            start = max(now, self.wire_free) if math.isfinite(imp.rate_bps) else now
            if math.isfinite(imp.rate_bps):
                self.wire_free = start + 8 * len(frame) / imp.rate_bps
                start = self.wire_free
            if imp.reorder and rng.random() < imp.reorder:
                due = start
                self.reordered += 1
            else:
                due = start + max(0.0, imp.delay_s + (rng.gauss(0.0, imp.jitter_s) if imp.jitter_s else 0.0))
            self.delay_total += due - now
            heapq.heappush(self.queue, (due, self.frames, frame))

    def due(self, now: float) -> bytes:
        out = bytearray()
        while self.queue and self.queue[0][0] <= now:
            out += heapq.heappop(self.queue)[2]
            self.sent += 1
        return bytes(out)

    def report(self, name: str) -> dict[str, float]:
        return {f"link_{name}_frames": self.frames, f"link_{name}_dropped": self.dropped,
                f"link_{name}_reordered": self.reordered,
                f"link_{name}_delay_mean_ms": 1e3 * self.delay_total / max(1, self.frames - self.dropped)}


class LinkEmulator:
    """Relays between the bridge (listen_port) and SITL (vehicle_port) with `imp` each way."""

    def __init__(self, imp: Impairment, listen_port: int, vehicle_port: int, seed: int = 1) -> None:
        self.imp, self.vehicle_port = imp, vehicle_port
        self.up, self.down = _Direction(imp, seed), _Direction(imp, seed + 1)  # to the vehicle, from it
        self.server = socket.create_server(("127.0.0.1", listen_port))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="acv-link-emulator", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        vehicle = socket.create_connection(("127.0.0.1", self.vehicle_port), timeout=30)
        gcs = None
        try:
            while not self._stop.is_set():
                watch = [vehicle, self.server] + ([gcs] if gcs is not None else [])
                ready, _, _ = select.select(watch, [], [], 0.001)
                now = time.monotonic()
                if self.server in ready and gcs is None:
                    gcs, _ = self.server.accept()
                if vehicle in ready:
                    data = vehicle.recv(65536)
                    if not data:
                        break
                    if gcs is not None:  # no one at the other end: what the vehicle sends is lost
                        self.down.take(data, now)
                if gcs is not None and gcs in ready:
                    data = gcs.recv(65536)
                    if not data:
                        gcs.close()
                        gcs = None
                    else:
                        self.up.take(data, now)
                now = time.monotonic()
                if gcs is not None and (out := self.down.due(now)):
                    gcs.sendall(out)
                if out := self.up.due(now):
                    vehicle.sendall(out)
        except OSError:
            pass
        finally:
            for s in (vehicle, gcs):
                if s is not None:
                    s.close()

    def report(self) -> dict[str, float]:
        return {**self.up.report("up"), **self.down.report("down")}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.close()
