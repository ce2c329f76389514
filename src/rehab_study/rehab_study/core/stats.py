"""Population statistics of a study: distributions, effect sizes, bootstrap intervals.

Pure numpy; every random draw comes from a seed passed in, so a study's report is the same
number for number on every machine.

Effect sizes (Lakens 2013, "Calculating and reporting effect sizes", Front. Psychol. 4:863):

- independent groups: Cohen's d_s = (mean_b - mean_a) / s_pooled with
  s_pooled = sqrt(((n_a - 1) s_a^2 + (n_b - 1) s_b^2) / (n_a + n_b - 2)) (eq. 1), and Hedges'
  g_s = d_s * J(n_a + n_b - 2) (eq. 4);
- paired (within-subject) samples: d_z = mean(b - a) / sd(b - a) (eq. 6), and
  g_z = d_z * J(n - 1).

J(df) = 1 - 3 / (4 df - 1) is Hedges' small-sample correction. The sign is b minus a: a
positive effect means the second condition is higher.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    'Distribution',
    'Effect',
    'bootstrap_ci',
    'cohens_d',
    'describe',
    'effect_size',
    'hedges_correction',
    'paired_d',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Distribution:
    """One metric's values in one condition: n finite values and their summary."""

    n: int
    mean: float
    sd: float
    median: float
    q1: float
    q3: float
    minimum: float
    maximum: float

    @property
    def iqr(self) -> float:
        return self.q3 - self.q1

    def to_json(self) -> dict[str, float | int | None]:
        def num(x: float) -> float | None:
            return x if math.isfinite(x) else None
        return {'n': self.n, 'mean': num(self.mean), 'sd': num(self.sd),
                'median': num(self.median), 'q1': num(self.q1), 'q3': num(self.q3),
                'iqr': num(self.iqr), 'min': num(self.minimum), 'max': num(self.maximum)}


def _finite(values: Sequence[float] | FloatArray) -> FloatArray:
    x = np.asarray(values, dtype=np.float64)
    return x[np.isfinite(x)]


def describe(values: Sequence[float] | FloatArray) -> Distribution:
    """n, mean, SD (n - 1), median, quartiles (linear interpolation), min, max of the finite
    values; NaN statistics when there are none (SD NaN for a single value)."""
    x = _finite(values)
    if x.size == 0:
        nan = math.nan
        return Distribution(0, nan, nan, nan, nan, nan, nan, nan)
    q1, med, q3 = (float(v) for v in np.quantile(x, [0.25, 0.5, 0.75]))
    sd = float(np.std(x, ddof=1)) if x.size > 1 else math.nan
    return Distribution(int(x.size), float(np.mean(x)), sd, med, q1, q3, float(np.min(x)),
                        float(np.max(x)))


def hedges_correction(df: float) -> float:
    """Hedges' J(df) = 1 - 3 / (4 df - 1) (NaN for df < 1)."""
    return 1.0 - 3.0 / (4.0 * df - 1.0) if df >= 1 else math.nan


def cohens_d(a: Sequence[float] | FloatArray, b: Sequence[float] | FloatArray) -> float:
    """Cohen's d_s of two independent samples, (mean_b - mean_a) / pooled SD."""
    x, y = _finite(a), _finite(b)
    if x.size < 2 or y.size < 2:
        return math.nan
    pooled = math.sqrt(((x.size - 1) * np.var(x, ddof=1) + (y.size - 1) * np.var(y, ddof=1))
                       / (x.size + y.size - 2))
    return float((np.mean(y) - np.mean(x)) / pooled) if pooled > 0 else math.nan


def paired_d(a: Sequence[float] | FloatArray, b: Sequence[float] | FloatArray) -> float:
    """Cohen's d_z of paired samples (a[i] and b[i] the same subject), mean(b - a) / sd."""
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError(f'paired samples differ in length: {x.size} and {y.size}')
    diff = (y - x)[np.isfinite(y - x)]
    if diff.size < 2:
        return math.nan
    sd = float(np.std(diff, ddof=1))
    return float(np.mean(diff) / sd) if sd > 0 else math.nan


