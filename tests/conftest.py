"""Shared fixtures: the FMUs, built from source once per session when missing or stale."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmu_plant.build import ensure_fmu


@pytest.fixture(scope="session")
def fmu3() -> Path:
    return ensure_fmu(3)


@pytest.fixture(scope="session")
def fmu2() -> Path:
    return ensure_fmu(2)


@pytest.fixture(scope="session", params=[2, 3], ids=["fmi2", "fmi3"])
def fmu_any(request) -> Path:
    return ensure_fmu(request.param)
