"""The rows a sweep draws, checked as a statistician would before trusting a study on them: no
correlation between varied keys, each key's values from its declared distribution
(Kolmogorov-Smirnov, scipy), choices in their shares (chi-squared), a Latin hypercube that
fills every stratum once, and a Sobol' design measurably more even than random draws (scipy's
centred L2 discrepancy). The sweep before this was fixed drew every key of a row from the same
number: corr(u, v) was 1.000, which the first test here fails on."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.stats import qmc

from controller_runtime.errors import ConfigError
from controller_runtime.sweep import load_sweep

BOX = {"initial.u": (-4.0, 4.0), "initial.v": (-4.0, 4.0), "initial.theta": (-3.14159, 3.14159)}
CHOICES = ("fxtsmc", "finite_time_tsmc", "underactuated_fxtsmc")


def _file(tmp_path, mode: str, runs: int, seed: int = 2020, extra: str = "") -> str:
    vary = "".join(f'"{k}" = {{ uniform = [{a}, {b}] }}\n' for k, (a, b) in BOX.items())
    text = (f'scenario = "paper"\n[overrides]\nduration = 1.0\n[sweep]\nmode = "{mode}"\nruns = {runs}\nseed = {seed}\n'
            f'[sweep.vary]\n{vary}"controller.type" = {list(CHOICES)!r}\n{extra}').replace("'", '"')
    path = tmp_path / f"{mode}-{runs}.toml"
    path.write_text(text)
    return str(path)


def _columns(spec) -> dict[str, np.ndarray]:
    runs = list(range(len(spec.rows)))
    return {k: np.array(spec.rows.column(k, runs)) for k in spec.keys}


def _unit(columns: dict[str, np.ndarray]) -> np.ndarray:
    """The uniform keys mapped back to [0, 1)."""
    return np.column_stack([(columns[k] - a) / (b - a) for k, (a, b) in BOX.items()])


@pytest.fixture(scope="module")
def random_2000(tmp_path_factory):
    return _columns(load_sweep(_file(tmp_path_factory.mktemp("designs"), "random", 2000)))


def test_random_keys_are_uncorrelated(random_2000):
    cols = random_2000
    index = np.array([CHOICES.index(c) for c in cols["controller.type"]], float)
    matrix = np.corrcoef(np.column_stack([*(cols[k] for k in BOX), index]), rowvar=False)
    off = matrix[~np.eye(4, dtype=bool)]
    # 2000 independent draws: |r| below 4 standard errors (1/sqrt(n) = 0.022) for every pair
    assert np.abs(off).max() < 4 / np.sqrt(2000), matrix.round(3)
    rho, _ = stats.spearmanr(cols["initial.u"], cols["initial.v"])
    assert abs(rho) < 0.09


def test_random_keys_follow_their_distributions(random_2000):
    for key, (a, b) in BOX.items():
        result = stats.kstest(random_2000[key], stats.uniform(loc=a, scale=b - a).cdf)
        assert result.pvalue > 1e-3, (key, result)
        assert a <= random_2000[key].min() and random_2000[key].max() < b


def test_random_choices_come_in_equal_shares(random_2000):
    counts = np.array([np.sum(random_2000["controller.type"] == c) for c in CHOICES])
    assert stats.chisquare(counts).pvalue > 1e-3, counts


def test_a_normal_key_is_normal_in_every_sampled_mode(tmp_path):
    for mode in ("random", "lhs", "sobol"):
        spec = load_sweep(_file(tmp_path, mode, 1024, extra='"model_mismatch.mass" = { normal = [1.0, 0.05] }\n'))
        mass = _columns(spec)["model_mismatch.mass"]
        assert stats.kstest(mass, stats.norm(1.0, 0.05).cdf).pvalue > 1e-3, mode
        assert abs(mass.mean() - 1.0) < 0.005 and abs(mass.std() - 0.05) < 0.005, mode


def test_a_row_does_not_depend_on_how_many_rows_there_are(tmp_path):
    small = load_sweep(_file(tmp_path, "random", 10))
    large = load_sweep(_file(tmp_path, "random", 500))
    assert [small.rows[i] for i in range(10)] == [large.rows[i] for i in range(10)]
    other = load_sweep(_file(tmp_path, "random", 10, seed=2021))
    assert other.rows[0] != small.rows[0]


def test_lhs_fills_every_stratum_of_every_key_exactly_once(tmp_path):
    runs = 500
    cols = _columns(load_sweep(_file(tmp_path, "lhs", runs)))
    strata = np.floor(_unit(cols) * runs).astype(int)
    for j in range(strata.shape[1]):
        assert sorted(strata[:, j]) == list(range(runs)), list(BOX)[j]
    counts = [int(np.sum(cols["controller.type"] == c)) for c in CHOICES]
    assert max(counts) - min(counts) <= 1  # a choice is one key of the hypercube: balanced to one run
    assert np.abs(np.corrcoef(_unit(cols), rowvar=False)[~np.eye(3, dtype=bool)]).max() < 4 / np.sqrt(runs)


def test_sobol_is_more_even_than_random_draws(tmp_path):
    runs = 512
    sobol = _unit(_columns(load_sweep(_file(tmp_path, "sobol", runs))))
    random = _unit(_columns(load_sweep(_file(tmp_path, "random", runs))))
    d_sobol, d_random = qmc.discrepancy(sobol), qmc.discrepancy(random)
    assert d_sobol < 0.5 * d_random, (d_sobol, d_random)
    assert stats.kstest(sobol[:, 0], "uniform").pvalue > 1e-3


def test_sobol_warns_when_runs_is_not_a_power_of_two(tmp_path):
    assert load_sweep(_file(tmp_path, "sobol", 512)).rows.warnings == []
    warnings = load_sweep(_file(tmp_path, "sobol", 500)).rows.warnings
    assert len(warnings) == 1 and "not a power of 2" in warnings[0] and "256 or 512" in warnings[0]


def test_reordering_the_keys_changes_no_row(tmp_path):
    spec = load_sweep(_file(tmp_path, "lhs", 50))
    lines = (tmp_path / "lhs-50.toml").read_text().splitlines()
    head, vary = lines[: lines.index("[sweep.vary]") + 1], lines[lines.index("[sweep.vary]") + 1:]
    shuffled = tmp_path / "shuffled.toml"
    shuffled.write_text("\n".join(head + vary[::-1]) + "\n")
    again = load_sweep(shuffled)
    assert all(spec.rows[i] == again.rows[i] for i in range(50))


@pytest.mark.parametrize(("vary", "message"), [
    ('"initial.u" = [1.0, { a = 1 }]', "mixes a number and a table"),
    ('"initial.u" = [1.0, "x"]', "mixes a number and a string"),
    ('extends = ["vehicle", "paper"]', "cannot vary extends"),
    ('"initial.u" = { uniform = [-1.7e308, 1.7e308] }', "high - low a finite number"),
    ('"initial.u" = { normal = [1.7e308, 1e307] }', "mean +- 9 sd"),
])
def test_values_a_table_cannot_hold_are_refused_when_decoding(tmp_path, vary, message):
    path = tmp_path / "bad.toml"
    path.write_text(f'scenario = "paper"\n[sweep]\nmode = "random"\nruns = 4\n[sweep.vary]\n{vary}\n')
    with pytest.raises(ConfigError, match=message.replace("+", r"\+")):
        load_sweep(path)


def test_a_table_axis_with_a_key_into_it_is_not_written_into(tmp_path):
    """`initial = [{x, y}, ...]` beside `"initial.u"`: each row's scenario has both, and the
    tables the rows share are left as the file gives them (they were once written into)."""
    path = tmp_path / "tables.toml"
    path.write_text('scenario = "paper"\n[sweep]\nmode = "grid"\n[sweep.vary]\n'
                    'initial = [{ x = 0.0, y = 0.0 }, { x = 0.5, y = -0.5 }]\n"initial.u" = [-1.0, 2.0]\n')
    spec = load_sweep(path)
    starts = [spec.scenario_for(spec.rows[i]).table["initial"] for i in range(4)]
    assert [(s["x"], s["u"]) for s in starts] == [(0.0, -1.0), (0.0, 2.0), (0.5, -1.0), (0.5, 2.0)]
    assert [spec.rows[i]["initial"] for i in range(4)] == [{"x": 0.0, "y": 0.0}] * 2 + [{"x": 0.5, "y": -0.5}] * 2
