"""The FxTSMC in closed loop with the hovercraft FMU: the paper scenario, the fixed-time property
over a Monte Carlo of initial conditions, robustness, the vehicle mode, and divergence."""

from __future__ import annotations

import copy
import itertools
import math
import random
import tomllib

import numpy as np
import pytest
from conftest import log_messages

from controller_runtime.control.bounds import lemma1_bound, theorem3_bound
from controller_runtime.log.metrics import run_metrics
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import BUILTIN_DIR, load_scenario, parse_scenario


def _scenario_data(name: str) -> dict:
    return tomllib.loads((BUILTIN_DIR / f"{name}.toml").read_text())


def random_initial_states(n: int, seed: int = 1, min_speed: float = 1e-3, max_speed: float = 5.0) -> list[dict]:
    """On the paper reference's start, moving with it plus a velocity error of log-uniform size in
    [min, max] m/s in a random direction, with a random heading: initial velocity errors over more
    than three decades. Above about 6 m/s some directions are no longer held by a 1 kHz
    zero-order-hold loop (they diverge, as SPEC section 8 says of y(0) = -1 m), so 5 m/s is the top."""
    rng = random.Random(seed)
    states = []
    for _ in range(n):
        speed = 10 ** rng.uniform(math.log10(min_speed), math.log10(max_speed))
        angle, heading = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)
        u_ref, v_ref = 0.1 * math.sin(heading), 0.1 * math.cos(heading)  # the reference's velocity at t = 0
        states.append({"x": 0.0, "y": 0.0, "theta": heading, "u": u_ref + speed * math.cos(angle),
                       "v": v_ref + speed * math.sin(angle), "r": 0.0})
    return states


def settling(initial: dict, controller: str, fmu3) -> tuple[float, float]:
    """(initial velocity error, settling time of max(|e_u|, |e_v|, |S1|, |S2|) < 1e-3) of one run."""
    data = _scenario_data("paper")
    data.update(initial=initial, duration=4.5)
    if controller != "fxtsmc":
        data["controller"] = {"type": controller}
    r = run_cosim(parse_scenario(data), fmu_path=fmu3, log=False).result
    settle = max(r["settling_velocity_s"], r["settling_surfaces_s"])
    return r["initial_velocity_error_mps"], settle


def table(rows: list[tuple[str, np.ndarray, np.ndarray]], bins: list[float]) -> list[str]:
    """Median and max settling time per decade of initial error, one column per controller."""
    head = "".join(f"{name + ' median / max [s]':>34}" for name, _, _ in rows)
    lines = [f"  {'initial error [m/s]':<22}{'runs':>6}{head}"]
    for lo, hi in itertools.pairwise(bins):
        cells, count = [], 0
        for _, errors, times in rows:
            sel = np.sort(times[(errors >= lo) & (errors < hi)])
            count = sel.size
            cells.append(f"{sel[sel.size // 2]:>10.3f} / {sel[-1]:<10.3f}" if sel.size else "-")
        if count:
            lines.append(f"  [{lo:7.0e}, {hi:7.0e})    {count:>6}" + "".join(f"{c:>34}" for c in cells))
    return lines


def test_paper_scenario_settles_before_the_theorem_3_bound(tmp_path, fmu3):
    scenario = load_scenario("paper")
    result = run_cosim(scenario, tmp_path / "paper.mcap", fmu_path=fmu3)
    assert result.status == "completed"
    ticks = read_run(result.log_path).ticks
    m = run_metrics(ticks)
    bound = theorem3_bound(scenario.config.controller)
    assert bound == pytest.approx(4.0)
    assert m["settling_surfaces_s"] < lemma1_bound(scenario.config.controller)
    assert m["settling_velocity_s"] < bound
    assert m["settling_position_s"] < bound
    late = ticks["t"] >= bound
    for field in ("x_e", "y_e", "e_u", "e_v", "s1", "s2"):
        assert np.abs(ticks[field][late]).max() < 1e-3, field
    # the paper's claims: velocity errors start at tens of m/s and converge before 1 s... within 2 s here
    assert np.hypot(ticks["e_u"][0], ticks["e_v"][0]) > 10


