"""Whether an address is a Dask scheduler, asked before a sweep makes its folder: a wrong
`--scheduler` creates nothing and is named."""

from __future__ import annotations

from controller_runtime.errors import UserError


def check_scheduler(url: str) -> None:
    """UserError unless `url` is tcp://HOST:PORT and a Dask scheduler answers there: it greets
    every connection with its handshake (a msgpack map naming compression, python and
    pickle-protocol), which an HTTP server or anything else does not."""
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(url)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        raise UserError(f"--scheduler {url!r} is no scheduler address ({exc}): give tcp://HOST:8786") from None
    if parts.scheme != "tcp" or not host or port is None or parts.path not in ("", "/"):
        raise UserError(f"--scheduler {url!r} is no scheduler address: give tcp://HOST:PORT (e.g. tcp://HOST:8786)")
    try:
        with socket.create_connection((host, port), timeout=5.0) as sock:
            sock.settimeout(3.0)
            greeting = b""
            while len(greeting) < 96 and b"pickle-protocol" not in greeting:
                data = sock.recv(256)
                if not data:
                    break
                greeting += data
    except TimeoutError:
        greeting = b""
    except OSError as exc:
        raise UserError(f"cannot reach the Dask scheduler at {url}: {exc.strerror or exc}") from None
    except UnicodeError:  # the resolver's IDNA encoding: an empty label (a..b) or one over 63 characters
        raise UserError(f"--scheduler {url!r}: {host!r} is no host name: give tcp://HOST:8786") from None
    length = int.from_bytes(greeting[:8], "little") if len(greeting) >= 8 else -1
    if not (0 < length < 1 << 20 and b"pickle-protocol" in greeting):
        what = f"it sent {greeting[:16]!r}" if greeting else "it sent no greeting within 3 s"
        raise UserError(f"--scheduler {url}: something accepts connections there, but not a Dask scheduler ({what})")
