"""The package as pip builds it: a wheel that carries what an FMU rebuild needs, built without
setuptools' warnings; and `acv fmu build` run twice at once, as two terminals would."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pytest
from conftest import ROOT, acv

from fmu_plant.variables import HEADERS, SOURCES


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-w", str(out)],
                           capture_output=True, text=True, timeout=300)
    if build.returncode != 0 and "No matching distribution found for setuptools" in build.stdout + build.stderr:
        pytest.skip("pip cannot reach a package index for the build backend")
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    (path,) = out.glob("acv_cosim-*.whl")
    return path, build.stdout + build.stderr


def test_wheel_builds_quietly(wheel):
    _, output = wheel
    assert "is importable" not in output and "SetuptoolsDeprecationWarning" not in output


def test_wheel_carries_the_fmu_sources_scenarios_and_parameters(wheel):
    path, _ = wheel
    names = set(zipfile.ZipFile(path).namelist())
    for source in {*SOURCES[2], *SOURCES[3], *HEADERS}:
        assert f"fmu_plant/src/{source}" in names
    assert "controller_runtime/scenario/builtin/paper.toml" in names
    from controller_runtime.runtime.native_build import HEADERS as C_HEADERS
    from controller_runtime.runtime.native_build import SOURCES as C_SOURCES

    assert {f"controller_runtime/native/{name}" for name in (*C_SOURCES, *C_HEADERS)} <= names  # the C tick loop
    assert {"hil/ardupilot/hovercraft.parm", "hil/px4/22100_acv_hovercraft"} <= names  # what acv sitl attaches
    assert not any(name.startswith(("tests/", "bench/", "logs/")) for name in names)


def test_installed_wheel_rebuilds_the_fmu_outside_the_checkout(wheel, tmp_path):
    path, _ = wheel
    site = tmp_path / "site"
    zipfile.ZipFile(path).extractall(site)
    env = {**os.environ, "PYTHONPATH": str(site), "ACV_FMU_DIR": str(tmp_path / "fmu")}
    code = ("import fmu_plant.build as b, fmpy; p, built = b.build_fmu(2); assert built;"
            f"assert str(p).startswith({str(tmp_path)!r}); print(fmpy.simulate_fmu(str(p), stop_time=1.0)['x'][-1]);"
            "from controller_runtime.runtime.native_build import ensure_native; lib, why = ensure_native();"
            f"assert lib is not None and str(lib).startswith({str(tmp_path)!r}), why")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert float(run.stdout.split()[-1]) == float(run.stdout.split()[-1])  # a number, not NaN


def test_two_concurrent_forced_builds_both_succeed_and_leave_one_fmu(tmp_path):
    builds = [acv("fmu", "build", "--fmi", "3", "--force", "--out", str(tmp_path)) for _ in range(2)]
    results = [b.communicate(timeout=300) for b in builds]
    assert [b.returncode for b in builds] == [0, 0], results
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == [
        "HovercraftPlant-fmi3.fmu", "HovercraftPlant-fmi3.fmu.fingerprint"]  # no .part left behind
    assert zipfile.ZipFile(tmp_path / "HovercraftPlant-fmi3.fmu").testzip() is None
