"""Sobol' sensitivity indices of a `saltelli` sweep's results: DIR/sensitivity.csv and .png.

With f_A, f_B and f_ABi the results over the design's blocks (sweep.designs), centred on their
mean (which leaves the indices unchanged in expectation and narrows the first order's interval),
and V the variance of f over A and B together:
- first order, Saltelli et al. (2010): S_i = mean(f_B (f_ABi - f_A)) / V, the share of V that
  key i explains alone;
- total, Jansen (1999): ST_i = mean((f_A - f_ABi)^2) / (2 V), its share with every interaction.
95 % intervals by bootstrap over the N base rows (1000 resamples, seeded). A base row whose A,
B or any AB_i run has no finite value (a run that diverged or failed, a settling time of a run
that never settled) is left out of that result's indices, and counted: the indices are then of
the inputs' effect where every run of the row completed, which the table says.

Written here on numpy rather than taken from SALib: the two estimators are four lines, the design
is scipy's Sobol' sequence, and tests/test_sweep_sensitivity.py checks both against the Ishigami
function's analytic indices, which is a stronger check than agreeing with another package."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

RESAMPLES = 1000
BATCH = 50
MIN_BASE_ROWS = 16  # with fewer complete base rows the indices are noise: not computed


@dataclass
class Indices:
    keys: list[str]
    first: np.ndarray  # S_i
    total: np.ndarray  # ST_i
    first_ci: np.ndarray  # (d, 2): 95 % interval
    total_ci: np.ndarray
    used: int  # base rows with every run finite
    dropped: int


def _estimate(fa: np.ndarray, fb: np.ndarray, fab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S, ST) from f_A, f_B (n,) and f_AB (d, n); the last axis may be batched (bootstrap)."""
    var = np.var(np.concatenate([fa, fb], axis=-1), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        first = np.mean(fb[..., None, :] * (fab - fa[..., None, :]), axis=-1) / var[..., None]
        total = 0.5 * np.mean((fa[..., None, :] - fab) ** 2, axis=-1) / var[..., None]
    return first, total


def sobol_indices(keys: list[str], f: np.ndarray, n: int, seed: int = 0) -> Indices:
    """The indices of one result; f holds the runs in the saltelli block order, n·(d + 2) of them."""
    d = len(keys)
    blocks = np.asarray(f, float).reshape(d + 2, n)
    ok = np.all(np.isfinite(blocks), axis=0)
    # centred on the mean of the runs used, as SALib does: the first-order estimator's terms then
    # scatter about 0 instead of about f's mean, and its interval is as narrow as SALib's
    centred = blocks[:, ok] - (np.mean(blocks[:, ok]) if ok.any() else 0.0)
    fa, fb, fab = centred[0], centred[1], centred[2:]
    used = int(ok.sum())
    if used < MIN_BASE_ROWS or np.var(np.concatenate([fa, fb])) == 0.0:
        nan = np.full(d, np.nan)
        return Indices(keys, nan, nan, np.full((d, 2), np.nan), np.full((d, 2), np.nan), used, n - used)
    first, total = _estimate(fa, fb, fab)
    rng, boots = np.random.default_rng(seed), []
    for _ in range(RESAMPLES // BATCH):  # batches: memory of BATCH x d x N, whatever N is
        pick = rng.integers(0, used, (BATCH, used))
        boots.append(_estimate(fa[pick], fb[pick], np.moveaxis(fab[:, pick], 0, 1)))
    boot_first, boot_total = (np.concatenate([b[k] for b in boots]) for k in (0, 1))
    ci = lambda b: np.nanpercentile(b, [2.5, 97.5], axis=0).T  # noqa: E731
    return Indices(keys, first, total, ci(boot_first), ci(boot_total), used, n - used)


def write_sensitivity(spec, rows: dict[int, dict[str, Any]], out_dir: Path) -> list[tuple[str, Indices]]:
    """DIR/sensitivity.csv (a line per result and key) and DIR/sensitivity.png (bars with their
    intervals), from a complete saltelli sweep."""
    keys, n = sorted(spec.vary), spec.rows.base_runs
    results = []
    for column in spec.analysis:
        f = np.array([rows[i].get(column, np.nan) if rows[i]["status"] == "completed" else np.nan
                      for i in range(len(spec.rows))], float)  # a diverged run's metrics are of its start only
        results.append((column, sobol_indices(keys, f, n, spec.seed)))
    with open(out_dir / "sensitivity.csv", "w", newline="") as out:
        w = csv.writer(out)
        w.writerow(["result", "key", "S1", "S1_low", "S1_high", "ST", "ST_low", "ST_high", "base_rows_used",
                    "base_rows_dropped"])
        for column, ind in results:
            for i, key in enumerate(keys):
                w.writerow([column, key, *(f"{v:.6g}" for v in (ind.first[i], *ind.first_ci[i], ind.total[i],
                                                                    *ind.total_ci[i])), ind.used, ind.dropped])
    _plot(results, out_dir / "sensitivity.png")
    return results


def _plot(results: list[tuple[str, Indices]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.2), squeeze=False)
    for ax, (column, ind) in zip(axes[0], results, strict=True):
        x = np.arange(len(ind.keys))
        for shift, values, ci, label in ((-0.2, ind.first, ind.first_ci, "first order S1"),
                                         (0.2, ind.total, ind.total_ci, "total ST")):
            err = np.abs(np.vstack([values - ci[:, 0], ci[:, 1] - values]))
            ax.bar(x + shift, values, width=0.4, yerr=err, capsize=3, label=label)
        ax.set_xticks(x, ind.keys, rotation=30, ha="right", fontsize=8)
        ax.set_ylim(min(-0.05, np.nanmin(ind.first_ci, initial=0.0)), max(1.05, np.nanmax(ind.total_ci, initial=1.0)))
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_title(f"{column} ({ind.used} base rows" + (f", {ind.dropped} dropped)" if ind.dropped else ")"),
                     fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)


def table(results: list[tuple[str, Indices]]) -> list[str]:
    """The indices as `acv sweep` prints them."""
    lines = [f"  {'result':<22}{'key':<34}{'S1 [95 % interval]':>26}{'ST [95 % interval]':>26}"]
    for column, ind in results:
        for i, key in enumerate(ind.keys):
            lines.append(f"  {column:<22}{key:<34}"
                         f"{ind.first[i]:>8.3f} [{ind.first_ci[i, 0]:6.3f}, {ind.first_ci[i, 1]:6.3f}]"
                         f"{ind.total[i]:>8.3f} [{ind.total_ci[i, 0]:6.3f}, {ind.total_ci[i, 1]:6.3f}]")
        if ind.dropped:
            lines.append(f"  {column:<22}({ind.dropped} of {ind.used + ind.dropped} base rows left out: a run "
                         "without a finite value" + (f"; fewer than {MIN_BASE_ROWS} left, not computed)"
                                                      if ind.used < MIN_BASE_ROWS else ")"))
    return lines
