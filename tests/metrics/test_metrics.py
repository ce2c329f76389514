"""Seed metric functions against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_metrics.core.metrics import (
    AssistanceTracker,
    SignalAccumulator,
    SuccessRateWindow,
    TrackingAccumulator,
    box_stats,
    distance_error,
    effort_ratio,
    individuation_ratio,
    individuation_summary,
    max_rom,
    mean_abs_power,
    motor_function_index,
    position_error,
    signal_stats,
    strength_index,
    success_rate,
    work_index,
)
from rehab_metrics.errors import MetricInputError


def test_motor_function_index_perfect_and_offset() -> None:
    theta_d = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    assert motor_function_index(theta_d, theta_d) == 1.0
    # sum theta_d = 5.0; the patient lags by 0.1 rad on every sample: sum theta = 4.5,
    # P = 1 - 0.5 / 5 = 0.9.
    assert motor_function_index(theta_d, theta_d - 0.1) == pytest.approx(0.9)
    # Overshoot counts the same as undershoot (absolute value).
    assert motor_function_index(theta_d, theta_d + 0.1) == pytest.approx(0.9)
    assert math.isnan(motor_function_index([0.0, 0.0], [0.1, 0.2]))


def test_rom_strength_and_work_of_a_known_path() -> None:
    theta = np.array([0.0, 0.1, 0.3, 0.6, 0.5])
    force = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert max_rom(theta) == 0.6
    assert strength_index(force) == 5.0
    # W = 2*0.1 + 3*0.2 + 4*0.3 + 5*(-0.1) = 0.2 + 0.6 + 1.2 - 0.5 = 1.5
    assert work_index(force, theta) == pytest.approx(1.5)
    # A constant 2 N over a 1 rad sweep in 100 steps is 2 N*rad, whatever the step.
    sweep = np.linspace(0.0, 1.0, 101)
    assert work_index(np.full(101, 2.0), sweep) == pytest.approx(2.0)


def test_metric_inputs_are_checked() -> None:
    with pytest.raises(MetricInputError, match='theta_d has 3 samples but theta has 2'):
        motor_function_index([1, 2, 3], [1, 2])
    with pytest.raises(MetricInputError, match='empty'):
        max_rom([])
    with pytest.raises(MetricInputError, match='non-finite'):
        strength_index([1.0, math.nan])


def test_position_error_in_degrees_of_a_known_offset() -> None:
    target = np.deg2rad([10.0, 20.0, 30.0, 40.0])
    actual = target - np.deg2rad([1.0, -1.0, 1.0, -3.0])
    pe = position_error(target, actual)
    # errors 1, -1, 1, -3 deg: RMS = sqrt((1+1+1+9)/4) = sqrt(3); max 3; mean abs 1.5
    assert np.rad2deg(pe.rms) == pytest.approx(math.sqrt(3.0))
    assert np.rad2deg(pe.max_abs) == pytest.approx(3.0)
    assert np.rad2deg(pe.mean_abs) == pytest.approx(1.5)


def test_tracking_accumulator_equals_the_batch_functions() -> None:
    rng = np.random.default_rng(3)
    target = rng.uniform(0.1, 2.0, (50, 2))
    actual = target + rng.normal(0.0, 0.05, (50, 2))
    force = rng.uniform(-1.0, 3.0, (50, 2))
    acc = TrackingAccumulator(2)
    for k in range(50):
        acc.update(target[k], actual[k], force[k])
    for j in range(2):
        assert acc.motor_function_index()[j] == pytest.approx(
            motor_function_index(target[:, j], actual[:, j]))
        assert acc.rom_max()[j] == max_rom(actual[:, j])
        assert acc.strength()[j] == strength_index(force[:, j])
        assert acc.work()[j] == pytest.approx(work_index(force[:, j], actual[:, j]))
        pe = position_error(target[:, j], actual[:, j])
        assert acc.error_rms()[j] == pytest.approx(pe.rms)
        assert acc.error_max()[j] == pytest.approx(pe.max_abs)


def test_work_over_two_paths_skips_the_jump_between_them() -> None:
    acc = TrackingAccumulator(1)
    one = np.ones(1)
    for x in (0.0, 0.5, 1.0):
        acc.update(one * x, one * x, one * 2.0)
    acc.break_path()
    for x in (5.0, 5.5):
        acc.update(one * x, one * x, one * 2.0)
    # 2 N x 1 rad + 2 N x 0.5 rad; the jump 1.0 -> 5.0 rad between the paths does not count
    assert acc.work()[0] == pytest.approx(3.0)


def test_success_rate_over_the_25_preceding_notes() -> None:
    # 30 notes: the first 10 missed, then 20 hit. After note 30 the window holds notes
    # 6..30: 5 misses and 20 hits -> 0.8.
    hits = [False] * 10 + [True] * 20
    assert success_rate(hits) == pytest.approx(20 / 25)
    window = SuccessRateWindow()
    rates = [window.add(h) for h in hits]
    assert rates[-1] == pytest.approx(0.8)
    # Before 25 notes the rate is over the notes so far: 10 misses then 1 hit -> 1/11.
    assert rates[10] == pytest.approx(1 / 11)
    # At note 25 the window is full: 10 misses + 15 hits.
    assert rates[24] == pytest.approx(15 / 25)
    assert math.isnan(success_rate([]))


def test_effort_and_individuation_exclusions() -> None:
    assert effort_ratio(15.0, 30.0) == 0.5
    with pytest.raises(MetricInputError):
        effort_ratio(1.0, 0.0)
    # wrong 0.2, right 0.5 -> 0.4
    assert individuation_ratio(0.2, 0.5, min_force=0.02) == pytest.approx(0.4)
    # wrong 0.6 > 1.25 x right 0.4 = 0.5 -> wrong note attempted, excluded
    assert math.isnan(individuation_ratio(0.6, 0.4, min_force=0.02))
    # exactly 1.25 x is kept
    assert individuation_ratio(0.5, 0.4, min_force=0.02) == pytest.approx(1.25)
    # no measurable force on either finger -> excluded
    assert math.isnan(individuation_ratio(0.01, 0.015, min_force=0.02))
    # session value: mean wrong / mean right over the kept notes only
    pairs = [(0.2, 0.5), (0.1, 0.3), (0.6, 0.4), (0.0, 0.01)]
    value, kept = individuation_summary(pairs, min_force=0.02)
    assert kept == 2
    assert value == pytest.approx((0.3 / 2) / (0.8 / 2))


def test_assistance_count_and_duration() -> None:
    tr = AssistanceTracker()
    for t, a in [(0.0, False), (2.0, True), (3.0, True), (4.5, False), (6.0, True),
                 (7.0, False), (8.0, True)]:
        tr.update(t, a)
    assert tr.count() == 3
    assert tr.duration(now=9.0) == pytest.approx(2.5 + 1.0 + 1.0)
    assert tr.count(5.0, 10.0) == 2
    assert tr.duration(now=9.0, t0=4.0, t1=6.5) == pytest.approx(0.5 + 0.5)


def test_box_stats_quartiles_whiskers_outliers() -> None:
    data = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 100.0]
    b = box_stats(data)
    # numpy linear percentiles: q1 = 3, median = 5, q3 = 7; IQR 4 -> fences -3 and 13
    assert (b.q1, b.median, b.q3) == (3.0, 5.0, 7.0)
    assert b.whisker_low == 1.0 and b.whisker_high == 8.0
    assert b.outliers == (100.0,)
    assert b.minimum == 1.0 and b.maximum == 100.0
    with pytest.raises(MetricInputError):
        box_stats([math.nan])


def test_signal_stats_of_a_sinusoid() -> None:
    """A sin over whole periods: RMS A/sqrt(2), max A, mean 0, mean |x| 2A/pi."""
    amp = 3.0
    x = amp * np.sin(2 * np.pi * np.arange(4000) / 1000.0)     # 4 periods, 1000 samples
    st = signal_stats(x)
    assert st.rms == pytest.approx(amp / math.sqrt(2), rel=1e-12)
    assert st.max_abs == pytest.approx(amp, rel=1e-12)
    assert st.mean == pytest.approx(0.0, abs=1e-12)
    assert st.mean_abs == pytest.approx(2 * amp / math.pi, rel=1e-5)
    assert st.n == 4000
    with pytest.raises(MetricInputError):
        signal_stats([])


def test_mean_abs_power_of_known_sinusoids() -> None:
    """effort A sin, velocity B sin: p = A B sin^2, mean A B / 2; velocity B cos:
    |p| = A B / 2 |sin 2wt|, mean A B / pi; the sign of the work does not matter."""
    w = 2 * np.pi * np.arange(2000) / 1000.0
    amp_e, amp_v = 2.0, 0.5
    assert mean_abs_power(amp_e * np.sin(w), amp_v * np.sin(w)) == pytest.approx(
        amp_e * amp_v / 2, rel=1e-12)
    assert mean_abs_power(amp_e * np.sin(w), -amp_v * np.sin(w)) == pytest.approx(
        amp_e * amp_v / 2, rel=1e-12)
    assert mean_abs_power(amp_e * np.sin(w), amp_v * np.cos(w)) == pytest.approx(
        amp_e * amp_v / math.pi, rel=1e-4)      # sampling: 500 samples per |sin| period
    with pytest.raises(MetricInputError):
        mean_abs_power([1.0, 2.0], [1.0])


def test_distance_error_of_a_3_4_5_offset() -> None:
    target = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.5], [0.0, 0.0]])
    actual = target - np.array([[0.03, 0.04], [0.03, 0.04], [0.0, 0.0], [0.0, 0.0]])
    e = distance_error(target, actual)
    assert e.rms == pytest.approx(0.05 / math.sqrt(2))
    assert e.max_abs == pytest.approx(0.05) and e.mean_abs == pytest.approx(0.025)
    with pytest.raises(MetricInputError):
        distance_error(target, actual[:, :1])


def test_signal_accumulator_equals_the_batch_function() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(0.5, 2.0, size=(3 * SignalAccumulator.BATCH + 17, 2))
    acc = SignalAccumulator(2)
    assert all(math.isnan(v) for v in acc.rms()) and acc.count == 0
    for row in x[:300]:
        acc.update(row)
    early = acc.clone()
    for row in x[300:]:
        acc.update(row)
    for j in range(2):
        st = signal_stats(x[:, j])
        assert acc.rms()[j] == pytest.approx(st.rms, rel=1e-12)
        assert acc.max_abs()[j] == st.max_abs
        assert acc.mean()[j] == pytest.approx(st.mean, rel=1e-12)
        assert acc.mean_abs()[j] == pytest.approx(st.mean_abs, rel=1e-12)
        # a clone is independent of the samples added after it
        assert early.rms()[j] == pytest.approx(signal_stats(x[:300, j]).rms, rel=1e-12)
    # reading does not change the arithmetic: the same stream gives bit-equal results
    again = SignalAccumulator(2)
    for k, row in enumerate(x):
        again.update(row)
        if k % 97 == 0:
            again.rms()
    assert again.rms() == acc.rms() and again.mean_abs() == acc.mean_abs()
    with pytest.raises(MetricInputError):
        acc.update(np.zeros(3))
