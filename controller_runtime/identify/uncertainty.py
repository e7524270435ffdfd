"""The fit's uncertainty from its residuals' Jacobian, two ways.

`covariance`: s^2 (J^T J)^-1, which takes every tick's residual as an independent draw. It says
what the flight excites (a direction the data do not see has an infinite variance), so the fit
holds or refuses a parameter by it.

`window_variance`: the cluster-robust sandwich (J^T J)^-1 (sum_w g_w g_w^T) (J^T J)^-1 * G/(G-1),
g_w = J_w^T r_w the gradient of window w's residuals, G windows, each window one independent draw.
An estimator's errors are correlated over seconds (ArduPilot's EKF3 velocity wanders by about
1.4 cm/s over tens of seconds on SITL), so within a window the residuals are not independent and
the first form reads intervals an order of magnitude too narrow. With few windows the sandwich
is itself uncertain, so its interval takes Student's t quantile on G - 1 degrees of freedom
(`half_width`); the interval printed is the wider of the two."""

from __future__ import annotations

import numpy as np

Z95 = 1.959964
SEEN = 1e-9  # a singular value below this fraction of the largest: a direction the data do not see


def _dense(jac) -> np.ndarray:
    return jac.toarray() if hasattr(jac, "toarray") else np.asarray(jac)


def _normal_inverse(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J^T J)^-1 over the directions the data see, and which parameters have a share in one they do not."""
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    seen = sv > SEEN * sv.max() if sv.size and sv.max() > 0 else np.zeros(sv.size, bool)
    inverse = (vt[seen].T / sv[seen] ** 2) @ vt[seen]
    unseen = (np.abs(vt[~seen]) > 1e-6).any(axis=0)
    return inverse, unseen


def covariance(jac, residual: np.ndarray) -> np.ndarray:
    """s^2 (J^T J)^-1 through the SVD: a direction the data do not see has an infinite variance,
    never the zero a pseudo-inverse gives it. The residuals are over each state's noise level,
    itself at least NOISE_FLOOR of the state's spread, so their variance is taken at least 1: a
    noiseless fit does not make every parameter look determined."""
    jac = _dense(jac)
    dof = max(1, residual.size - jac.shape[1])
    s2 = max(float(residual @ residual) / dof, 1.0)
    cov, unseen = _normal_inverse(jac)
    cov[unseen, :] = cov[:, unseen] = np.inf
    return s2 * cov


def window_variance(jac, residual: np.ndarray, rows: list[int]) -> np.ndarray:
    """Each parameter's variance with each window's residuals one draw (module docstring); `rows`
    is the number of residuals of each window, in order. Infinite where the data do not see it."""
    jac = _dense(jac)
    bread, unseen = _normal_inverse(jac)
    meat = np.zeros_like(bread)
    start = 0
    for n in rows:
        g = jac[start:start + n].T @ residual[start:start + n]
        meat += np.outer(g, g)
        start += n
    groups = len(rows)
    var = np.diag(bread @ meat @ bread) * (groups / max(groups - 1, 1))
    return np.where(unseen, np.inf, var)


def half_width(cov: np.ndarray, robust_var: np.ndarray, groups: int) -> np.ndarray:
    """Each parameter's 95 % half-width: the wider of the two forms (module docstring)."""
    from scipy.stats import t

    ticks = Z95 * np.sqrt(np.clip(np.diag(cov), 0, None))
    return np.maximum(ticks, t.ppf(0.975, max(groups - 1, 1)) * np.sqrt(np.clip(robust_var, 0, None)))
