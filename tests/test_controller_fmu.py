"""The scenario's controller as an FMU (acv fmu build --controller), checked from outside: FMPy's
validator, the tick loop's own commands bit for bit through fmpy, the Reference-FMUs fmusim (FMI 3)
and FMUComplianceChecker (FMI 2) running it on a logged flight, the same runs under ASan and UBSan,
bad parameter values and calls refused with a logged message naming them, a rebuild from its own
sources, and the controllers that exist only in Python refused by name."""

from __future__ import annotations

import copy
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import acv_run
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from helpers import fmi_tools

from controller_runtime.export.controller_fmu import build_controller_fmu
from controller_runtime.export.parameters import PYTHON_ONLY, refusal
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.plant_fmu import fmi2_callbacks, unique_name
from controller_runtime.scenario import load_scenario
from controller_runtime.scenario.loader import builtin_scenarios

# every law, allocation, reaching mode and reference the C controller has (tests/test_native_loop.py's)
CASES = {
    "paper": {},
    "finite-time": {"controller.type": "finite_time_tsmc"},
    "boundary-layer-heading": {"controller.type": "boundary_layer_smc", "controller.allocation": "heading",
                               "controller.turn_thrust": 0.4, "actuator_mode": "vehicle"},
    "heading-finite-time": {"controller.type": "finite_time_tsmc", "controller.allocation": "heading",
                            "controller.heading_gain": 0.8, "controller.yaw_damping": 0.3, "actuator_mode": "vehicle"},
    "force-reaching": {"controller.reaching": "force", "controller.allocation": "vectored"},
    "figure-eight": {"reference.type": "figure_eight", "controller.type": "finite_time_tsmc"},
    "circle-mismatch": {"scenario": "paper_circle", "model_mismatch.mass": 1.2, "model_mismatch.friction": 0.8},
    "divider": {"rate": 500.0},
}
OUTPUTS = {"T": "thrust", "delta": "delta", "s1": "s1", "s2": "s2", "x_d": "x_d", "y_d": "y_d"}
STATE = ("x", "y", "theta", "u", "v", "r")
DURATION = 1.0


def _scenario(case: str):
    over = dict(CASES[case])
    return load_scenario(over.pop("scenario", "paper"), overrides={"duration": DURATION, **over})


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """case, FMI version, sanitized -> the controller FMU, each built once for the module."""
    cache: dict[tuple[str, int, bool], Path] = {}

    def get(case: str, fmi: int, sanitize: bool = False) -> Path:
        key = (case, fmi, sanitize)
        if key not in cache:
            out = tmp_path_factory.mktemp(f"{case}-{fmi}{'-san' if sanitize else ''}")
            cache[key] = build_controller_fmu(_scenario(case), fmi, out, sanitize=sanitize)[0]
        return cache[key]

    return get


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """case -> the ticks of its acv sim run (the C tick loop, equal to Python's bit for bit)."""
    cache = {}

    def get(case: str):
        if case not in cache:
            path = tmp_path_factory.mktemp(f"sim-{case}") / "run.mcap"
            cache[case] = read_run(run_cosim(_scenario(case), path).log_path).ticks
        return cache[case]

    return get


