"""Sobol' indices from the saltelli design: against the Ishigami function's analytic indices
(the standard test of sensitivity estimators: Ishigami & Homma 1990, a = 7, b = 0.1), and from a
real `acv sweep` whose table has a key the controller never reads (Table 2's lambda, recorded
and unused: docs/spec.md §6), which must explain nothing."""

from __future__ import annotations

import csv
import math

import numpy as np
from conftest import acv_run
from SALib.analyze import sobol as salib_sobol

from controller_runtime.sweep import load_sweep
from controller_runtime.sweep.sensitivity import sobol_indices

A, B = 7.0, 0.1
_V = A**2 / 8 + B * math.pi**4 / 5 + B**2 * math.pi**8 / 18 + 0.5
_V1 = 0.5 * (1 + B * math.pi**4 / 5) ** 2
_V2 = A**2 / 8
_V13 = B**2 * math.pi**8 / 18 - B**2 * math.pi**8 / 50
ISHIGAMI = {"x1": (_V1 / _V, (_V1 + _V13) / _V), "x2": (_V2 / _V, _V2 / _V), "x3": (0.0, _V13 / _V)}


def test_the_estimators_find_the_ishigami_indices(tmp_path):
    path = tmp_path / "ishigami.toml"
    path.write_text('scenario = "paper"\n[sweep]\nmode = "saltelli"\nruns = 4096\nseed = 1\n[sweep.vary]\n'
                    + "".join(f'"initial.{k}" = {{ uniform = [-3.141592653589793, 3.141592653589793] }}\n'
                              for k in ("u", "v", "r")))
    spec = load_sweep(path, progress=lambda *a: None)
    assert len(spec.rows) == 4096 * 5
    x = np.array([[spec.rows[i][f"initial.{k}"] for k in ("r", "u", "v")] for i in range(len(spec.rows))])
    f = np.sin(x[:, 1]) + A * np.sin(x[:, 2]) ** 2 + B * x[:, 0] ** 4 * np.sin(x[:, 1])  # u = x1, v = x2, r = x3
    ind = sobol_indices(["initial.r", "initial.u", "initial.v"], f, 4096, seed=3)
    for j, name in ((1, "x1"), (2, "x2"), (0, "x3")):
        s1, st = ISHIGAMI[name]
        assert abs(ind.first[j] - s1) < 0.03 and abs(ind.total[j] - st) < 0.03, (name, ind.first[j], ind.total[j])
        assert ind.first_ci[j, 0] - 0.01 <= s1 <= ind.first_ci[j, 1] + 0.01, (name, ind.first_ci[j])
    assert ind.dropped == 0


def test_the_first_order_intervals_are_as_narrow_as_salibs_on_the_same_rows():
    """The same runs analysed by SALib (its own row order: A, AB_1..AB_d, B per base row): its
    intervals are z * the bootstrap's standard deviation; ours the bootstrap's percentiles."""
    n, d = 2048, 3
    rng = np.random.default_rng(7)
    a, b = rng.uniform(-math.pi, math.pi, (n, d)), rng.uniform(-math.pi, math.pi, (n, d))
    ab = np.repeat(a[None], d, axis=0)
    for i in range(d):
        ab[i, :, i] = b[:, i]
    ishigami = lambda x: np.sin(x[..., 0]) + A * np.sin(x[..., 1]) ** 2 + B * x[..., 2] ** 4 * np.sin(x[..., 0])  # noqa: E731
    fa, fb, fab = ishigami(a) + 10.0, ishigami(b) + 10.0, ishigami(ab) + 10.0  # an offset, as a RMS error has
    ours = sobol_indices(["x1", "x2", "x3"], np.concatenate([fa, fb, fab.ravel()]), n, seed=1)
    y = np.column_stack([fa, *fab, fb]).ravel()
    problem = {"num_vars": d, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * d}
    theirs = salib_sobol.analyze(problem, y, calc_second_order=False, num_resamples=1000, conf_level=0.95, seed=1)
    assert np.allclose(ours.first, theirs["S1"], atol=1e-9)
    widths = (ours.first_ci[:, 1] - ours.first_ci[:, 0]) / (2 * theirs["S1_conf"])
    assert np.all((widths > 1 / 1.3) & (widths < 1.3)), widths


def test_a_sweep_with_an_analysis_table_writes_indices_and_an_unused_key_explains_nothing(tmp_path):
    text = ('scenario = "paper"\n[overrides]\nduration = 3.0\n"initial.x" = 0.0\n"initial.y" = 0.0\n"initial.u" = 1.0\n'
            '[sweep]\nmode = "saltelli"\nruns = 16\nseed = 4\n'
            '[sweep.vary]\n"controller.alpha" = { uniform = [3.0, 5.0] }\n"controller.lam" = { uniform = [0.5, 1.0] }\n'
            '[analysis]\nsobol_indices = ["rms_position_m", "settling_velocity_s"]\n')
    (tmp_path / "s.toml").write_text(text)
    run = acv_run("sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--workers", "2", timeout=600)
    assert run.returncode == 0, run.stderr
    assert "Sobol' indices" in run.stdout and (tmp_path / "out" / "sensitivity.png").stat().st_size > 10_000
    with open(tmp_path / "out" / "sensitivity.csv") as f:
        lines = list(csv.DictReader(f))
    assert {(r["result"], r["key"]) for r in lines} == {(c, k) for c in ("rms_position_m", "settling_velocity_s")
                                                        for k in ("controller.alpha", "controller.lam")}
    for r in lines:
        if r["key"] == "controller.lam":  # f_AB == f_A run for run: exactly zero
            assert float(r["ST"]) == 0.0 and float(r["S1"]) == 0.0, r
        else:
            assert float(r["ST"]) > 0.5, r  # alpha is the only key that acts
    assert int(lines[0]["base_rows_used"]) + int(lines[0]["base_rows_dropped"]) == 16
    # an analysis changed on a sweep that has run: the rows are the same, so none runs again
    (tmp_path / "s.toml").write_text(text.replace('"settling_velocity_s"]', '"rms_velocity_mps"]'))
    again = acv_run("sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--workers", "1")
    assert again.returncode == 0 and "all 64 runs were already in" in again.stdout, again.stdout + again.stderr
    assert "rms_velocity_mps" in (tmp_path / "out" / "sensitivity.csv").read_text()


def test_an_analysis_needs_the_saltelli_design(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('scenario = "paper"\n[sweep]\nmode = "sobol"\nruns = 8\n[sweep.vary]\n'
                    '"controller.alpha" = { uniform = [3.0, 5.0] }\n[analysis]\nsobol_indices = ["rms_position_m"]\n')
    run = acv_run("sweep", str(path), "--out", str(tmp_path / "out"))
    assert run.returncode == 2 and "needs sweep.mode = \"saltelli\"" in run.stderr
    path.write_text(path.read_text().replace('"sobol"', '"saltelli"').replace("rms_position_m", "rms_m"))
    run = acv_run("sweep", str(path), "--out", str(tmp_path / "out"))
    assert run.returncode == 2 and "'rms_m' is no results column" in run.stderr
