"""FMU binaries loaded once per process and reused by the instances that follow.

Unzipping the FMU, parsing its model description and loading and binding its shared library
cost ~18 ms, more than a 5 s run of the plant itself: a sweep worker doing hundreds of runs paid
it every time, because fmpy's `freeInstance` also unloads the library. Here an instance is freed
with the FMU's own `fmiXFreeInstance` and its loaded library goes back to an idle list, keyed by
the file's path, size and modification time (a rebuilt FMU is loaded afresh). FMI allows any
number of instances, one after another or at once, from one loaded binary.
"""

from __future__ import annotations

import atexit
import contextlib
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description

MAX_IDLE = 4  # loaded binaries kept per FMU file; more instances at once load more


@dataclass
class LoadedFMU:
    key: tuple[str, int, int]
    unzipdir: str
    model_description: Any
    slave: Any  # fmpy's FMU2Slave or FMU3Slave, library loaded, no instance

    @property
    def fmi_version(self) -> int:
        return int(self.model_description.fmiVersion[0])


_idle: dict[tuple[str, int, int], list[LoadedFMU]] = {}


def acquire(path: Path, instance_name: str) -> LoadedFMU:
    """A loaded binary of the FMU at `path` with no instance yet, named `instance_name` for the
    next `instantiate`."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    idle = _idle.get(key)
    if idle:
        loaded = idle.pop()
        loaded.slave.instanceName = instance_name
        return loaded
    unzipdir = extract(str(path))
    try:
        md = read_model_description(unzipdir)
        common = {"guid": md.guid, "unzipDirectory": unzipdir, "modelIdentifier": md.coSimulation.modelIdentifier,
                  "instanceName": instance_name}
        if md.fmiVersion.startswith("3"):
            from fmpy.fmi3 import FMU3Slave

            slave = FMU3Slave(**common)
        else:
            from fmpy.fmi2 import FMU2Slave

            slave = FMU2Slave(**common)
    except BaseException:
        shutil.rmtree(unzipdir, ignore_errors=True)
        raise
    return LoadedFMU(key, unzipdir, md, slave)


def release(loaded: LoadedFMU, instantiated: bool) -> None:
    """Free the instance (if one was made) and keep the library for the next one."""
    slave = loaded.slave
    if instantiated:
        free = slave.fmi3FreeInstance if loaded.fmi_version == 3 else slave.fmi2FreeInstance
        free(slave.component)
        slave.component = None
    idle = _idle.setdefault(loaded.key, [])
    if len(idle) < MAX_IDLE:
        idle.append(loaded)
    else:
        _unload(loaded)


def _unload(loaded: LoadedFMU) -> None:
    with contextlib.suppress(Exception):
        loaded.slave.freeLibrary()
    shutil.rmtree(loaded.unzipdir, ignore_errors=True)


@atexit.register
def unload_all() -> None:
    """Unload every idle binary and remove its unzipped folder (at exit, or when asked)."""
    for idle in _idle.values():
        while idle:
            _unload(idle.pop())
