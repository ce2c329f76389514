"""The study statistics against closed forms and analytic sampling distributions."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from rehab_study.core.stats import (
    bootstrap_ci,
    cohens_d,
    describe,
    effect_size,
    hedges_correction,
    paired_d,
)


def test_describe_matches_the_statistics_module() -> None:
    x = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0, math.nan]
    d = describe(x)
    finite = [v for v in x if math.isfinite(v)]
    assert d.n == 8
    assert d.mean == pytest.approx(statistics.fmean(finite), rel=1e-15)
    assert d.sd == pytest.approx(statistics.stdev(finite), rel=1e-14)
    assert d.median == statistics.median(finite)
    q1, _, q3 = statistics.quantiles(finite, n=4, method='inclusive')
    assert (d.q1, d.q3) == pytest.approx((q1, q3), rel=1e-14)
    assert d.iqr == pytest.approx(q3 - q1)
    assert math.isnan(describe([]).mean) and describe([]).n == 0


def test_closed_form_effect_sizes() -> None:
    a = [1.0, 2.0, 3.0, 4.0, 5.0]
    # b = a + 1: pooled SD = sd(a) = sqrt(2.5), d_s = 1 / sqrt(2.5)
    assert cohens_d(a, [v + 1.0 for v in a]) == pytest.approx(1.0 / math.sqrt(2.5))
    # differences 1, 1, 1, 1, 3: mean 1.4, sd sqrt(0.8)
    assert paired_d(a, [2.0, 3.0, 4.0, 5.0, 8.0]) == pytest.approx(1.4 / math.sqrt(0.8))
    assert hedges_correction(10) == pytest.approx(1.0 - 3.0 / 39.0)
    e = effect_size(a, [2.0, 3.0, 4.0, 5.0, 8.0], paired=True, seed=1)
    assert e.g == pytest.approx(1.4 / math.sqrt(0.8) * (1.0 - 3.0 / 15.0))
    e = effect_size(a, [v + 1.0 for v in a], paired=False, seed=1)
    assert e.g == pytest.approx(1.0 / math.sqrt(2.5) * (1.0 - 3.0 / 31.0))


def test_independent_g_and_its_interval_against_the_sampling_distribution() -> None:
    """Two normal samples with d = 0.5: g is within 4 standard errors of it and the
    bootstrap interval matches g +/- 1.96 SE (Hedges & Olkin's large-sample SE)."""
    rng = np.random.default_rng(20)
    n, true_d = 2000, 0.5
    a, b = rng.normal(0.0, 1.0, n), rng.normal(true_d, 1.0, n)
    se = math.sqrt(2.0 / n + true_d ** 2 / (4.0 * n))
    e = effect_size(a, b, paired=False, seed=7, resamples=2000)
    assert abs(e.g - true_d) < 4 * se
    assert e.ci_low < e.g < e.ci_high
    assert e.ci_low - (e.g - 1.96 * se) == pytest.approx(0.0, abs=0.25 * se)
    assert e.ci_high - (e.g + 1.96 * se) == pytest.approx(0.0, abs=0.25 * se)


def test_paired_g_and_its_interval_against_the_sampling_distribution() -> None:
    """Paired samples whose differences are N(0.4, 1): d_z = 0.4, SE = sqrt(1/n + d^2/2n)."""
    rng = np.random.default_rng(21)
    n, dz = 1500, 0.4
    a = rng.normal(10.0, 3.0, n)
    b = a + rng.normal(dz, 1.0, n)
    se = math.sqrt(1.0 / n + dz ** 2 / (2.0 * n))
    e = effect_size(a, b, paired=True, seed=8)
    assert e.design == 'paired' and e.n_a == n
    assert abs(e.g - dz) < 4 * se
    assert e.ci_low - (e.g - 1.96 * se) == pytest.approx(0.0, abs=0.25 * se)
    assert e.ci_high - (e.g + 1.96 * se) == pytest.approx(0.0, abs=0.25 * se)


def test_bootstrap_is_reproducible_and_refuses_tiny_samples() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=30), rng.normal(1.0, size=30)
    assert bootstrap_ci(a, b, paired=True, seed=5) == bootstrap_ci(a, b, paired=True, seed=5)
    assert bootstrap_ci(a, b, paired=True, seed=5) != bootstrap_ci(a, b, paired=True, seed=6)
    assert all(math.isnan(v) for v in bootstrap_ci([1.0, 2.0], [2.0, 3.0], paired=False,
                                                   seed=1))
