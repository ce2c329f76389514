"""Seed 004 cycle statistics (eq. 9-15) on a synthetic multi-cycle signal with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_metrics.core.cycles import (
    Cycle,
    cycle_statistics,
    segment_by_index,
    segment_by_period,
    time_normalize,
)
from rehab_metrics.errors import MetricInputError

PERIOD = 2.0
OFFSETS = (0.1, -0.1, 0.3, 0.1)       # angle offset of each cycle from the reference, rad
TORQUE_OFFSETS = (0.5, -0.5, 1.0, -1.0)  # zero mean over the cycles, N*m


def _cycles(samples_per_cycle: int = 200) -> list[Cycle]:
    out = []
    for j, (c, d) in enumerate(zip(OFFSETS, TORQUE_OFFSETS, strict=True)):
        u = np.linspace(0.0, 1.0, samples_per_cycle + 1)   # endpoint included
        t = j * PERIOD + u * PERIOD
        ref = np.sin(2 * np.pi * u)
        out.append(Cycle(t=t, angle=ref + c, reference=ref,
                         torque=3.0 * np.sin(2 * np.pi * u) + d))
    return out


def test_cycle_statistics_known_answers() -> None:
    st = cycle_statistics(_cycles())
    assert st.n_cycles == 4
    # eq. 9: mean angle = reference + mean offset 0.1 rad
    u = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(st.mean_angle, np.sin(2 * np.pi * u) + 0.1, atol=1e-12)
    # eq. 10: RMS(reference - mean) = 0.1 rad
    assert st.rms_ref_vs_mean == pytest.approx(0.1)
    # eq. 11-12: |offset - 0.1| per cycle
    np.testing.assert_allclose(st.cycle_rms, [0.0, 0.2, 0.2, 0.0], atol=1e-12)
    # eq. 14 mean 0.1, eq. 13 population SD sqrt(4 * 0.01 / 4) = 0.1
    assert st.mean_cycle_rms == pytest.approx(0.1)
    assert st.sd_cycle_rms == pytest.approx(0.1)
    # eq. 15: mean torque 3 sin(2 pi u) on 101 points: RMS = 3 sqrt(50 / 101)
    assert st.torque_rms == pytest.approx(3.0 * math.sqrt(50.0 / 101.0))
    assert st.durations == pytest.approx((PERIOD,) * 4)


def test_time_normalisation_is_independent_of_the_sampling_rate() -> None:
    coarse = cycle_statistics(_cycles(100))
    fine = cycle_statistics(_cycles(1000))
    assert coarse.rms_ref_vs_mean == pytest.approx(fine.rms_ref_vs_mean, abs=1e-9)
    assert coarse.torque_rms == pytest.approx(fine.torque_rms, abs=1e-9)
    # A cycle ending at the next cycle's first sample: hold-last beyond the data.
    x = time_normalize([0.0, 1.0], [0.0, 2.0], n_points=5, t_end=2.0)
    np.testing.assert_allclose(x, [0.0, 1.0, 2.0, 2.0, 2.0])


def test_segmentation_by_index_and_period() -> None:
    assert segment_by_index([0, 0, 1, 1, 1, 2]) == [(0, 2), (2, 5), (5, 6)]
    assert segment_by_index([]) == []
    t = np.arange(0.0, 7.0, 0.5)   # 0 .. 6.5 s
    # period 2 s: whole cycles [0,2), [2,4), [4,6); the samples 6.0, 6.5 are a partial cycle
    assert segment_by_period(t, 2.0) == [(0, 4), (4, 8), (8, 12)]
    with pytest.raises(MetricInputError):
        segment_by_period(t, 0.0)
    with pytest.raises(MetricInputError):
        cycle_statistics([])
    with pytest.raises(MetricInputError, match='increase'):
        time_normalize([0.0, 0.0, 1.0], [1.0, 2.0, 3.0])
