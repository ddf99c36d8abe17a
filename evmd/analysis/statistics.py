"""Statistics for time series from a run: means with honest error bars.

Error bars of correlated series use Flyvbjerg-Petersen blocking (J. Chem. Phys. 91, 461 (1989)):
the series is repeatedly halved by averaging neighbours; at each level the naive standard error
of the block means is computed; once blocks are longer than the correlation time the estimate
stops growing. We report the largest estimate among levels that still have at least
``min_blocks`` blocks (conservative: it never undercuts the plateau, and with few blocks it
errs on the high side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Estimate:
    """A mean and its standard error (sem); ``n_blocks`` used at the chosen blocking level."""

    mean: float
    sem: float
    n_blocks: int = 0

    def as_list(self):
        return [self.mean, self.sem]


def blocking_sem(x, min_blocks: int = 16) -> tuple[float, int]:
    """Standard error of the mean of a correlated series (Flyvbjerg-Petersen blocking)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n < 2:
        return float("nan"), n
    best = 0.0
    best_blocks = n
    blocks = x.copy()
    while len(blocks) >= max(min_blocks, 2):
        m = len(blocks)
        sem = np.std(blocks, ddof=1) / np.sqrt(m)
        if sem > best:
            best = sem
            best_blocks = m
        if m % 2:
            blocks = blocks[:-1]
        blocks = 0.5 * (blocks[0::2] + blocks[1::2])
    return float(best), int(best_blocks)


def mean_sem(x, min_blocks: int = 16) -> Estimate:
    """Mean of a (possibly correlated) series with its blocking standard error."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return Estimate(float("nan"), float("nan"), 0)
    sem, nb = blocking_sem(x, min_blocks)
    return Estimate(float(np.mean(x)), sem, nb)


def rate_estimate(cumulative, time, min_blocks: int = 16) -> Estimate:
    """Mean rate d(cumulative)/dt over a window, from equally spaced samples of a cumulative
    quantity; the mean is exactly (c_end - c_0)/(t_end - t_0), its sem from blocking the
    per-interval rates."""
    c = np.asarray(cumulative, dtype=float)
    t = np.asarray(time, dtype=float)
    if len(t) < 2:
        return Estimate(float("nan"), float("nan"), 0)
    rates = np.diff(c) / np.diff(t)
    sem, nb = blocking_sem(rates, min_blocks)
    return Estimate(float((c[-1] - c[0]) / (t[-1] - t[0])), sem, nb)


def ensemble_mean(values) -> Estimate:
    """Mean over independent ensemble members and its standard error."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 2:
        return Estimate(float(np.mean(v)) if len(v) else float("nan"), float("nan"), len(v))
    return Estimate(float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))), len(v))
