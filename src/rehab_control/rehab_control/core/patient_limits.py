"""The patient's own limits on what the exercise asks of the limb (ROS-free, issue 15).

A robot's joint range and speed limit say what the machine can do; a patient's range of
motion and a safe speed for this person are narrower and are set per session (the
protocol's ``trajectory.params``: ``rom_lower``, ``rom_upper``, ``max_speed``). Empty
means the robot's own mechanical range and velocity limit, so even with nothing set a
target beyond the end stops is impossible. A value outside the robot's limits is refused
with the joint and the reason: a patient limit can only narrow.

Two layers use them (:class:`rehab_control.core.player.TrajectoryPlayer`):

* :meth:`PatientLimits.check_generator` before an exercise starts: the whole path is
  sampled (at most :data:`MAX_SAMPLES` points) and a path that leaves the range by more
  than :data:`SLACK` of the joint's range, or exceeds the speed limit by more than
  :data:`SLACK`, is refused with where and when (a sinusoid over the full range that
  starts a few mrad off the end stop is clamped, not refused; taught points, read from a
  limb that may rest on an end stop's soft contact, get the same slack);
* :meth:`PatientLimits.clamp` on every target: position clipped into the range (that
  joint's velocity and acceleration zeroed), speed clipped, so nothing between the samples
  of the check, and no taught or loaded point, can ask for more.

Joint space only: the limits are per joint (rad | m, rad/s | m/s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_control.errors import TrajectoryError

__all__ = ['MAX_SAMPLES', 'SLACK', 'PatientLimits']

FloatArray = NDArray[np.float64]

#: Points at which a generator is sampled before it starts (at ~5-10 us each, about 20 ms:
#: the start happens inside one control tick).
MAX_SAMPLES = 2000
#: Finest spacing of those samples (s).
MIN_STEP = 0.005
#: How far an infinite (holding) generator is checked (s).
OPEN_END = 60.0
#: Tolerance of the comparisons (rad | m, rad/s | m/s): rounding, not a margin.
TOL = 1e-9
#: How far (a fraction of the joint's range, or of its speed limit) a path or a point may
#: leave the limits and be clamped rather than refused.
SLACK = 0.02


def _per_joint(values: Sequence[float], n: int, name: str, default: FloatArray) -> FloatArray:
    if len(values) == 0:
        return default.copy()
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size not in (1, n):
        raise TrajectoryError(f'{name}: expected 1 or {n} values (one per joint), got '
                              f'{list(values)!r}')
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError(f'{name}: every value must be finite, got {list(values)!r}')
    return np.full(n, float(arr[0])) if arr.size == 1 else arr.copy()


@dataclass(frozen=True)
class PatientLimits:
    """Per-joint range ``[lower, upper]`` and speed limit of one session (SI units)."""

    names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    speed: FloatArray

    @classmethod
    def build(cls, names: Sequence[str], mech_lower: Sequence[float],
              mech_upper: Sequence[float], mech_speed: Sequence[float],
              rom_lower: Sequence[float] = (), rom_upper: Sequence[float] = (),
              max_speed: Sequence[float] = ()) -> PatientLimits:
        """The session's limits inside the robot's; raises TrajectoryError naming the joint."""
        n = len(names)
        m_lo = np.asarray(mech_lower, dtype=float)
        m_hi = np.asarray(mech_upper, dtype=float)
        m_v = np.asarray(mech_speed, dtype=float)
        lo = _per_joint(rom_lower, n, 'rom_lower', m_lo)
        hi = _per_joint(rom_upper, n, 'rom_upper', m_hi)
        v = _per_joint(max_speed, n, 'max_speed', m_v)
        for j, name in enumerate(names):
            if lo[j] < m_lo[j] - TOL or hi[j] > m_hi[j] + TOL:
                raise TrajectoryError(
                    f'{name}: range of motion [{lo[j]:.4g}, {hi[j]:.4g}] reaches beyond the '
                    f"robot's [{m_lo[j]:.4g}, {m_hi[j]:.4g}] (a patient limit only narrows)")
            if lo[j] >= hi[j]:
                raise TrajectoryError(f'{name}: rom_lower {lo[j]:.4g} must be below rom_upper '
                                      f'{hi[j]:.4g}')
            if not 0.0 < v[j] <= m_v[j] + TOL:
                raise TrajectoryError(f"{name}: max_speed {v[j]:.4g} must be in (0, "
                                      f"{m_v[j]:.4g}] (the robot's velocity limit)")
        return cls(tuple(names), lo, hi, v)

    def check_point(self, q: Sequence[float] | FloatArray, what: str) -> str:
        """'' if ``q`` lies in the range (give or take :data:`SLACK`), else why not
        (``what`` names the point)."""
        p = np.asarray(q, dtype=float)
        if p.shape != self.lower.shape or not np.all(np.isfinite(p)):
            return f'{what}: {list(np.atleast_1d(p))!r} is not {self.lower.size} finite values'
        slack = SLACK * (self.upper - self.lower) + TOL
        for j, name in enumerate(self.names):
            if not self.lower[j] - slack[j] <= p[j] <= self.upper[j] + slack[j]:
                return (f'{what}: {name} {p[j]:.4g} outside the range of motion '
                        f'[{self.lower[j]:.4g}, {self.upper[j]:.4g}]')
        return ''

    def check_generator(self, gen: Any, kind: str) -> str:
        """'' if the whole path of ``gen`` (``sample(t) -> (pos, vel, acc)``, ``duration``)
        stays in the range and under the speed limit at its samples, else the first
        violation with its time."""
        duration = float(gen.duration)
        end = duration if math.isfinite(duration) else OPEN_END
        count = int(min(MAX_SAMPLES, max(2, math.ceil(end / MIN_STEP) + 1)))
        for t in np.linspace(0.0, max(end, 0.0), count):
            pos, vel, _ = gen.sample(float(t))
            p = np.asarray(pos, dtype=float)
            v = np.asarray(vel, dtype=float)
            bad = self.check_point(p, f'the {kind} path at t = {t:.3f} s')
            if bad:
                return bad
            over = np.flatnonzero(np.abs(v) > self.speed * (1.0 + SLACK) + TOL)
            if over.size:
                j = int(over[0])
                return (f'the {kind} path at t = {t:.3f} s: {self.names[j]} speed '
                        f'{abs(v[j]):.4g} beyond the limit {self.speed[j]:.4g}')
        return ''

    def clamp(self, pos: FloatArray, vel: FloatArray, acc: FloatArray
              ) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
        """The target inside the limits, and whether anything was changed. A non-finite
        coordinate becomes the nearest range end with zero velocity (never a NaN target)."""
        p = np.asarray(pos, dtype=float)
        v = np.asarray(vel, dtype=float)
        a = np.asarray(acc, dtype=float)
        inside = (p >= self.lower) & (p <= self.upper) & (np.abs(v) <= self.speed)
        if inside.all() and np.all(np.isfinite(a)):
            return p, v, a, False
        p, v, a = p.copy(), v.copy(), a.copy()
        p = np.where(np.isnan(p), self.lower, p)
        out = (p < self.lower) | (p > self.upper)
        p = np.clip(p, self.lower, self.upper)
        v = np.where(np.isfinite(v), np.clip(v, -self.speed, self.speed), 0.0)
        a = np.where(np.isfinite(a), a, 0.0)
        v[out] = 0.0
        a[out] = 0.0
        return p, v, a, True
