"""Types for the `acv` options: each refuses a bad value at parse time, naming the option and the
range (argparse prints `acv CMD: error: argument --rate: ...` and exits 2), so no command starts,
opens a link or a log with a value it cannot use."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

URL_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")  # pymavlink's network links


def number(low: float, high: float, *, low_inclusive: bool = False) -> Callable[[str], float]:
    """A finite float in (low, high] (or [low, high])."""
    interval = f"{'[' if low_inclusive else '('}{low:g}, {high:g}]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number in {interval}, got {text!r}") from None
        if not (math.isfinite(value) and (low <= value if low_inclusive else low < value) and value <= high):
            raise argparse.ArgumentTypeError(f"must be a number in {interval}, got {text}")
        return value

    return parse


def integer(low: int, high: int) -> Callable[[str], int]:
    """An integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer in {low}..{high}, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer in {low}..{high}, got {value}")
        return value

    return parse


def mavlink_url(text: str) -> str:
    """A pymavlink connection string: SCHEME:HOST:PORT for the network links, or a serial device
    path (`/dev/ttyACM0`, optionally `,BAUD`)."""
    scheme, _, rest = text.partition(":")
    if scheme in URL_SCHEMES:
        host, _, port = rest.rpartition(":")
        if ":" in host or "[" in host or "]" in host:  # pymavlink's network links are IPv4 sockets
            raise argparse.ArgumentTypeError(f"takes an IPv4 address or a host name, not IPv6 {host!r} "
                                             f"(pymavlink's {scheme} link is IPv4 only), got {text!r}")
        if not host or not port.isdigit() or not 0 < int(port) <= 65535:
            raise argparse.ArgumentTypeError(f"must be {scheme}:HOST:PORT with a port 1..65535, got {text!r}")
        return text
    if text.startswith("/") or text.upper().startswith("COM"):
        _, _, baud = text.partition(",")
        if baud and not baud.isdigit():
            raise argparse.ArgumentTypeError(f"serial baud rate must be a whole number, got {baud!r}")
        return text
    raise argparse.ArgumentTypeError(f"must be a pymavlink URL ({', '.join(s + ':HOST:PORT' for s in URL_SCHEMES[:2])}"
                                     f", tcp:HOST:PORT, tcpin:HOST:PORT or a serial device), got {text!r}")


DURATION = number(0.0, 1e6)
RATE = number(0.0, 1e5)
TIMEOUT = number(0.0, 3600.0)
SYSID = integer(1, 255)
PORT = integer(1, 65535)
STALE_AFTER = number(0.0, 60.0)
CHANNEL = integer(1, 16)
LATITUDE = number(-90.0, 90.0, low_inclusive=True)
LONGITUDE = number(-180.0, 180.0, low_inclusive=True)
SPEED = number(0.0, 1e3)

LIVE_HOST = "127.0.0.1"


def add_live_view(parser) -> None:
    """--foxglove [PORT] of acv sim, hil and sitl: the run served live (log.live)."""
    parser.add_argument("--foxglove", nargs="?", type=PORT, const=8765, metavar="PORT",
                        help="serve the run live over the Foxglove WebSocket protocol (default port 8765)")


def add_failsafe(parser) -> None:
    """--set-failsafe / --no-autopilot-failsafe of acv hil: the autopilot's own stop for a silent
    bridge (hil.mavlink.failsafe), required by default."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--set-failsafe", action="store_true",
                       help="write the autopilot's failsafe for a lost ground station (disarm when acv hil goes "
                            "silent) before arming, instead of only requiring it")
    group.add_argument("--no-autopilot-failsafe", action="store_true",
                       help="fly a vehicle whose autopilot does not stop the craft when acv hil dies (not advised)")


def failsafe_choice(args) -> str:
    return "set" if args.set_failsafe else "off" if args.no_autopilot_failsafe else "require"


def live_view_line(port: int) -> str:
    """What a live run says at its start."""
    return f"foxglove: the run live on ws://{LIVE_HOST}:{port} (Foxglove: Open connection)"


def checked_plant(scenario, command: str):
    """The scenario's plant checked before anything runs (its binding: a UserError names what is
    wrong), and what FMPy's validator says of a user's FMU printed as warnings; the scenario."""
    import sys

    from controller_runtime.runtime.plants import plant_binding, plant_warnings

    plant_binding(scenario)
    for warning in plant_warnings(scenario):
        print(f"acv {command}: warning: {warning}", file=sys.stderr)
    return scenario


def command(sub, name: str, summary: str, details: str, *examples: str) -> argparse.ArgumentParser:
    """A command whose help says what it does (`summary` in the command list; `details` after it on
    its own page) and how to run it (`examples`)."""
    import textwrap

    text = textwrap.fill(f"{summary[0].upper()}{summary[1:]}. {details}".strip(), 88)
    return sub.add_parser(name, help=summary, description=text,
                          epilog="example" + ("s" if len(examples) > 1 else "") + ":\n"
                          + "\n".join(f"  {e}" for e in examples),
                          formatter_class=argparse.RawDescriptionHelpFormatter)
