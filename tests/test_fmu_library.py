"""A process keeps an FMU's loaded binary for the next instance (runtime/fmu_library.py): the
next instance starts from its own parameters and start values, never from what the last one left;
instances open at once are independent; a rebuilt FMU file is loaded afresh; at the end nothing
unzipped is left behind. Each trajectory is checked against the ZOH reference solution of eq. (3)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
from conftest import fly_plant
from helpers.plant_reference import PAPER, solve_zoh

from controller_runtime.control import STATE_NAMES
from controller_runtime.runtime import fmu_library
from controller_runtime.runtime.plant_fmu import PlantFMU

DT, N = 1e-3, 1500
START = tuple(f"{name}0" for name in STATE_NAMES)


def _inputs(t: float) -> tuple[float, float]:
    return 0.4 + 0.1 * np.sin(2.0 * t), 0.2 * np.cos(1.5 * t)


def _fly(plant: PlantFMU) -> np.ndarray:
    return fly_plant(plant, _inputs, N, DT)


def _reference(params: dict, s0) -> np.ndarray:
    return solve_zoh(params, s0, lambda t: (*_inputs(t), 0.0, 0.0, 0.0), DT, N)


def test_a_reused_binary_starts_each_instance_afresh(fmu_any):
    heavy = {**PAPER, "m": 1.2}
    s0 = (0.5, -0.3, 0.4, 0.2, 0.1, -0.05)
    with PlantFMU(fmu_any, PAPER) as first:
        loaded = first._loaded
        flown = _fly(first)
    with PlantFMU(fmu_any, {**heavy, **dict(zip(START, s0, strict=True))}) as second:
        assert second._loaded is loaded  # the same binary, not loaded again
        reused = _fly(second)
    assert np.abs(flown - _reference(PAPER, (0.0,) * 6)).max() < 1e-6
    assert np.abs(reused - _reference(heavy, s0)).max() < 1e-6  # its own mass and start, nothing of the first


def test_instances_open_at_once_are_independent(fmu_any):
    with PlantFMU(fmu_any, PAPER) as a, PlantFMU(fmu_any, PAPER) as b:
        assert a._loaded is not b._loaded
        for k in range(200):  # only a moves
            a.set_inputs(0.5, 0.3)
            a.advance_to((k + 1) * DT)
        assert list(b.read_outputs())[:6] == [0.0] * 6
        assert np.abs(_fly(b) - _reference(PAPER, (0.0,) * 6)).max() < 1e-6


def test_a_rebuilt_fmu_is_loaded_afresh_and_nothing_is_left_unzipped(fmu_any, tmp_path: Path):
    copy = tmp_path / fmu_any.name
    shutil.copy(fmu_any, copy)
    with PlantFMU(copy, PAPER) as old:
        old_loaded = old._loaded
    os.utime(copy, ns=(copy.stat().st_atime_ns, copy.stat().st_mtime_ns + 1_000_000_000))  # as a rebuild leaves it
    with PlantFMU(copy, PAPER) as new:
        assert new._loaded is not old_loaded
        dirs = [old_loaded.unzipdir, new._loaded.unzipdir]
    assert all(Path(d).is_dir() for d in dirs)  # kept while idle
    fmu_library.unload_all()
    assert not any(Path(d).exists() for d in dirs)
