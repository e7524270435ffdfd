"""`acv sweep` as a user runs it, on Dask's LocalCluster in worker processes: the same table from
1 and 2 workers, a killed sweep resumed to the same table, bad sweep files refused by key before
anything runs, a diverging run kept as a row; and the paper's fixed-time claim over 200 initial
conditions with the finite-time baseline beside it, the Monte Carlo of the paper's Fig. 3-7
claims, read from the results the sweep wrote (pyarrow)."""

from __future__ import annotations

import json
import math
import random

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import ROOT, acv_run

from controller_runtime.control.bounds import theorem3_bound, underactuated_bounds
from controller_runtime.scenario import load_scenario

SMALL = """scenario = "paper"
[overrides]
duration = 1.0
[sweep]
mode = "random"
runs = 6
seed = 3
[sweep.vary]
"initial.u" = { uniform = [-1.0, 1.0] }
"initial.v" = { normal = [0.0, 0.5] }
"controller.type" = ["fxtsmc", "finite_time_tsmc"]
"""


def _sweep(tmp_path, text: str, out: str, *extra: str, timeout: float = 600):
    path = tmp_path / f"{out}.toml"
    path.write_text(text)
    return acv_run("sweep", str(path), "--out", str(tmp_path / out), *extra, timeout=timeout)


def _table(tmp_path, out: str) -> dict[str, list]:
    return pq.read_table(tmp_path / out / "results.parquet").to_pydict()


def test_one_and_two_workers_give_the_same_table(tmp_path):
    one = _sweep(tmp_path, SMALL, "one", "--workers", "1")
    two = _sweep(tmp_path, SMALL, "two", "--workers", "2")
    assert one.returncode == 0 and two.returncode == 0, one.stderr + two.stderr
    a, b = _table(tmp_path, "one"), _table(tmp_path, "two")
    assert a["run"] == list(range(6)) and set(a) >= {"initial.u", "initial.v", "controller.type", "status",
                                                       "settling_surfaces_s", "rms_position_m", "peak_delta"}
    for column in a:
        if column != "wall_s":
            assert a[column] == b[column], column  # deterministic given the row
    assert set(a["controller.type"]) <= {"fxtsmc", "finite_time_tsmc"}
    assert (tmp_path / "one" / "summary.png").stat().st_size > 10_000
    assert (tmp_path / "one" / "sweep.toml").read_text() == SMALL


def test_a_killed_sweep_runs_only_what_is_missing(tmp_path):
    assert _sweep(tmp_path, SMALL, "full", "--workers", "1").returncode == 0
    full = _table(tmp_path, "full")
    journal = (tmp_path / "full" / "rows.jsonl").read_text().splitlines()
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "sweep.toml").write_text(SMALL)
    (tmp_path / "cut" / "rows.jsonl").write_text("\n".join(journal[:3]) + "\n" + journal[3][:20])  # killed mid-line
    again = _sweep(tmp_path, SMALL, "cut", "--workers", "1")
    assert again.returncode == 0, again.stderr
    assert "6 runs (3 already in" in again.stdout and "3 runs in" in again.stdout
    cut = _table(tmp_path, "cut")
    for column in full:
        if column != "wall_s":
            assert cut[column] == full[column], column
    other = _sweep(tmp_path, SMALL.replace("seed = 3", "seed = 4"), "cut", "--workers", "1")
    assert other.returncode == 2 and "holds the results of another sweep" in other.stderr


@pytest.mark.parametrize(("change", "message"), [
    (('"initial.u"', '"initial.z"'), "unknown key initial.z"),
    (("uniform = [-1.0, 1.0]", "uniform = [1.0, -1.0]"), "sweep.vary.initial.u.uniform = [low, high] needs low < high"),
    (("mode = \"random\"", "mode = \"grid\""), "draws at random: use mode = \"random\""),
    (('["fxtsmc", "finite_time_tsmc"]', '["fxtsmc", "lqr"]'), "controller.type"),
    (("duration = 1.0", "duration = -1.0"), "duration must be a number > 0"),
    (("runs = 6", "runs = 0"), "sweep.runs must be 1.."),
    (("seed = 3", "seed = 3\nwhat = 1"), "unknown key sweep.what"),
])
def test_a_bad_sweep_file_is_refused_by_key_before_anything_runs(tmp_path, change, message):
    run = _sweep(tmp_path, SMALL.replace(*change), "bad")
    assert run.returncode == 2, run.stdout + run.stderr
    assert message in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "bad").exists()


