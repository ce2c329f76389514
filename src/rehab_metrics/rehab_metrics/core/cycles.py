"""Movement-cycle segmentation and the cycle statistics of seed 004 section 5.2 (ROS-free).

A recording of repeated movement cycles is cut into cycles (by the trajectory's segment
index or by the known cycle period), each cycle is time-normalised to 0..100 % on
``n_points`` samples (101 = every whole percent, k = 1 at 0 % and k = N at 100 %), and

* eq. 9:  mean angle and torque over the n cycles at each percent,
* eq. 10: RMS over the percent grid of reference - mean angle,
* eq. 11-12: per-cycle RMS of (cycle angle - mean angle),
* eq. 13-14: population SD (divide by n) and mean of those per-cycle RMS values,
* eq. 15: RMS of the mean torque over the percent grid.

The spread of one cycle is undefined: with a single cycle every SD (eq. 13 and the angle and
torque bands) is NaN, reported as such, not 0. Non-finite samples are refused (a NaN would
otherwise run through every average).

Erratum (ours): seed 004 eq. 11 writes the average angle with a cycle superscript j; the
average over cycles has none (eq. 9), so e^j = theta^j - theta_bar.

The reference is the same in every cycle (the seed does not average it); we take the mean of
the per-cycle references, which equals that common reference and tolerates sampling jitter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from rehab_metrics.core.metrics import FloatArray
from rehab_metrics.errors import MetricInputError

__all__ = [
    'Cycle',
    'CycleStatistics',
    'cycle_statistics',
    'segment_by_index',
    'segment_by_period',
    'time_normalize',
]

N_POINTS = 101
"""Samples of the 0..100 % grid (one per percent, both ends included)."""


def time_normalize(t: ArrayLike, x: ArrayLike, n_points: int = N_POINTS,
                   t_end: float | None = None) -> FloatArray:
    """Resample ``x(t)`` of one cycle on ``n_points`` equally spaced instants, 0 % .. 100 %.

    0 % is ``t[0]``; 100 % is ``t_end`` (the start of the next cycle) or ``t[-1]``. ``x`` may
    be (m,) or (m, k) for k channels. Linear interpolation; beyond the last sample (when
    ``t_end`` > t[-1]) the last value is held.
    """
    tt = np.asarray(t, dtype=np.float64)
    xx = np.asarray(x, dtype=np.float64)
    if tt.ndim != 1 or tt.size < 2:
        raise MetricInputError(f'a cycle needs at least 2 time samples, got {tt.size}')
    if xx.shape[0] != tt.size:
        raise MetricInputError(f'x has {xx.shape[0]} samples but t has {tt.size}')
    if np.any(np.diff(tt) <= 0.0):
        raise MetricInputError('cycle times must increase strictly')
    if n_points < 2:
        raise MetricInputError(f'n_points must be >= 2, got {n_points}')
    end = float(tt[-1]) if t_end is None else float(t_end)
    if end <= tt[0]:
        raise MetricInputError(f'cycle end {end} s is not after its start {tt[0]} s')
    grid = np.linspace(float(tt[0]), end, n_points)
    if xx.ndim == 1:
        return np.interp(grid, tt, xx)
    return np.stack([np.interp(grid, tt, xx[:, j]) for j in range(xx.shape[1])], axis=1)


def segment_by_index(index: ArrayLike) -> list[tuple[int, int]]:
    """Cut a sample sequence where the segment index changes.

    Returns half-open sample ranges [start, stop) of runs of equal index, in order.
    """
    idx = np.asarray(index)
    if idx.ndim != 1:
        raise MetricInputError('segment index must be 1-D')
    if idx.size == 0:
        return []
    cuts = np.flatnonzero(idx[1:] != idx[:-1]) + 1
    starts = [0, *cuts.tolist()]
    stops = [*cuts.tolist(), int(idx.size)]
    return list(zip(starts, stops, strict=True))


def segment_by_period(t: ArrayLike, period: float, t0: float | None = None
                      ) -> list[tuple[int, int]]:
    """Cut samples into consecutive cycles of ``period`` seconds from ``t0`` (default t[0]).

    Only whole cycles are returned: a trailing partial cycle is dropped. Ranges are
    half-open [start, stop) sample indices.
    """
    tt = np.asarray(t, dtype=np.float64)
    if not period > 0.0 or not math.isfinite(period):
        raise MetricInputError(f'cycle period must be a finite time > 0 s, got {period}')
    if tt.size == 0:
        return []
    origin = float(tt[0]) if t0 is None else float(t0)
    k = np.floor((tt - origin) / period + 1e-9).astype(np.int64)
    n_whole = int(math.floor((float(tt[-1]) - origin) / period + 1e-9))
    out = []
    for start, stop in segment_by_index(k):
        c = int(k[start])
        if 0 <= c < n_whole:
            out.append((start, stop))
    return out


@dataclass(frozen=True)
class Cycle:
    """One movement cycle of one joint: times (s), angle, reference and torque samples.

    ``t_end`` is when the cycle ends (the next cycle's first sample); None = last sample.
    """

    t: FloatArray
    angle: FloatArray
    reference: FloatArray
    torque: FloatArray
    t_end: float | None = None

    @property
    def duration(self) -> float:
        end = self.t_end if self.t_end is not None else float(self.t[-1])
        return end - float(self.t[0])


@dataclass(frozen=True)
class CycleStatistics:
    """Seed 004 eq. 9-15 for one joint over n cycles; profiles are on the percent grid."""

    n_cycles: int
    percent: FloatArray          # 0..100
    mean_angle: FloatArray       # eq. 9, rad
    sd_angle: FloatArray         # population SD of the angle over cycles at each percent
    reference: FloatArray        # rad
    mean_torque: FloatArray      # eq. 9 (torque), N*m
    sd_torque: FloatArray
    rms_ref_vs_mean: float       # eq. 10, rad
    cycle_rms: tuple[float, ...]  # eq. 12 per cycle, rad
    mean_cycle_rms: float        # eq. 14, rad
    sd_cycle_rms: float          # eq. 13, rad (NaN for one cycle)
    torque_rms: float            # eq. 15, N*m
    durations: tuple[float, ...]  # s per cycle

    def as_dict(self, profiles: bool = True) -> dict[str, object]:
        out: dict[str, object] = {
            'n_cycles': self.n_cycles,
            'rms_ref_vs_mean': self.rms_ref_vs_mean,
            'cycle_rms': list(self.cycle_rms),
            'mean_cycle_rms': self.mean_cycle_rms,
            'sd_cycle_rms': self.sd_cycle_rms,
            'torque_rms': self.torque_rms,
            'durations': list(self.durations),
        }
        if profiles:
            for key in ('percent', 'mean_angle', 'sd_angle', 'reference', 'mean_torque',
                        'sd_torque'):
                out[key] = [float(v) for v in getattr(self, key)]
        return out


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def cycle_statistics(cycles: Sequence[Cycle], n_points: int = N_POINTS) -> CycleStatistics:
    """Seed 004 eq. 9-15 over ``cycles`` (at least one) of one joint."""
    if not cycles:
        raise MetricInputError('cycle statistics need at least one cycle')
    for i, c in enumerate(cycles):
        for name in ('t', 'angle', 'reference', 'torque'):
            if not np.all(np.isfinite(np.asarray(getattr(c, name), dtype=np.float64))):
                raise MetricInputError(f'cycle {i} (counted from 0): {name} holds NaN or inf')
    ends = [c.t_end for c in cycles]
    ang = np.stack([time_normalize(c.t, c.angle, n_points, e) for c, e in zip(cycles, ends,
                                                                              strict=True)])
    ref = np.stack([time_normalize(c.t, c.reference, n_points, e) for c, e in zip(
        cycles, ends, strict=True)])
    tq = np.stack([time_normalize(c.t, c.torque, n_points, e) for c, e in zip(cycles, ends,
                                                                              strict=True)])
    mean_angle = ang.mean(axis=0)                        # eq. 9
    mean_torque = tq.mean(axis=0)                        # eq. 9, torque
    reference = ref.mean(axis=0)
    rms_ref = _rms(reference - mean_angle)               # eq. 10
    per_cycle = tuple(_rms(a - mean_angle) for a in ang)  # eq. 11-12
    mean_rms = float(np.mean(per_cycle))                 # eq. 14
    one = len(cycles) == 1    # the spread of one cycle is undefined
    sd_rms = math.nan if one else float(
        np.sqrt(np.mean((np.asarray(per_cycle) - mean_rms) ** 2)))  # eq. 13
    undefined = np.full(n_points, math.nan)
    return CycleStatistics(
        n_cycles=len(cycles),
        percent=np.linspace(0.0, 100.0, n_points),
        mean_angle=mean_angle, sd_angle=undefined if one else ang.std(axis=0),
        reference=reference, mean_torque=mean_torque,
        sd_torque=undefined.copy() if one else tq.std(axis=0),
        rms_ref_vs_mean=rms_ref, cycle_rms=per_cycle, mean_cycle_rms=mean_rms,
        sd_cycle_rms=sd_rms, torque_rms=_rms(mean_torque),  # eq. 15
        durations=tuple(c.duration for c in cycles))
