"""The closed loop in masters this project did not write: FMPy's container FMU (acv export
container) run by fmpy.simulate_fmu gives acv sim's positions; the SSP (acv export ssp) passes the
SSP standard's schemas as FMPy reads them and runs in FMPy's Jacobi master, whose one-step delay
each way shows against acv sim as measured, and breaks the paper's gains as it breaks the Python
controller's coupled the same way."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import acv_run
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd, read_ssv

from controller_runtime.export.ssp import PARAMETERS
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.plant_fmu import PlantFMU
from controller_runtime.scenario import load_scenario
from fmu_plant.build import ensure_fmu


def _sim(name: str, tmp_path, duration: float | None = None):
    scenario = load_scenario(name, overrides={"duration": duration} if duration else None)
    return scenario, read_run(run_cosim(scenario, tmp_path / f"{name}.mcap").log_path).ticks


@pytest.mark.parametrize("name", ["paper", "paper_circle"])
def test_the_container_fmu_gives_acv_sims_positions(tmp_path, name):
    run = acv_run("export", "container", "--scenario", name, "--out", str(tmp_path / "loop.fmu"))
    assert run.returncode == 0, run.stderr
    scenario, ticks = _sim(name, tmp_path)
    res = simulate_fmu(str(tmp_path / "loop.fmu"), stop_time=scenario.duration, output_interval=1.0 / scenario.rate,
                       output=["plant.x", "plant.y", "controller.T"])
    assert len(res) == ticks.size + 1  # the container's t = 0 ... duration, the log's ticks before duration
    d = np.hypot(res["plant.x"][:-1] - ticks["x"], res["plant.y"][:-1] - ticks["y"])
    assert d.max() < 1e-9, f"{name}: {d.max():.3g} m"
    thrust = np.abs(res["controller.T"][:-1] - ticks["thrust"])
    assert thrust.max() < 1e-7 * np.abs(ticks["thrust"]).max(), f"{name}: {thrust.max():.3g} N apart"  # high gain
    assert np.ptp(ticks["x"]) + np.ptp(ticks["y"]) > 0.5  # the craft flew


def _ssp(name: str, tmp_path):
    out = tmp_path / f"{name}.ssp"
    run = acv_run("export", "ssp", "--scenario", name, "--out", str(out))
    assert run.returncode == 0, run.stderr
    read_ssd(str(out))  # validated against SystemStructureDescription.xsd
    return out, read_ssv(str(out), resource=PARAMETERS)  # and SystemStructureParameterValues.xsd


def test_the_ssp_holds_the_scenarios_plant_parameters_and_both_fmus(tmp_path):
    out, parameters = _ssp("paper_circle", tmp_path)
    scenario = load_scenario("paper_circle")
    assert {p.name: float(p.value) for p in parameters.parameters} == {
        f"plant.{k}": float(v) for k, v in scenario.plant_parameters().items()}
    system = read_ssd(str(out)).system
    assert [c.name for c in system.elements] == ["plant", "controller"]
    assert sorted((c.startElement, c.startConnector, c.endElement) for c in system.connections) == sorted(
        [("plant", n, "controller") for n in ("x", "y", "theta", "u", "v", "r")]
        + [("controller", "T", "plant"), ("controller", "delta", "plant")])


def test_fmpys_jacobi_master_flies_the_circle_one_step_late(tmp_path):
    """Each step of the master, the controller sees the plant's state of the step before, and its
    first step a state of zeros: against acv sim, 2.3 mm apart at most after 1 s (0.22 mm RMS),
    0.2 mm after 5 s; the measured figures, with room for another machine's last digits."""
    out, parameters = _ssp("paper_circle", tmp_path)
    scenario, ticks = _sim("paper_circle", tmp_path)
    h = 1.0 / scenario.rate
    res = simulate_ssp(str(out), stop_time=scenario.duration, step_size=h, parameter_set=parameters)
    n = ticks.size - 1  # the master's row k holds the values after its step k: tick k + 1's state
    d = np.hypot(res["plant.x"][:n] - ticks["x"][1:], res["plant.y"][:n] - ticks["y"][1:])
    t = ticks["t"][1:]
    after1, after5 = d[t >= 1.0], d[t >= 5.0]
    assert 1e-4 < after1.max() < 3e-3 and np.sqrt(np.mean(after1**2)) < 5e-4, (after1.max(), after1.std())
    assert after5.max() < 5e-4, after5.max()
    assert d[t < 0.05].max() > 1e-3  # the first steps on zero inputs: the difference is there, not hidden


def _jacobi_python(scenario) -> float:
    """The time the Python controller diverges when coupled as FMPy's master couples the FMUs
    (the controller on the state of the step before, the plant on the command of the step before,
    all connectors 0 at the start); inf if it does not."""
    ctrl, ref, r, h = scenario.build_controller(), scenario.build_reference(), [0.0] * 6, 1.0 / scenario.rate

    def command(c, k, state):
        ref.sample(k * h, r)
        return c.step(k * h, list(state), r)[:2]

    with PlantFMU(ensure_fmu(3), scenario.plant_parameters()) as plant:
        state, cmd = [0.0] * 6, (0.0, 0.0)
        for k in range(int(scenario.duration * scenario.rate)):
            plant.set_inputs(*cmd)
            plant.advance_to((k + 1) * h)
            out = list(plant.read_outputs()[:6])
            command(ctrl, k, state)  # its doStep takes tick k on what its inputs hold
            cmd, state = command(copy.deepcopy(ctrl), k + 1, state), out  # its outputs read after the step
            if abs(cmd[0]) > scenario.divergence.max_thrust:
                return k * h
    return float("inf")


def test_the_paper_gains_do_not_survive_the_jacobi_masters_delay(tmp_path):
    """The paper scenario's FxTSMC (k_y = 64 1/s, commands of 600 N at the start) diverges in
    FMPy's master at 0.16 s; so does the Python controller coupled the same way, so the cause is the
    coupling's one-step delay, not the FMU (the container, without the delay, is exact)."""
    out, parameters = _ssp("paper", tmp_path)
    scenario = load_scenario("paper", overrides={"duration": 0.5})
    with pytest.raises(FMICallException):
        simulate_ssp(str(out), stop_time=0.5, step_size=1e-3, parameter_set=parameters)
    diverged = _jacobi_python(scenario)
    assert 0.1 < diverged < 0.25, diverged


@pytest.mark.parametrize(("args", "out", "words"), [
    (("ssp", "--scenario", "vehicle_gusts"), "loop.ssp", "controller 'underactuated_fxtsmc' exists only in Python"),
    (("container", "--scenario", "vehicle"), "loop.fmu", "controller 'underactuated_fxtsmc' exists only in Python"),
    (("ssp", "--scenario", "paper"), "loop", "must end in .ssp"),
])
def test_loops_the_export_cannot_hold_are_refused_naming_why(tmp_path, args, out, words):
    run = acv_run("export", *args, "--out", str(tmp_path / out))
    assert run.returncode == 2 and words in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(("kind", "out"), [("ssp", "loop.ssp"), ("container", "loop.fmu")])
def test_a_loop_of_a_disturbed_scenario_is_refused(tmp_path, kind, out):
    config = tmp_path / "gusts.toml"
    config.write_text('extends = "paper"\n[disturbance]\nF_wu = 0.01\n')
    run = acv_run("export", kind, "--config", str(config), "--out", str(tmp_path / out))
    assert run.returncode == 2 and "[disturbance] drives the plant from the runtime" in run.stderr, run.stderr
    assert not (tmp_path / out).exists()