def test_a_diverging_run_is_a_row_not_a_crash(tmp_path):
    text = ('scenario = "paper"\n[overrides]\nduration = 2.0\n[sweep]\nmode = "grid"\n[sweep.vary]\n'
            '"initial.y" = [-0.5, -1.0]\n')  # docs/spec.md §8: from y(0) = -1 m a 1 kHz loop diverges
    run = _sweep(tmp_path, text, "div", "--workers", "1")
    assert run.returncode == 0, run.stderr
    table = _table(tmp_path, "div")
    assert table["status"] == ["completed", "diverged"]
    assert "diverged" in table["message"][1] and "tick" in table["message"][1]


def _initial_states(n: int, seed: int) -> list[dict]:
    """On the paper reference's start, moving with it plus a velocity error of log-uniform size in
    [1e-3, 5] m/s in a random direction, with a random heading (errors over more than three
    decades; above about 6 m/s a 1 kHz zero-order-hold loop no longer holds some directions)."""
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        speed = 10 ** rng.uniform(-3.0, math.log10(5.0))
        angle, heading = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)
        out.append({"x": 0.0, "y": 0.0, "theta": heading, "u": 0.1 * math.sin(heading) + speed * math.cos(angle),
                    "v": 0.1 * math.cos(heading) + speed * math.sin(angle), "r": 0.0})
    return out


def test_fixed_time_settling_over_200_initial_conditions_with_the_finite_time_baseline(tmp_path, capsys):
    initial = ", ".join("{" + ", ".join(f"{k} = {v!r}" for k, v in s.items()) + "}" for s in _initial_states(200, 7))
    text = (f'scenario = "paper"\n[overrides]\nduration = 4.5\n[sweep]\nmode = "grid"\n[sweep.vary]\n'
            f'"controller.type" = ["fxtsmc", "finite_time_tsmc"]\ninitial = [{initial}]\n')
    run = _sweep(tmp_path, text, "mc", "--workers", "2", timeout=900)
    assert run.returncode == 0, run.stderr
    t = _table(tmp_path, "mc")
    assert len(t["run"]) == 400 and set(t["status"]) == {"completed"}
    kind = np.array(t["controller.type"])
    errors = np.array(t["initial_velocity_error_mps"])
    settle = np.maximum(np.array(t["settling_velocity_s"]), np.array(t["settling_surfaces_s"]))
    fx, ft = kind == "fxtsmc", kind == "finite_time_tsmc"
    assert np.array_equal(errors[fx], errors[ft])  # the same 200 starts for both
    bound = theorem3_bound(load_scenario("paper").config.controller)
    with capsys.disabled():
        print(f"\nFxTSMC over 200 starts (|e(0)| {errors.min():.1e} .. {errors.max():.1f} m/s): worst settling "
              f"{settle[fx].max():.3f} s, bound {bound:g} s; finite-time TSMC worst {settle[ft].max():.3f} s")
    assert errors.max() / errors.min() > 1e3
    assert np.all(settle[fx] < bound), f"worst FxTSMC settling {settle[fx].max():.3f} s"
    rank = lambda a: np.argsort(np.argsort(a))  # noqa: E731
    assert np.corrcoef(rank(errors[ft]), rank(settle[ft]))[0, 1] > 0.8  # finite time: grows with the error
    top = errors[fx] > 1.0
    assert np.median(settle[fx][top]) < np.median(settle[ft][top]) and settle[fx][top].max() < settle[ft][top].max()
    assert json.loads((tmp_path / "mc" / "rows.jsonl").read_text().splitlines()[0])["status"] == "completed"


def test_vehicle_mode_from_scattered_starts_settles_the_yaw_rate_surface_within_its_bound(tmp_path, capsys):
    """The vehicle Monte Carlo (docs/sweeps/vehicle_starts.toml, fewer and shorter runs): from
    position errors up to ~2 m and any heading, every command within the limits, S2 settled
    within T_S."""
    text = (ROOT / "docs" / "sweeps" / "vehicle_starts.toml").read_text()
    text = text.replace("runs = 100", "runs = 8").replace("duration = 40.0", "duration = 30.0")
    run = _sweep(tmp_path, text, "vehicle", "--workers", "2", timeout=600)
    assert run.returncode == 0, run.stderr
    assert "S2 by position error [m]" in run.stdout and "36.7 s" in run.stdout
    t = _table(tmp_path, "vehicle")
    t_s = underactuated_bounds(load_scenario("vehicle").config.controller)[0]
    with capsys.disabled():
        print(f"\nvehicle mode, 8 starts (position error {min(t['initial_position_error_m']):.2f} .. "
              f"{max(t['initial_position_error_m']):.2f} m): S2 settled at worst {max(t['settling_s2_s']):.2f} s, "
              f"bound T_S {t_s:.1f} s")
    assert set(t["status"]) == {"completed"}
    assert max(t["peak_thrust"]) <= 2.0 and max(t["peak_delta"]) <= 0.5
    assert max(t["initial_position_error_m"]) > 1.0
    assert max(t["settling_s2_s"]) < t_s
