"""The FMU as other importers read it (FMI 2.0 and 3.0): event indicators never zero after an
event, velocities declared reinit, Dependencies in ModelStructure, a serialized state checked
before it is set, model exchange agreeing with co-simulation through stops and restarts, a
fixed-step importer that finds events by sign changes alone seeing every friction event, and a
rebuild from the FMU's own sources with fmpy's builder that loads where no libm is loaded."""

from __future__ import annotations

import ctypes
import math
import random
import shutil
import struct
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model
from helpers import fmi_tools

from controller_runtime.runtime.plant_fmu import FmuError, PlantFMU
from fmu_plant.build import build_fmu, ensure_fmu
from fmu_plant.variables import SOURCE_DIR

# friction strong enough that the craft stops within a second of the thrust going off
STOPPING = {"m": 0.585, "J": 0.01, "d_u": 0.5, "d_v": 0.5, "d_r": 0.01, "d_us": 0.2, "d_vs": 0.2, "d_rs": 0.002}
PHASES = [(1.0, 0.4), (1.5, 0.0)] * 3  # (duration, thrust): three starts from rest, three stops
STOP = sum(d for d, _ in PHASES)


def thrust_at(t: float) -> float:
    t0 = 0.0
    for duration, thrust in PHASES:
        if t < t0 + duration:
            return thrust
        t0 += duration
    return 0.0


def _xml(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.mark.parametrize("fmi", [2, 3])
def test_velocities_are_declared_reinit_and_outputs_have_no_feedthrough(fmi):
    root = _xml(ensure_fmu(fmi))
    names = {}
    if fmi == 3:
        for v in root.find("ModelVariables"):
            names[v.get("valueReference")] = v.get("name")
            if v.get("name") in ("u", "v", "r"):
                assert v.get("reinit") == "true"
        outputs = {names[o.get("valueReference")]: o.get("dependencies", "").split()
                   for o in root.find("ModelStructure").findall("Output")}
        deps = {k: [names[d] for d in v] for k, v in outputs.items()}
    else:
        for i, sv in enumerate(root.find("ModelVariables"), start=1):
            names[str(i)] = sv.get("name")
            if sv.get("name") in ("u", "v", "r"):
                assert sv.find("Real").get("reinit") == "true"
        outputs = {names[u.get("index")]: u.get("dependencies", "").split()
                   for u in root.find("ModelStructure").find("Outputs")}
        deps = {k: [names[d] for d in v] for k, v in outputs.items()}
    inputs = {"T", "delta", "F_wu", "F_wv", "M_wr"}
    for state in ("x", "y", "theta", "u", "v", "r"):  # no input reaches a state output directly
        assert deps[state] == [state]
    assert {"T", "delta", "F_wu"} <= set(deps["u_dot"]) and not (set(deps["x_dot"]) & inputs)


def _me_instance(fmi: int, parameters: dict):
    unzip = extract(str(ensure_fmu(fmi)))
    md = read_model_description(unzip)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    common = {"guid": md.guid, "unzipDirectory": unzip, "modelIdentifier": md.modelExchange.modelIdentifier,
              "instanceName": "me"}
    fmu = (FMU3Model if fmi == 3 else FMU2Model)(**common)
    fmu.instantiate()
    if fmi == 3:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vrs[k] for k in parameters], list(parameters.values()))
    else:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vrs[k] for k in parameters], list(parameters.values()))
    fmu.exitInitializationMode()
    return fmu, vrs, unzip