@dataclass(frozen=True)
class Effect:
    """Hedges' g between two conditions and its bootstrap interval."""

    design: str          # 'paired' or 'independent'
    n_a: int
    n_b: int
    d: float             # Cohen's d_z (paired) or d_s (independent)
    g: float             # Hedges' g: d times J(df)
    ci_low: float        # percentile bootstrap interval of g
    ci_high: float
    level: float

    def to_json(self) -> dict[str, str | int | float | None]:
        def num(x: float) -> float | None:
            return x if math.isfinite(x) else None
        return {'design': self.design, 'n_a': self.n_a, 'n_b': self.n_b, 'd': num(self.d),
                'g': num(self.g), 'ci_low': num(self.ci_low), 'ci_high': num(self.ci_high),
                'level': self.level}


def _g_paired(x: FloatArray, y: FloatArray) -> FloatArray:
    """g_z of each row of (B, n) paired resamples."""
    diff = y - x
    n = diff.shape[-1]
    with np.errstate(divide='ignore', invalid='ignore'):
        d = np.mean(diff, axis=-1) / np.std(diff, axis=-1, ddof=1)
    return np.asarray(d * hedges_correction(n - 1), dtype=np.float64)


def _g_independent(x: FloatArray, y: FloatArray) -> FloatArray:
    """g_s of each row of (B, n_a) and (B, n_b) resamples."""
    na, nb = x.shape[-1], y.shape[-1]
    pooled = np.sqrt(((na - 1) * np.var(x, axis=-1, ddof=1)
                      + (nb - 1) * np.var(y, axis=-1, ddof=1)) / (na + nb - 2))
    with np.errstate(divide='ignore', invalid='ignore'):
        d = (np.mean(y, axis=-1) - np.mean(x, axis=-1)) / pooled
    return np.asarray(d * hedges_correction(na + nb - 2), dtype=np.float64)


def bootstrap_ci(a: Sequence[float] | FloatArray, b: Sequence[float] | FloatArray, *,
                 paired: bool, seed: int, resamples: int = 2000, level: float = 0.95
                 ) -> tuple[float, float]:
    """Percentile bootstrap interval of Hedges' g (pairs resampled together when paired).

    Resamples whose g is not finite (a zero SD) are dropped; NaN bounds when fewer than half
    remain or a sample is too small.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f'level must be in (0, 1), got {level}')
    rng = np.random.default_rng(seed)
    if paired:
        x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        keep = np.isfinite(x) & np.isfinite(y)
        x, y = x[keep], y[keep]
        if x.size < 3:
            return math.nan, math.nan
        idx = rng.integers(0, x.size, size=(resamples, x.size))
        gs = _g_paired(x[idx], y[idx])
    else:
        x, y = _finite(a), _finite(b)
        if x.size < 3 or y.size < 3:
            return math.nan, math.nan
        gs = _g_independent(x[rng.integers(0, x.size, size=(resamples, x.size))],
                            y[rng.integers(0, y.size, size=(resamples, y.size))])
    gs = gs[np.isfinite(gs)]
    if gs.size < resamples / 2:
        return math.nan, math.nan
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(gs, [tail, 1.0 - tail])
    return float(lo), float(hi)


def effect_size(a: Sequence[float] | FloatArray, b: Sequence[float] | FloatArray, *,
                paired: bool, seed: int, resamples: int = 2000, level: float = 0.95
                ) -> Effect:
    """Hedges' g of b versus a (paired: g_z over a[i], b[i]; else g_s) with its interval."""
    if paired:
        x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        keep = np.isfinite(x) & np.isfinite(y)
        x, y = x[keep], y[keep]
        d = paired_d(x, y)
        g = d * hedges_correction(x.size - 1) if x.size >= 2 else math.nan
        n_a = n_b = int(x.size)
    else:
        x, y = _finite(a), _finite(b)
        d = cohens_d(x, y)
        g = d * hedges_correction(x.size + y.size - 2) if x.size + y.size > 2 else math.nan
        n_a, n_b = int(x.size), int(y.size)
    lo, hi = bootstrap_ci(x, y, paired=paired, seed=seed, resamples=resamples, level=level)
    return Effect('paired' if paired else 'independent', n_a, n_b, d, g, lo, hi, level)
