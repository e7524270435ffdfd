"""MAVLink 2 signing keys for `acv hil` and `acv vehicle`."""

from __future__ import annotations

import hashlib
from pathlib import Path

from controller_runtime.errors import UserError


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 signing key: 32 raw bytes, or 64 hex digits."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read signing key {path}: {exc.strerror}") from None
    text = raw.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode())
        except (ValueError, UnicodeDecodeError):
            pass
    if len(raw) == 32:
        return raw
    raise UserError(f"signing key {path} must hold 32 bytes or 64 hex digits, it holds {len(raw)} bytes")


def install_signing(conn, key: bytes) -> None:
    """MAVLink 2 signing on a pymavlink connection: outgoing frames signed, unsigned or wrongly
    signed incoming frames refused.

    pymavlink's own check stores a frame's timestamp before it checks the signature, so one
    forged frame with a future timestamp would lock out every later, correctly signed one on
    that link. The signature is checked here first; only a correctly signed frame reaches
    pymavlink's timestamp rules."""
    conn.setup_signing(key, sign_outgoing=True)
    mav = conn.mav
    original = mav.check_signature

    def check_signature(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        if len(msgbuf) < 13 or hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6] != bytes(msgbuf[-6:]):
            return False
        return original(msgbuf, src_system, src_component)

    mav.check_signature = check_signature
