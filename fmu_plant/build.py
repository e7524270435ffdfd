"""Compiles the HovercraftPlant sources with fmpy's build support and packs the FMU.

The FMU carries its sources (and, for FMI 3, ``sources/buildDescription.xml``), so any importer
can compile it for its own platform. A build is skipped when an FMU built from the same sources
already exists (a fingerprint file beside it records what it was built from).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from fmu_plant.variables import HEADERS, SOURCE_DIR, SOURCES, read_config

PACKAGE_DIR = Path(__file__).resolve().parent
FMI_VERSIONS = (2, 3)
# Everything a binary depends on: a change to any of these triggers a rebuild.
_FINGERPRINT_FILES = [*HEADERS, "model.c", "model_common.c", "plant_math.c", "fmi2_functions.c", "fmi3_functions.c"]
_CMAKE_OPTIONS = {
    "CMAKE_C_STANDARD:STRING": "99",
    "CMAKE_C_FLAGS:STRING": "-Wall -Wextra -Werror",
    "CMAKE_C_VISIBILITY_PRESET:STRING": "hidden",  # only the FMI functions are exported
}  # no libraries: the model needs none (src/plant_math.c), so any importer's rebuild loads anywhere


class FmuBuildError(RuntimeError):
    """The FMU could not be compiled or packed; the message holds the compiler's last lines."""


def default_fmu_dir() -> Path:
    """Where built FMUs go: $ACV_FMU_DIR, else build/fmu of a source checkout, else the user cache."""
    if env := os.environ.get("ACV_FMU_DIR"):
        return Path(env)
    checkout = PACKAGE_DIR.parent
    if (checkout / "pyproject.toml").is_file():
        return checkout / "build" / "fmu"
    return Path.home() / ".cache" / "acv-cosim" / "fmu"


def fmu_filename(fmi_version: int) -> str:
    return f"{read_config()['MODEL_IDENTIFIER']}-fmi{fmi_version}.fmu"


def fingerprint(fmi_version: int) -> str:
    """Hash of the sources, the generators and the build options of one FMI version."""
    h = hashlib.sha256(f"fmi{fmi_version}".encode())
    for name in _FINGERPRINT_FILES:
        h.update(name.encode() + b"\0" + (SOURCE_DIR / name).read_bytes())
    for module in ("model_description.py", "variables.py", "build.py"):
        h.update((PACKAGE_DIR / module).read_bytes())
    return h.hexdigest()


def _check_version(fmi_version: int) -> None:
    if fmi_version not in FMI_VERSIONS:
        raise FmuBuildError(f"FMI version must be 2 or 3, got {fmi_version}")


def _stage(fmi_version: int, root: Path) -> None:
    """Lay out the unzipped FMU: model description and sources."""
    from fmu_plant import model_description as md  # XML tools, only when building

    xml = md.fmi3_model_description() if fmi_version == 3 else md.fmi2_model_description()
    (root / "modelDescription.xml").write_text(xml)
    sources = root / "sources"
    sources.mkdir()
    for name in [*SOURCES[fmi_version], *HEADERS]:
        shutil.copy2(SOURCE_DIR / name, sources / name)
    if fmi_version == 3:
        (sources / "buildDescription.xml").write_text(md.fmi3_build_description())


@contextlib.contextmanager
def _output_to(log_path: Path) -> Iterator[None]:
    """Send this process's stdout and stderr (and so cmake's) to a file for the duration."""
    sys.stdout.flush()
    sys.stderr.flush()
    with open(log_path, "wb") as log:
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def _compile(root: Path, work: Path, cmake_options: dict[str, str]) -> None:
    from fmpy.build import build_platform_binary

    build_dir = work / "cmake"
    build_dir.mkdir()
    log_path = work / "build.log"
    try:
        with _output_to(log_path):
            build_platform_binary(root, build_dir, all_warnings=True, cmake_options=dict(cmake_options))
    except Exception as exc:  # cmake or the compiler failed: show its last lines
        tail = "\n".join(log_path.read_text(errors="replace").splitlines()[-30:])
        raise FmuBuildError(f"compiling the FMU failed ({exc}):\n{tail}") from exc


def _pack(root: Path, fmu_path: Path) -> None:
    """Zip into a file of this process's own, then rename: a reader never sees half an FMU."""
    import zipfile

    fd, tmp = tempfile.mkstemp(prefix=fmu_path.name + ".", suffix=".part", dir=fmu_path.parent)
    try:
        with os.fdopen(fd, "wb") as raw, zipfile.ZipFile(raw, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
        os.chmod(tmp, 0o644)
        os.replace(tmp, fmu_path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def _build_lock(fmu_path: Path) -> Iterator[None]:
    """One build of an FMU at a time: a second `acv fmu build` waits, then finds it up to date."""
    with open(fmu_path.with_name(fmu_path.name + ".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


SANITIZERS = "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"


def cmake_options(sanitize: bool = False, libraries: str = "") -> dict[str, str]:
    """The compiler's options: C99, every warning an error, only the FMI functions exported;
    `sanitize` adds ASan and UBSan (a run then needs libasan preloaded), `libraries` link flags."""
    options = dict(_CMAKE_OPTIONS)
    if sanitize:
        options["CMAKE_C_FLAGS:STRING"] += " " + SANITIZERS
        options["CMAKE_SHARED_LINKER_FLAGS:STRING"] = SANITIZERS
    if libraries:
        options["CMAKE_C_STANDARD_LIBRARIES:STRING"] = libraries  # after the objects: --as-needed keeps them
    return options


def build_staged(fmu_path: Path, wanted: str, stage: Callable[[Path], None], options: dict[str, str],
                 force: bool = False) -> bool:
    """Stage an FMU's unzipped tree with `stage`, compile it with fmpy's builder and pack it to
    fmu_path, unless an FMU built from the same `wanted` fingerprint is there; whether it built."""
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    stamp = fmu_path.with_name(fmu_path.name + ".fingerprint")
    with _build_lock(fmu_path):  # checked under the lock: a build we waited for may have made it
        if not force and fmu_path.is_file() and stamp.is_file() and stamp.read_text().strip() == wanted:
            return False
        with tempfile.TemporaryDirectory(prefix="acv-fmu-") as tmp:
            work = Path(tmp)
            root = work / "fmu"
            root.mkdir()
            stage(root)
            _compile(root, work, options)
            stamp.unlink(missing_ok=True)
            _pack(root, fmu_path)
        stamp.write_text(wanted + "\n")
    return True


def build_fmu(fmi_version: int = 3, out_dir: Path | None = None, force: bool = False,
              sanitize: bool = False) -> tuple[Path, bool]:
    """Build the FMU for one FMI version; returns (path, whether it was rebuilt). `sanitize`
    builds it with ASan and UBSan, under a name of its own."""
    _check_version(fmi_version)
    out_dir = Path(out_dir or default_fmu_dir()).resolve()
    name = fmu_filename(fmi_version)
    fmu_path = out_dir / (name.replace(".fmu", "-sanitized.fmu") if sanitize else name)
    wanted = fingerprint(fmi_version) + ("-sanitized" if sanitize else "")
    built = build_staged(fmu_path, wanted, lambda root: _stage(fmi_version, root), cmake_options(sanitize), force)
    return fmu_path, built


def ensure_fmu(fmi_version: int = 3, out_dir: Path | None = None) -> Path:
    """Path of an up-to-date FMU, building it first when missing or stale."""
    return build_fmu(fmi_version, out_dir)[0]