class _ME:
    """One model-exchange instance through fmpy's low-level API, the same calls for FMI 2 and 3."""

    def __init__(self, fmi: int, parameters: dict) -> None:
        self.fmi = fmi
        self.fmu, self.vrs, self.unzip = _me_instance(fmi, parameters)
        self._x, self._dx, self._z = (ctypes.c_double * 6)(), (ctypes.c_double * 6)(), (ctypes.c_double * 3)()

    def states(self) -> list[float]:
        self.fmu.getContinuousStates(self._x, 6)
        return list(self._x)

    def set_states(self, x: list[float]) -> None:
        self.fmu.setContinuousStates((ctypes.c_double * 6)(*x), 6)

    def derivatives(self) -> list[float]:
        (self.fmu.getContinuousStateDerivatives if self.fmi == 3 else self.fmu.getDerivatives)(self._dx, 6)
        return list(self._dx)

    def indicators(self) -> list[float]:
        self.fmu.getEventIndicators(self._z, 3)
        return list(self._z)

    def set_input(self, name: str, value: float) -> None:
        (self.fmu.setFloat64 if self.fmi == 3 else self.fmu.setReal)([self.vrs[name]], [value])

    def event(self, enter: bool = True) -> None:
        """Event mode: discrete states updated until settled, back to continuous time."""
        if enter:
            self.fmu.enterEventMode()
        update = self.fmu.updateDiscreteStates if self.fmi == 3 else self.fmu.newDiscreteStates
        while update()[0]:
            pass
        self.fmu.enterContinuousTimeMode()

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_fixed_step_importer_finding_events_by_sign_change_sees_every_friction_event(fmi):
    """An explicit-Euler model-exchange loop, events only from a sign change of an indicator
    between two steps, as FMI Library importers find them: every start from rest and every stop."""
    me = _ME(fmi, STOPPING)
    h = 1e-4
    try:
        me.event(enter=False)  # initialization ends in event mode
        z = me.indicators()
        assert all(v != 0.0 for v in z)
        events = [0, 0, 0]
        x = me.states()
        for k in range(round(STOP / h)):
            t = k * h
            me.set_input("T", thrust_at(t))
            x = [xi + h * di for xi, di in zip(x, me.derivatives(), strict=True)]
            me.fmu.setTime(t + h)
            me.set_states(x)
            new = me.indicators()
            crossed = [(a > 0) != (b > 0) for a, b in zip(z, new, strict=True)]
            if any(crossed):
                events = [e + c for e, c in zip(events, crossed, strict=True)]
                me.event()
                x = me.states()
                new = me.indicators()
                assert all(v != 0.0 for v in new), f"indicator exactly 0 after the event at t = {t:.4f} s"
            z = new
    finally:
        me.close()
    assert events == [6, 0, 0]  # u: three starts from rest and three stops; v and r never move


def _piecewise_input_table() -> np.ndarray:
    """The thrust phases as an fmpy input table: each change a repeated time point (an input event)."""
    rows, t0 = [], 0.0
    for duration, thrust in PHASES:
        rows += [(t0, thrust, 0.1), (t0 + duration, thrust, 0.1)]
        t0 += duration
    return np.array(rows, dtype=[("time", float), ("T", float), ("delta", float)])


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_matches_co_simulation_through_stops_and_restarts(fmi):
    fmu = ensure_fmu(fmi)
    outputs = ["x", "y", "theta", "u", "v", "r"]
    me = simulate_fmu(str(fmu), fmi_type="ModelExchange", solver="CVode", stop_time=STOP, output_interval=1e-3,
                      relative_tolerance=1e-10, input=_piecewise_input_table(), start_values=STOPPING, output=outputs,
                      record_events=False)
    with PlantFMU(fmu, STOPPING) as plant:
        cs = []
        for k in range(round(STOP / 1e-3) + 1):
            cs.append(list(plant.read_outputs())[:6])
            plant.set_inputs(thrust_at(k * 1e-3), 0.1)
            plant.advance_to((k + 1) * 1e-3)
    cs = np.array(cs)
    assert np.allclose(me["time"], np.arange(len(cs)) * 1e-3)
    got = np.column_stack([me[name] for name in outputs])
    assert np.max(np.abs(got - cs)) <= 1e-4
    u = cs[:, 3]
    assert np.sum((u[1:] == 0.0) & (u[:-1] != 0.0)) == 3  # the craft really stopped three times


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_serialized_state_is_checked_before_it_is_set(fmi):
    with PlantFMU(ensure_fmu(fmi)) as plant:
        good = plant.save_state()
        payload = bytearray(good)
        m_offset = 16 + 8 * 17  # header, then ModelData.v[VR_m]
        for value, message in ((-1.0, "m must be > 0"), (math.nan, "m must be finite")):
            payload[m_offset:m_offset + 8] = struct.pack("<d", value)
            with PlantFMU(ensure_fmu(fmi)) as other, pytest.raises(FmuError, match=f"serialized FMU state: {message}"):
                other.restore_state(bytes(payload), 0.0)
        h_offset = 16 + 8 * 38
        payload = bytearray(good)
        payload[h_offset:h_offset + 8] = struct.pack("<d", math.nan)
        with PlantFMU(ensure_fmu(fmi)) as other, pytest.raises(FmuError, match="h_internal must be finite"):
            other.restore_state(bytes(payload), 0.0)
        set_state = plant._fmu.setFMUState if fmi == 3 else plant._fmu.setFMUstate
        with pytest.raises(FmuError, match="the FMU state is NULL"):
            plant._call(set_state, None)


