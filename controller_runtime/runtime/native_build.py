"""Builds the C tick loop (controller_runtime/native/) into a shared library with the system's C
compiler ($CC, else cc), once per source version: the library's name carries a hash of the
sources and flags, so a changed source builds a new one and a loaded one is never overwritten.
Without a compiler, or with ACV_NATIVE=0, there is none and `acv sim` runs its loop in Python."""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from fmu_plant.build import default_fmu_dir

SOURCE_DIR = Path(__file__).resolve().parent.parent / "native"
SOURCES = ("sliding_mode.c", "sim_loop.c", "layout.c")
HEADERS = ("acv_native.h",)
# No fast-math, no contraction into fused multiply-adds: every operation rounds as Python's does.
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math", "-Wall", "-Wextra",
          "-Werror")


def native_dir() -> Path:
    """Beside the built FMUs: build/native of a source checkout, else the user cache."""
    return default_fmu_dir().parent / "native"


_fingerprints: dict[str, str] = {}  # the sources do not change under a running process


def _fingerprint(compiler: str) -> str:
    if compiler in _fingerprints:
        return _fingerprints[compiler]
    h = hashlib.sha256(" ".join((compiler, *CFLAGS)).encode())
    for name in (*SOURCES, *HEADERS):
        h.update(name.encode() + b"\0" + (SOURCE_DIR / name).read_bytes())
    _fingerprints[compiler] = h.hexdigest()[:16]
    return _fingerprints[compiler]


def ensure_native() -> tuple[Path | None, str]:
    """(the library, '') or (None, why there is none)."""
    if os.environ.get("ACV_NATIVE", "1") == "0":
        return None, "ACV_NATIVE=0"
    compiler = os.environ.get("CC", "cc")
    if shutil.which(compiler) is None:
        return None, f"no C compiler ({compiler} not found)"
    out_dir = native_dir()
    lib = out_dir / f"libacv_native-{_fingerprint(compiler)}.so"
    if lib.is_file():
        return lib, ""
    try:
        return _build(compiler, out_dir, lib)
    except OSError as exc:  # a folder that cannot be written: the loop runs in Python
        return None, f"cannot build in {out_dir}: {exc.strerror or exc}"


def _build(compiler: str, out_dir: Path, lib: Path) -> tuple[Path | None, str]:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "build.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one build at a time; a waiter finds it built
        if lib.is_file():
            return lib, ""
        fd, tmp = tempfile.mkstemp(prefix=lib.name + ".", suffix=".part", dir=out_dir)
        os.close(fd)
        cmd = [compiler, *CFLAGS, "-o", tmp, *(str(SOURCE_DIR / s) for s in SOURCES), "-lm"]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            Path(tmp).unlink(missing_ok=True)
            tail = "\n".join((run.stdout + run.stderr).splitlines()[-10:])
            return None, f"compiling {SOURCE_DIR} failed: {tail}"
        os.replace(tmp, lib)
    return lib, ""
