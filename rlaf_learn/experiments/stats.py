"""The statistics of a comparison: 95% t-intervals, Mann-Whitney U, Holm's correction.

Implemented here (no scipy). :func:`mann_whitney_u` uses the U statistic's
exact null distribution when there are no ties, the normal approximation
with tie and continuity corrections otherwise. It is distribution-free,
which suits per-seed areas that are bounded and often skewed (one seed that
never solves the task), and needs no equal-variance assumption.
:mod:`~rlaf_learn.experiments.report` and :mod:`~rlaf_learn.experiments.plots`
build on these.

>>> mann_whitney_u([1, 2, 3], [4, 5, 6])
(0.0, 0.1)
>>> [round(x, 3) for x in t_interval([1.0, 2.0, 3.0])]
[2.0, -0.484, 4.484]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = ["Interval", "band", "holm", "interval", "mann_whitney_u", "t_interval",
           "t_quantile"]

_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t_quantile(df: int) -> float:
    """The 97.5% quantile of Student's t with ``df`` degrees of freedom (for 95% intervals).

    A table up to 30, then the first Cornish-Fisher correction of the normal quantile.

    >>> t_quantile(9)
    2.262
    """
    if df < 1:
        return math.nan
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df)


@dataclass(frozen=True)
class Interval:
    """A mean over seeds with its 95% t-interval (``lo == hi == mean`` for one seed)."""

    mean: float
    lo: float
    hi: float
    n: int

    def fmt(self, digits: int = 2) -> str:
        """``mean [lo, hi]``, or ``-`` when undefined."""
        if not math.isfinite(self.mean):
            return "-"
        if self.n < 2 or self.lo == self.hi:
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"


def t_interval(values: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: the mean of ``values`` and its 95% t-interval; NaNs are dropped."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    m = float(v.mean())
    if v.size == 1:
        return m, m, m
    half = t_quantile(v.size - 1) * float(v.std(ddof=1)) / math.sqrt(v.size)
    return m, m - half, m + half


def interval(values: Sequence[float], rate: bool = False) -> Interval:
    """The :class:`Interval` of ``values``; a ``rate`` has its interval clipped to [0, 1].

    >>> interval([0.9, 1.0, 1.0], rate=True).hi
    1.0
    """
    v = np.asarray(values, dtype=float)
    m, lo, hi = t_interval(v)
    if rate and math.isfinite(m):
        lo, hi = max(0.0, lo), min(1.0, hi)
    return Interval(m, lo, hi, int(np.isfinite(v).sum()))


def band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-wise ``(mean, lo, hi)`` of ``values`` (seeds, points): the 95% t-band."""
    cols = [t_interval(values[:, j]) for j in range(values.shape[1])]
    if not cols:
        e = np.zeros(0)
        return e, e, e
    m, lo, hi = (np.array(c) for c in zip(*cols, strict=True))
    return m, lo, hi


@cache
def _u_counts(n1: int, n2: int) -> tuple[int, ...]:
    """Number of orderings of n1 + n2 distinct values giving each U = 0..n1*n2."""
    if n1 == 0 or n2 == 0:
        return (1,)
    a, b = _u_counts(n1 - 1, n2), _u_counts(n1, n2 - 1)
    out = [0] * (n1 * n2 + 1)
    for u, c in enumerate(a):  # the largest value is in sample 1: it beats all n2
        out[u + n2] += c
    for u, c in enumerate(b):
        out[u] += c
    return tuple(out)


def mann_whitney_u(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Two-sided Mann-Whitney U test of ``a`` against ``b``: ``(U of a, p-value)``.

    Exact when there are no ties and ``len(a) * len(b) <= 400``; otherwise the
    normal approximation with tie and continuity corrections. Identical
    samples (all values tied) give ``p = 1``.

    >>> mann_whitney_u([3, 4, 5, 6, 7], [1, 2, 2.5, 0, -1])[1] < 0.01
    True
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n1, n2 = x.size, y.size
    if n1 == 0 or n2 == 0:
        return math.nan, math.nan
    both = np.concatenate([x, y])
    order = np.argsort(both, kind="mergesort")
    ranks = np.empty(both.size)
    sorted_v = both[order]
    i = 0
    ties = []
    while i < both.size:  # mid-ranks of tied runs
        j = i
        while j + 1 < both.size and sorted_v[j + 1] == sorted_v[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        if j > i:
            ties.append(j - i + 1)
        i = j + 1
    u = float(ranks[:n1].sum() - n1 * (n1 + 1) / 2)
    mu = n1 * n2 / 2
    if not ties and n1 * n2 <= 400:
        counts = np.array(_u_counts(n1, n2), dtype=float)
        k = int(round(min(u, n1 * n2 - u)))
        p = 2 * counts[:k + 1].sum() / counts.sum()
        return u, float(min(1.0, p))
    n = n1 + n2
    tie_term = sum(t**3 - t for t in ties) / (n * (n - 1))
    var = n1 * n2 / 12 * ((n + 1) - tie_term)
    if var <= 0:
        return u, 1.0
    z = max(0.0, abs(u - mu) - 0.5) / math.sqrt(var)
    return u, float(min(1.0, math.erfc(z / math.sqrt(2))))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (same order as given).

    >>> holm([0.01, 0.04, 0.03])
    [0.03, 0.06, 0.06]
    """
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    out = [0.0] * m
    running = 0.0
    for k, i in enumerate(order):
        running = max(running, min(1.0, (m - k) * pvalues[i]))
        out[i] = round(running, 12)
    return out
