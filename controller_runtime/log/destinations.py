"""Where figures and exports go, checked before any work starts: a folder that exists or can be
made, writable, on a file system with room. A write that still fails (the disk filled up
meanwhile) is reported by name, never as a traceback."""

from __future__ import annotations

import os
from pathlib import Path

from controller_runtime.errors import UserError

MIN_FREE_BYTES = 4 << 20  # figures and a CSV of a short run need a few MB


def check_output_dir(path: Path, option: str) -> None:
    """UserError naming `option` unless `path` is (or can become) a writable folder with room."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path}: exists and is not a directory")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UserError(f"{option} {path}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UserError(f"{option} {path}: {existing} is not writable")
    if existing.resolve().parts[:2] in (("/", "proc"), ("/", "sys")):
        raise UserError(f"{option} {path}: {existing} is a kernel interface, not a place for files")
    try:
        fs = os.statvfs(existing)
    except OSError as exc:
        raise UserError(f"{option} {path}: {exc.strerror or exc}") from None
    if fs.f_flag & os.ST_RDONLY:
        raise UserError(f"{option} {path}: {existing} is on a read-only file system")
    if fs.f_bavail * fs.f_frsize < MIN_FREE_BYTES:
        raise UserError(f"{option} {path}: the file system of {existing} is full")


def write_failed(option: str, path: Path, exc: OSError) -> UserError:
    """The words for a write that failed under way."""
    return UserError(f"{option} {path}: writing failed: {exc.strerror or exc}; what was written before is kept")
