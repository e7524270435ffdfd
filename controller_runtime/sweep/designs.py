"""Where a sweep's rows come from: the varied keys' distributions and the four designs.

Every design first fills a matrix U of `runs` x d numbers in [0, 1), one column per varied key
(the keys in sorted order, so reordering them in the file changes nothing), and each column is
mapped through its key's inverse CDF: uniform, normal (scipy.special.ndtri), or a list of
choices (equal shares of [0, 1)). Only U differs between designs:
- random: one generator, numpy's default_rng(seed), U filled row by row, so row i is the same
  whatever `runs` is and whichever worker runs it, and no two keys share a draw;
- lhs: a Latin hypercube (scipy.stats.qmc.LatinHypercube, seeded): each key hits each of `runs`
  equal strata of [0, 1) exactly once;
- sobol: a scrambled Sobol' sequence (scipy.stats.qmc.Sobol, seeded); its balance holds for a
  power of 2 runs, so other counts are warned about;
- saltelli: the design Sobol' indices are estimated from (Saltelli 2002, 2010): a scrambled
  Sobol' matrix of 2d columns split into A and B (`runs` rows each), then A, B and, for each key
  i in sorted order, A with its column i taken from B: runs·(d + 2) rows in that block order
  (sweep.sensitivity reads them back so);
- grid: every combination of lists and linspace axes, in the file's order, no U at all.

A design is held as columns (a float or an index array per key), never as a list of rows, so a
million-row sweep costs a few tens of MB; `row(i)` builds one row's dict when it is needed."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

MODES = ("random", "grid", "lhs", "sobol", "saltelli")
_EDGE = 2.0 ** -53  # U is kept inside (0, 1): the normal's inverse CDF is infinite at both ends


@dataclass(frozen=True)
class Uniform:
    low: float
    high: float

    def ppf(self, u: np.ndarray) -> np.ndarray:
        return self.low + u * (self.high - self.low)


@dataclass(frozen=True)
class Normal:
    mean: float
    sd: float

    def ppf(self, u: np.ndarray) -> np.ndarray:
        from scipy.special import ndtri

        return self.mean + self.sd * ndtri(np.clip(u, _EDGE, 1.0 - _EDGE))


@dataclass(frozen=True)
class Choice:
    """A list: a choice in the sampled designs (each value an equal share of [0, 1)), an axis in a grid."""

    values: tuple

    def index(self, u: np.ndarray) -> np.ndarray:
        return np.minimum((u * len(self.values)).astype(np.int64), len(self.values) - 1)


Distribution = Uniform | Normal | Choice


class Design:
    """The rows of a sweep as columns: `len()`, `row(i)`, `column(key)` (a list for the table)."""

    def __init__(self, mode: str, vary: dict[str, Distribution], runs: int, seed: int) -> None:
        self.mode, self.vary, self.seed = mode, vary, seed
        self.warnings: list[str] = []
        self.keys = list(vary)
        if mode == "grid":
            self.shape = tuple(len(d.values) for d in vary.values())
            self.size = math.prod(self.shape) if vary else 1
            self._columns: dict[str, np.ndarray] = {}
            return
        self.base_runs = runs  # saltelli: N, the rows of A and of B
        self.size = runs * (len(vary) + 2) if mode == "saltelli" else runs
        u = self._unit_matrix(mode, sorted(vary), runs, seed)
        self._columns = {}
        for j, key in enumerate(sorted(vary)):
            dist = vary[key]
            self._columns[key] = dist.index(u[:, j]) if isinstance(dist, Choice) else dist.ppf(u[:, j])

    def _unit_matrix(self, mode: str, keys: list[str], runs: int, seed: int) -> np.ndarray:
        d = len(keys)
        if d == 0:
            return np.empty((runs, 0))
        if mode == "random":
            return np.random.default_rng(seed).random((runs, d))
        from scipy.stats import qmc

        if mode == "lhs":
            return qmc.LatinHypercube(d=d, rng=seed).random(runs)
        if mode == "saltelli":
            base = self._sobol(2 * d, runs, seed)
            a, b = base[:, :d], base[:, d:]
            blocks = [a, b]
            for i in range(d):
                ab = a.copy()
                ab[:, i] = b[:, i]
                blocks.append(ab)
            return np.vstack(blocks)
        return self._sobol(d, runs, seed)

    def _sobol(self, d: int, runs: int, seed: int) -> np.ndarray:
        from scipy.stats import qmc

        if runs & (runs - 1):
            self.warnings.append(f"sweep.runs = {runs} is not a power of 2: a Sobol' sequence is balanced only "
                                 f"at powers of 2 ({1 << (runs.bit_length() - 1)} or {1 << runs.bit_length()})")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy's own words for the warning above
            return qmc.Sobol(d=d, scramble=True, rng=seed).random(runs)

    def __len__(self) -> int:
        return self.size

    def row(self, i: int) -> dict[str, Any]:
        if not 0 <= i < self.size:
            raise IndexError(i)
        if self.mode == "grid":
            where = np.unravel_index(i, self.shape) if self.vary else ()
            return {k: d.values[int(j)] for (k, d), j in zip(self.vary.items(), where, strict=True)}
        return {k: self._value(k, i) for k in self.keys}

    def _value(self, key: str, i: int) -> Any:
        dist, value = self.vary[key], self._columns[key][i]
        return dist.values[int(value)] if isinstance(dist, Choice) else float(value)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.row(i)

    def __iter__(self):
        return (self.row(i) for i in range(self.size))

    def column(self, key: str, runs: list[int]) -> list[Any]:
        """The values of `key` in the given runs, in that order (for the results table)."""
        return [self.row(i)[key] for i in runs] if self.mode == "grid" else [self._value(key, i) for i in runs]
