"""identify.uncertainty against the textbook case it generalizes: the mean of draws that share an
offset within each window. Taking every draw as independent gives s^2 / N; taking each window as
one draw gives the spread of the window means over G, the standard error of a mean of G means."""

from __future__ import annotations

import numpy as np
from scipy.stats import t

from controller_runtime.identify.uncertainty import covariance, half_width, window_variance


def _windows(seed: int = 4, groups: int = 12, n: int = 50):
    rng = np.random.default_rng(seed)
    y = np.repeat(rng.normal(0.0, 3.0, groups), n) + rng.normal(0.0, 2.0, groups * n)  # an offset per window
    mean = y.mean()
    jac = np.ones((y.size, 1))  # residual mean - y_i: the Jacobian of the one-parameter fit of a mean
    return y, mean - y, jac, [n] * groups


def test_each_window_one_draw_is_the_standard_error_of_the_window_means():
    y, residual, jac, rows = _windows()
    means = y.reshape(len(rows), -1).mean(axis=1)
    assert np.isclose(window_variance(jac, residual, rows)[0], np.var(means, ddof=1) / len(rows), rtol=1e-12)
    ticks = covariance(jac, residual)[0, 0]
    assert np.isclose(ticks, np.var(y, ddof=1) / y.size, rtol=1e-12)
    assert window_variance(jac, residual, rows)[0] > 10 * ticks  # the shared offsets: far wider than s^2 / N


def test_the_half_width_is_the_wider_of_the_two_with_students_t_on_the_windows():
    _, residual, jac, rows = _windows()
    robust = window_variance(jac, residual, rows)
    cov = covariance(jac, residual)
    assert np.isclose(half_width(cov, robust, len(rows))[0], t.ppf(0.975, len(rows) - 1) * np.sqrt(robust[0]))
    independent = np.full(1, 1e-12)  # windows that agree: the ticks' own interval stands
    assert np.isclose(half_width(cov, independent, len(rows))[0], 1.959964 * np.sqrt(cov[0, 0]))


def test_a_parameter_the_data_do_not_see_has_no_finite_interval():
    _, residual, jac, rows = _windows()
    jac = np.column_stack([jac, np.zeros(jac.shape[0])])  # a second parameter nothing depends on
    assert np.isinf(window_variance(jac, residual, rows)[1]) and np.isinf(covariance(jac, residual)[1, 1])
    assert np.isfinite(window_variance(jac, residual, rows)[0])
