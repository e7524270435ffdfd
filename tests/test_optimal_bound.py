"""bench/optimal_bound.py, the physical limit the README compares controllers with, checked two
ways: its optimal controls, held over each interval and flown on the real plant FMU (not the
bench's own CasADi model of eq. 3), reproduce its trajectory; and over the same window it tracks
at least as well as our underactuated FxTSMC does in `acv sim` (a feasible controller cannot beat
an optimum of the same plant and limits)."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
from conftest import ROOT

from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.plant_fmu import PlantFMU
from controller_runtime.scenario import load_scenario, with_overrides
from fmu_plant.build import ensure_fmu

pytest.importorskip("casadi", reason="CasADi (the test extras) solves the optimal-control problem")
SPEC = importlib.util.spec_from_file_location("optimal_bound", ROOT / "bench" / "optimal_bound.py")
optimal_bound = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(optimal_bound)
DURATION, DT = 6.0, 0.05


@pytest.fixture(scope="module")
def solved():
    scenario = with_overrides(load_scenario("vehicle_gusts"), duration=DURATION)  # gusts and mismatch: all of it
    return scenario, optimal_bound.solve(scenario, DT)


def test_the_optimal_controls_fly_the_fmu_along_the_optimal_trajectory(solved):
    scenario, r = solved
    assert r["status"] == "solved"
    u = r["u"]
    assert np.all(u[0] >= -1e-7) and np.all(u[0] <= scenario.limits.T_max + 1e-7)  # IPOPT relaxes bounds by 1e-8
    assert np.all(np.abs(u[1]) <= scenario.limits.delta_max + 1e-7)
    signals = scenario.disturbance.signals()
    sub = 50  # the disturbance changed every 1 ms, as acv sim's plant sees it
    flown = [list(scenario.initial)]
    with PlantFMU(ensure_fmu(scenario.fmu.fmi), scenario.plant_parameters()) as plant:
        for k in range(r["n"]):
            for j in range(sub):
                t = (k + j / sub) * DT
                plant.set_inputs(float(u[0, k]), float(u[1, k]), *(s.at(t) for s in signals))
                plant.advance_to(t + DT / sub)
            flown.append(list(plant.read_outputs())[:6])
    flown = np.array(flown).T
    gap = np.hypot(flown[0] - r["x"][0], flown[1] - r["x"][1])
    assert gap.max() < 2e-3, f"the FMU leaves the optimal path by {gap.max():.2e} m"  # tanh(v/1e-3) vs sign, RK4


def test_the_optimum_is_no_worse_than_our_controller(solved, tmp_path):
    scenario, r = solved
    ticks = read_run(
        run_cosim(scenario, tmp_path / "ours.mcap").log_path).ticks
    late = ticks["t"] >= DURATION / 2
    ours = math.sqrt(float(np.mean(ticks["x_e"][late] ** 2 + ticks["y_e"][late] ** 2)))
    assert r["rms_late"] <= ours, (r["rms_late"], ours)