class Instance:
    """The controller FMU through fmpy, messages kept: FMI 3 or FMI 2 co-simulation."""

    def __init__(self, fmu: Path, name: str = "controller") -> None:
        self.unzip = extract(str(fmu))
        self.md = read_model_description(self.unzip)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[str] = []
        self.v3 = self.md.fmiVersion.startswith("3")
        common = {"guid": self.md.guid, "unzipDirectory": self.unzip,
                  "modelIdentifier": self.md.coSimulation.modelIdentifier}
        if self.v3:
            self.fmu = FMU3Slave(instanceName=name, **common)
            self.fmu.instantiate(logMessage=lambda env, status, category, message: self.messages.append(
                message.decode()))
        else:
            name = unique_name(name)
            self.fmu = FMU2Slave(instanceName=name, **common)
            self._cb = fmi2_callbacks(self, name)
            self.fmu.instantiate(callbacks=self._cb)
            self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def set(self, **values: float) -> None:
        setter = self.fmu.setFloat64 if self.v3 else self.fmu.setReal
        setter([self.vr[n] for n in values], list(values.values()))

    def get(self, *names: str) -> list[float]:
        getter = self.fmu.getFloat64 if self.v3 else self.fmu.getReal
        return list(getter([self.vr[n] for n in names]))

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("case", ["paper", "boundary-layer-heading", "circle-mismatch"])
def test_fmpy_validation_finds_no_problem(built, case, fmi):
    assert validate_fmu(str(built(case, fmi))) == []


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("case", CASES)
def test_the_fmu_gives_the_tick_loops_commands_bit_for_bit(built, flights, case, fmi):
    """Driven in the runtime's order (inputs, outputs, doStep of one period) on the logged states,
    every output equals the logged tick's, for every law, allocation, reaching mode and reference."""
    ticks, scenario = flights(case), _scenario(case)
    c = Instance(built(case, fmi))
    c.fmu.exitInitializationMode()
    got = np.empty((ticks.size, len(OUTPUTS)))
    h = 1.0 / scenario.rate
    for k, row in enumerate(ticks):
        c.set(**{n: float(row[n]) for n in STATE})
        got[k] = c.get(*OUTPUTS)
        c.step(k * h, h)
    c.close()
    for i, (name, field) in enumerate(OUTPUTS.items()):
        assert np.array_equal(got[:, i], ticks[field]), f"{name}: max |diff| {np.abs(got[:, i] - ticks[field]).max()}"


def _lookahead(scenario, ticks) -> np.ndarray:
    """What an importer that samples after each step records: the outputs of tick k+1 on the
    inputs of tick k (the integrals after tick k), from the Python controller itself."""
    ctrl, ref, r = scenario.build_controller(), scenario.build_reference(), [0.0] * 6
    h = 1.0 / scenario.rate
    out, seen = np.empty(ticks.size), None
    for k, row in enumerate(ticks):
        state = [float(row[n]) for n in STATE]
        ref.sample(k * h, r)
        out[k] = copy.deepcopy(ctrl).step(k * h, seen or state, r)[0]  # row 0: after initialization, on tick 0's
        ctrl.step(k * h, state, r)  # doStep takes tick k on the inputs set at t_k
        seen = state
    return out


def test_fmusim_runs_it_on_a_logged_flight_as_the_python_controller_computes(built, flights, tmp_path):
    if why := fmi_tools.missing(fmi_tools.FMUSIM):
        pytest.skip(why)
    ticks, scenario = flights("paper"), _scenario("paper")
    inputs = fmi_tools.write_inputs(tmp_path / "in.csv", ticks)
    run = fmi_tools.fmusim(built("paper", 3), tmp_path / "out.csv", ticks["t"][-1], 1.0 / scenario.rate, inputs)
    assert run.returncode == 0, run.stderr
    out = np.genfromtxt(tmp_path / "out.csv", delimiter=",", names=True)
    assert out.size == ticks.size
    expected = _lookahead(scenario, ticks)  # fmusim: inputs at t, doStep, record at t + h
    assert np.allclose(out["T"], expected, rtol=1e-13, atol=0.0), np.abs(out["T"] - expected).max()