def _compile(tmp_path: Path, name: str, source: str, *flags: str) -> Path:
    c = tmp_path / f"{name}.c"
    c.write_text(source)
    out = tmp_path / name
    subprocess.run(["cc", "-std=c99", "-O2", "-Wall", "-Werror", str(c), "-o", str(out), *flags], check=True)
    return out


def test_a_rebuild_from_sources_with_fmpys_builder_loads_without_libm(tmp_path):
    from fmpy.build import build_platform_binary

    unzip = Path(extract(str(ensure_fmu(3)), str(tmp_path / "fmu")))
    shutil.rmtree(unzip / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, tmp_path / "build")  # as a third party would: no options of ours
    binary = next((unzip / "binaries").rglob("HovercraftPlant.so"))
    dynamic = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True, check=True).stdout
    assert [line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line] == ["libc.so.6"]
    loader = _compile(tmp_path, "loader", r"""
#include <dlfcn.h>
#include <stdio.h>
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    const char *(*version)(void);
    if (!lib) { printf("%s\n", dlerror()); return 1; }
    version = (const char *(*)(void))dlsym(lib, "fmi3GetVersion");
    printf("%s\n", version ? version() : "no fmi3GetVersion");
    return version ? 0 : 2;
}""", "-ldl")
    maps = subprocess.run(["ldd", str(loader)], capture_output=True, text=True).stdout
    assert "libm.so" not in maps  # the loading process itself has no libm
    run = subprocess.run([str(loader), str(binary)], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == "3.0", run.stdout


def test_the_plant_math_matches_the_c_library_to_a_few_ulps(tmp_path):
    lib_path = tmp_path / "plant_math.so"
    subprocess.run(["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared",
                    str(SOURCE_DIR / "plant_math.c"), "-o", str(lib_path)], check=True)
    lib = ctypes.CDLL(str(lib_path))
    rng = random.Random(11)
    cases = (("pm_sin", math.sin, -1e4, 1e4, 2), ("pm_cos", math.cos, -1.5e6, 1.5e6, 2),
             ("pm_tanh", math.tanh, -25.0, 25.0, 4))
    for name, reference, low, high, bound in cases:
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
        xs = [rng.uniform(low, high) for _ in range(50_000)] + [rng.uniform(-1, 1) * 10 ** rng.uniform(-12, 0)
                                                                for _ in range(50_000)]
        worst = max(abs(fn(x) - reference(x)) / math.ulp(reference(x)) if reference(x) else abs(fn(x)) for x in xs)
        assert worst <= bound, f"{name}: {worst} ulps"
    assert lib.pm_sin(0.0) == 0.0 and math.isnan(lib.pm_sin(math.inf))


@pytest.mark.parametrize(("fmi", "interface"), [(3, "cs"), (3, "me"), (2, "cs"), (2, "me")])
def test_the_plant_under_asan_and_ubsan_in_importers_we_did_not_write(tmp_path, fmi, interface):
    """fmusim (FMI 3, co-simulation and model exchange with CVODE) and FMUComplianceChecker (FMI 2)
    run the plant built with ASan and UBSan on thrust and rudder steps, with nothing reported."""
    tool = fmi_tools.FMUSIM if fmi == 3 else fmi_tools.FMUCHECK
    if why := fmi_tools.missing(tool):
        pytest.skip(why)
    fmu = build_fmu(fmi, tmp_path / "fmu", sanitize=True)[0]
    inputs = tmp_path / "in.csv"
    inputs.write_text("time,T,delta\n0.0,0.4,0.0\n1.0,0.4,0.3\n2.0,0.0,-0.3\n3.0,0.0,0.0\n")
    env, out = fmi_tools.sanitizer_env(), tmp_path / "out.csv"
    if fmi == 3:
        args = [str(tool), "--interface-type", interface, "--stop-time", "3", "--output-interval", "0.01",
                "--input-file", str(inputs), "--output-file", str(out)] + (["--solver", "cvode"] if interface == "me"
                                                                           else [])
    else:
        args = [str(tool), "-k", interface, "-h", "0.001", "-s", "3", "-i", str(inputs), "-o", str(out)]
    run = subprocess.run([*args, str(fmu)], capture_output=True, text=True, env=env, timeout=120)
    text = run.stdout + run.stderr
    assert "AddressSanitizer" not in text and "runtime error" not in text, text[-3000:]
    if fmi == 3:
        assert run.returncode == 0, text[-3000:]
    else:
        assert fmi_tools.fmucheck_summary(text) == {"fmu": 0, "warnings": 0, "errors": 0}, text[-3000:]
    x = np.genfromtxt(out, delimiter=",", names=True)["x"]
    assert x[-1] > 0.1  # the craft moved under the thrust it was given
