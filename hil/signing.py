"""MAVLink 2 signing keys for `acv hil` and `acv vehicle`."""

from __future__ import annotations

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