def test_fmu_compliance_checker_finds_nothing_on_a_logged_flight(built, flights, tmp_path):
    if why := fmi_tools.missing(fmi_tools.FMUCHECK):
        pytest.skip(why)
    ticks = flights("paper")
    inputs = fmi_tools.write_inputs(tmp_path / "in.csv", ticks)
    run = fmi_tools.fmucheck(built("paper", 2), tmp_path / "out.csv", ticks["t"][-1], 1e-3, inputs)
    assert fmi_tools.fmucheck_summary(run.stdout + run.stderr) == {"fmu": 0, "warnings": 0, "errors": 0}
    assert "Simulation finished successfully" in run.stdout + run.stderr


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_run_under_asan_and_ubsan_is_clean(built, flights, tmp_path, fmi):
    tool = fmi_tools.FMUSIM if fmi == 3 else fmi_tools.FMUCHECK
    if why := fmi_tools.missing(tool):
        pytest.skip(why)
    fmu = built("paper", fmi, sanitize=True)
    with zipfile.ZipFile(fmu) as zf:
        so = next(n for n in zf.namelist() if n.endswith(".so"))
        zf.extract(so, tmp_path)
    needed = subprocess.run(["readelf", "-d", str(tmp_path / so)], capture_output=True, text=True).stdout
    assert "libasan" in needed and "libubsan" in needed, "the sanitized build is not instrumented"
    inputs = fmi_tools.write_inputs(tmp_path / "in.csv", flights("paper"))
    env = fmi_tools.sanitizer_env()
    run = (fmi_tools.fmusim(fmu, tmp_path / "o.csv", 0.999, 1e-3, inputs, env=env) if fmi == 3 else
           fmi_tools.fmucheck(fmu, tmp_path / "o.csv", 0.999, 1e-3, inputs, env=env))
    text = run.stdout + run.stderr
    assert "AddressSanitizer" not in text and "runtime error" not in text, text[-3000:]
    assert run.returncode == 0 if fmi == 3 else fmi_tools.fmucheck_summary(text)["errors"] == 0, text[-3000:]


@pytest.mark.parametrize(("name", "value", "words"), [
    ("nominal_m", -0.5, "nominal_m must be > 0 kg, got -0.5"),
    ("k_x", float("nan"), "k_x must be finite"),
    ("p_over_q", 0.4, "p_over_q must be in (0.5, 1)"),
    ("m_over_n", 1.0, "m_over_n must be > 1"),
    ("nominal_d_u", -0.1, "nominal_d_u must be >= 0"),
    ("omega", 0.0, "omega must be > 0 rad/s"),
])
def test_a_bad_parameter_value_is_refused_with_a_message_naming_it(built, name, value, words):
    c = Instance(built("paper", 3))
    with pytest.raises(FMICallException):
        c.set(**{name: value})
    assert any(words in m for m in c.messages), c.messages


@pytest.mark.parametrize("fmi", [2, 3])
def test_tunable_parameters_change_between_steps_fixed_ones_do_not(built, fmi):
    c = Instance(built("paper", fmi))
    c.fmu.exitInitializationMode()
    c.set(x=0.5, y=-0.5)
    c.step(0.0, 1e-3)
    before = c.get("x_d", "T")
    c.set(amplitude=0.2)  # the reference's amplitude, between steps
    after = c.get("x_d", "T")
    assert after[0] == pytest.approx(2 * before[0], rel=1e-12) and after[1] != before[1]
    with pytest.raises(FMICallException):
        c.set(period=2e-3)
    assert any("parameter period is fixed and cannot be set in state StepMode" in m for m in c.messages), c.messages


def test_a_step_that_is_not_a_whole_number_of_periods_is_an_error(built):
    c = Instance(built("paper", 3))
    c.fmu.exitInitializationMode()
    c.step(0.0, 3e-3)  # three periods in one step: fine
    with pytest.raises(FMICallException):
        c.step(3e-3, 1.5e-3)
    assert any("is not a whole number of control periods (period = 0.001 s)" in m for m in c.messages), c.messages


def test_a_diverging_loop_is_an_error_not_a_number(built):
    c = Instance(built("paper", 3))
    c.fmu.exitInitializationMode()
    c.set(u=1e300)
    with pytest.raises(FMICallException):
        c.get("T")
    assert any("the loop diverged" in m for m in c.messages), c.messages