def test_fixed_time_settling_over_200_initial_conditions(fmu3, capsys):
    initial = random_initial_states(200, seed=7)
    fx = np.array([settling(s, "fxtsmc", fmu3) for s in initial])
    ft = np.array([settling(s, "finite_time_tsmc", fmu3) for s in initial])
    errors, fx_settle, ft_settle = fx[:, 0], fx[:, 1], ft[:, 1]
    with capsys.disabled():
        print("\nsettling time of max(|e_u|, |e_v|, |S1|, |S2|) < 1e-3, 200 initial conditions:")
        print("\n".join(table([("FxTSMC", errors, fx_settle), ("finite-time TSMC", errors, ft_settle)],
                              [1e-4, 1e-3, 1e-2, 1e-1, 1, 10])))
    assert errors.max() / errors.min() > 1e3  # the initial errors span more than three decades
    bound = theorem3_bound(load_scenario("paper").config.controller)
    assert np.all(fx_settle < bound), f"worst FxTSMC settling {fx_settle.max():.3f} s"
    # the finite-time baseline's settling time grows with the initial error (rank correlation)
    rank = lambda a: np.argsort(np.argsort(a))  # noqa: E731
    rho = np.corrcoef(rank(errors), rank(ft_settle))[0, 1]
    assert rho > 0.8, rho
    top = errors > 1.0  # the top decade: the fixed-time design settles faster, and always
    assert np.median(fx_settle[top]) < np.median(ft_settle[top])
    assert fx_settle[top].max() < ft_settle[top].max()


@pytest.mark.parametrize(("mass", "friction"), [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)])
def test_errors_stay_bounded_with_disturbances_and_20_percent_mismatch(tmp_path, fmu3, mass, friction):
    """Bound checked: after 2 T_max = 4 s, position error < 1 mm, velocity error < 1 cm/s and
    |S| < 0.05 m/s, with F_wu = 0.05 + 0.05 sin 2t N, F_wv = -0.03 + 0.03 sin 1.5t N,
    M_wr = 0.002 sin t N m and the plant's mass, inertia and friction off by +-20 %."""
    data = _scenario_data("paper")
    data["model_mismatch"] = {"mass": mass, "friction": friction}
    data["disturbance"] = {"F_wu": {"constant": 0.05, "amplitude": 0.05, "omega": 2.0},
                           "F_wv": {"constant": -0.03, "amplitude": 0.03, "omega": 1.5},
                           "M_wr": {"amplitude": 0.002, "omega": 1.0}}
    result = run_cosim(parse_scenario(data), tmp_path / "robust.mcap", fmu_path=fmu3)
    assert result.status == "completed"
    ticks = read_run(result.log_path).ticks
    late = ticks["t"] >= 4.0
    assert np.hypot(ticks["x_e"], ticks["y_e"])[late].max() < 1e-3
    assert np.hypot(ticks["e_u"], ticks["e_v"])[late].max() < 1e-2
    assert max(np.abs(ticks["s1"][late]).max(), np.abs(ticks["s2"][late]).max()) < 0.05


def test_vehicle_scenario_tracks_within_its_limits(tmp_path, fmu3):
    scenario = load_scenario("vehicle")
    result = run_cosim(scenario, tmp_path / "vehicle.mcap", fmu_path=fmu3)
    assert result.status == "completed"
    ticks = read_run(result.log_path).ticks
    assert ticks["thrust"].min() >= 0.0 and ticks["thrust"].max() <= scenario.limits.T_max
    assert np.abs(ticks["delta"]).max() <= scenario.limits.delta_max
    late = ticks["t"] >= 30.0
    rms = math.sqrt(np.mean((ticks["x_e"] ** 2 + ticks["y_e"] ** 2)[late]))
    assert rms < 0.5, f"RMS position error after 30 s: {rms:.3f} m on a 3 m circle"


def test_a_start_the_control_rate_cannot_hold_is_reported_as_divergence(tmp_path, fmu3):
    data = copy.deepcopy(_scenario_data("paper"))
    data["initial"]["y"] = -1.0  # SPEC section 8: unstable at 1 kHz
    result = run_cosim(parse_scenario(data), tmp_path / "diverged.mcap", fmu_path=fmu3)
    assert result.status == "diverged" and result.exit_code == 3
    assert "tick" in result.message
    record = read_run(result.log_path)
    assert record.complete
    assert 0 < record.ticks.size < 10_000
    assert all(np.isfinite(record.ticks[f]).all() for f in record.ticks.dtype.names)  # no NaN written
    assert any("diverged" in m for m in log_messages(record))