def test_the_fmu_rebuilt_from_its_own_sources_gives_the_same_commands(built, flights, tmp_path):
    from fmpy.build import build_platform_binary

    fmu = built("paper", 3)
    root = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(root)
    so = next(root.glob("binaries/*/*.so"))
    needed = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True).stdout
    assert "libm.so" in needed, "the shipped binary does not link libm"
    so.unlink()
    (tmp_path / "cmake").mkdir()
    build_platform_binary(str(root), str(tmp_path / "cmake"))  # as another tool would: fmpy's defaults
    assert so.is_file()
    shutil.make_archive(str(tmp_path / "rebuilt"), "zip", root)
    rebuilt = (tmp_path / "rebuilt.zip").rename(tmp_path / "rebuilt.fmu")
    ticks = flights("paper")[:200]
    results = []
    for path in (fmu, rebuilt):
        c = Instance(path)
        c.fmu.exitInitializationMode()
        got = []
        for k, row in enumerate(ticks):
            c.set(**{n: float(row[n]) for n in STATE})
            got.append(c.get("T")[0])
            c.step(k * 1e-3, 1e-3)
        c.close()
        results.append(got)
    assert results[0] == results[1] == list(ticks["thrust"])


@pytest.mark.parametrize(("args", "words"), [
    (("--scenario", "vehicle"), "controller 'underactuated_fxtsmc' exists only in Python"),
    (("--scenario", "paper", "--fmi", "3"), None),
])
def test_controllers_without_a_c_version_are_refused_by_name(tmp_path, args, words):
    run = acv_run("fmu", "build", "--controller", *args, "--out", str(tmp_path))
    if words is None:
        assert run.returncode == 0 and (tmp_path / "AcvController-paper-fmi3.fmu").is_file(), run.stderr
    else:
        assert run.returncode == 2 and words in run.stderr and "Traceback" not in run.stderr, run.stderr
        assert not list(tmp_path.glob("*.fmu"))


@pytest.mark.parametrize(("table", "words"), [
    ('actuator_mode = "vehicle"\n[controller]\ntype = "nmpc"\n',
     "controller 'nmpc' exists only in Python: it solves a nonlinear program"),
    ('[controller]\ntype = "pid"\n', "controller 'pid' exists only in Python"),
    ('[reference]\ntype = "line"\n', "reference 'line' has no C version"),
    ("[excitation]\nthrust = 0.1\n", "[excitation] adds to the commands outside the controller"),
])
def test_scenarios_the_fmu_cannot_hold_are_refused_naming_why(tmp_path, table, words):
    config = tmp_path / "s.toml"
    config.write_text('extends = "paper"\n' + table)
    run = acv_run("fmu", "build", "--controller", "--config", str(config), "--out", str(tmp_path))
    assert run.returncode == 2 and words in run.stderr and "Traceback" not in run.stderr, run.stderr


def test_calls_out_of_the_standards_state_machine_are_refused_naming_the_state(built):
    c = Instance(built("paper", 3))
    with pytest.raises(FMICallException):
        c.step(0.0, 1e-3)  # still in Initialization Mode
    assert any("fmi3DoStep must not be called in state InitializationMode" in m for m in c.messages), c.messages
    c = Instance(built("paper", 3))
    with pytest.raises(FMICallException):
        c.set(T=1.0)
    assert any("variable T is an output and cannot be set" in m for m in c.messages), c.messages


@pytest.mark.parametrize("name", builtin_scenarios())
def test_every_built_in_scenario_with_a_c_controller_builds_and_passes_both_checkers(tmp_path, name):
    """Each built-in scenario either has a controller that exists only in Python, refused by
    name, or gives both FMUs, which fmpy's validator, fmusim and FMUComplianceChecker pass."""
    scenario = load_scenario(name)
    if why := refusal(scenario):
        assert scenario.controller_type in PYTHON_ONLY and scenario.controller_type in why
        return
    for fmi in (2, 3):
        fmu = build_controller_fmu(scenario, fmi, tmp_path)[0]
        assert validate_fmu(str(fmu)) == []
        tool = fmi_tools.FMUSIM if fmi == 3 else fmi_tools.FMUCHECK
        if fmi_tools.missing(tool):
            continue
        period = 1.0 / scenario.rate
        run = (fmi_tools.fmusim(fmu, tmp_path / "o.csv", 0.5, period) if fmi == 3 else
               fmi_tools.fmucheck(fmu, tmp_path / "o.csv", 0.5, period))
        if fmi == 3:
            assert run.returncode == 0, run.stderr
        else:
            assert fmi_tools.fmucheck_summary(run.stdout + run.stderr) == {"fmu": 0, "warnings": 0, "errors": 0}
