"""Trajectory generators (ROS-free): ``sample(t) -> (pos, vel, acc)`` arrays of shape (n,).

Every generator has ``n`` (number of coordinates) and ``duration`` (s; ``math.inf`` when
endless). For ``t < 0`` a generator returns its start at rest; for ``t >= duration`` its end
at rest. Units follow the coordinates (rad or m, per second, per second squared).

Generators:

* :class:`Sinusoid` - seed 000 eq. 5 with erratum E1 (amplitude theta_ach / 2).
* :class:`MinimumJerk` - seeds 002/003 5th-order rest-to-rest profile, multi-joint.
* :class:`PointToPoint` - a sequence of minimum-jerk segments with optional dwell;
  :func:`random_targets` (seed 003 ch. 3, 1.5 Hz pseudo-random points) and
  :func:`center_out` (seed 003 ch. 5, 8 targets, return home) build one.
* :class:`Waypoints` - seed 004 taught paths: linear at constant speed, back-and-forth or
  closed cycle, end pauses, optional corner smoothing (a moving-average blend).
* :class:`Hold` - a constant position.
* :class:`LeadIn` - a minimum-jerk approach from where the robot is to another generator's
  start, then that generator (so a taught path never starts with a jump in the target).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from rehab_control.core.base import FloatArray
from rehab_control.errors import TrajectoryError

__all__ = [
    'Hold',
    'LeadIn',
    'MinimumJerk',
    'PointToPoint',
    'Sample',
    'Sinusoid',
    'Trajectory',
    'Waypoints',
    'center_out',
    'min_jerk_profile',
    'random_targets',
]

Sample = tuple[FloatArray, FloatArray, FloatArray]


@runtime_checkable
class Trajectory(Protocol):
    """Common shape of every generator."""

    n: int
    duration: float

    def sample(self, t: float) -> Sample:
        """Desired (position, velocity, acceleration) at time t (s)."""
        ...


def _vec(x: FloatArray | Sequence[float] | float, name: str) -> FloatArray:
    arr = np.atleast_1d(np.asarray(x, dtype=float)).copy()
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise TrajectoryError(f'{name}: expected a finite 1-D array, got {x!r}')
    return arr


def min_jerk_profile(tau: float) -> tuple[float, float, float]:
    """Normalised minimum-jerk shape s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1].

    Returns (s, ds/dtau, d2s/dtau2), clamped to the end values outside [0, 1].
    """
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    t3 = t2 * tau
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2)
    return s, ds, dds


class Sinusoid:
    """Seed 000 rehabilitation trajectory with erratum E1.

    ``theta_d(t) = start + (theta_ach / 2) (1 + sin(pi t / T_c - pi / 2))`` for
    ``0 <= t < T_c`` and ``start + theta_ach`` after. The seed's eq. 5 omits the 1/2 and
    would reach 2 theta_ach at T_c then jump back (E1); Fig. 3 ends at theta_ach.

    Args:
        theta_ach: achievable ROM per joint (rad), shape (n,) or scalar.
        completion_time: T_c (s).
        start: starting angle per joint (rad).
    """

    def __init__(
        self,
        theta_ach: FloatArray | Sequence[float] | float,
        completion_time: float,
        start: FloatArray | Sequence[float] | float = 0.0,
    ) -> None:
        self.amplitude = _vec(theta_ach, 'theta_ach')
        self.start = np.broadcast_to(_vec(start, 'start'), self.amplitude.shape).copy()
        if not completion_time > 0.0:
            raise TrajectoryError(f'completion_time must be > 0 s, got {completion_time}')
        self.completion_time = float(completion_time)
        self.n = int(self.amplitude.size)
        self.duration = self.completion_time

    def sample(self, t: float) -> Sample:
        if t <= 0.0:
            return self.start.copy(), np.zeros(self.n), np.zeros(self.n)
        if t >= self.completion_time:
            return self.start + self.amplitude, np.zeros(self.n), np.zeros(self.n)
        w = math.pi / self.completion_time
        phase = w * t - 0.5 * math.pi
        half = 0.5 * self.amplitude
        pos = self.start + half * (1.0 + math.sin(phase))
        vel = half * w * math.cos(phase)
        acc = -half * w * w * math.sin(phase)
        return pos, vel, acc


class MinimumJerk:
    """Rest-to-rest minimum-jerk move ``x0 -> x1`` over ``duration`` starting at ``t0``.

    ``x(tau) = x0 + (x1 - x0)(10 tau^3 - 15 tau^4 + 6 tau^5)``, ``tau = (t - t0) / T``, with
    analytic velocity and acceleration (zero at both ends).
    """

    def __init__(
        self,
        start: FloatArray | Sequence[float] | float,
        end: FloatArray | Sequence[float] | float,
        duration: float,
        t0: float = 0.0,
    ) -> None:
        self.x0 = _vec(start, 'start')
        self.x1 = _vec(end, 'end')
        if self.x0.shape != self.x1.shape:
            raise TrajectoryError('start and end must have the same length')
        if not duration > 0.0:
            raise TrajectoryError(f'duration must be > 0 s, got {duration}')
        self.move_time = float(duration)
        self.t0 = float(t0)
        self.n = int(self.x0.size)
        self.duration = self.t0 + self.move_time

    def sample(self, t: float) -> Sample:
        s, ds, dds = min_jerk_profile((t - self.t0) / self.move_time)
        delta = self.x1 - self.x0
        return (
            self.x0 + delta * s,
            delta * (ds / self.move_time),
            delta * (dds / self.move_time**2),
        )


class PointToPoint:
    """Minimum-jerk moves through ``points`` (k, n), each lasting ``move_time`` (s).

    Optional ``dwell`` (s) at each reached point. ``move_time`` may be one value or one per
    segment. ``points[0]`` is the start (reached at t = 0).
    """

    def __init__(
        self,
        points: FloatArray | Sequence[Sequence[float]],
        move_time: float | Sequence[float],
        dwell: float = 0.0,
    ) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1:
            pts = pts[:, None]
        if pts.ndim != 2 or pts.shape[0] < 1 or not np.all(np.isfinite(pts)):
            raise TrajectoryError('points must be a finite (k, n) array with k >= 1')
        self.points = pts
        self.n = int(pts.shape[1])
        segs = pts.shape[0] - 1
        times = np.broadcast_to(np.asarray(move_time, dtype=float), (segs,)).copy()
        if segs and not np.all(times > 0.0):
            raise TrajectoryError('move_time must be > 0 s for every segment')
        if dwell < 0.0:
            raise TrajectoryError(f'dwell must be >= 0 s, got {dwell}')
        self.move_times = times
        self.dwell = float(dwell)
        starts = [0.0]
        for mt in times[:-1]:
            starts.append(starts[-1] + float(mt) + self.dwell)
        self.starts = starts if segs else []
        self.duration = (self.starts[-1] + float(times[-1])) if segs else 0.0

    def segment_index(self, t: float) -> int:
        """Index of the segment active (or last started) at time t; 0 before the start."""
        if not self.starts:
            return 0
        return max(0, bisect.bisect_right(self.starts, t) - 1)

    def sample(self, t: float) -> Sample:
        zero = np.zeros(self.n)
        if not self.starts or t <= 0.0:
            return self.points[0].copy(), zero, zero.copy()
        i = self.segment_index(t)
        mt = float(self.move_times[i])
        s, ds, dds = min_jerk_profile((t - self.starts[i]) / mt)
        delta = self.points[i + 1] - self.points[i]
        return self.points[i] + delta * s, delta * (ds / mt), delta * (dds / mt**2)


def random_targets(
    rng: np.random.Generator,
    low: FloatArray | Sequence[float] | float,
    high: FloatArray | Sequence[float] | float,
    rate: float,
    count: int,
    start: FloatArray | Sequence[float] | float | None = None,
    min_distance: float = 0.0,
) -> PointToPoint:
    """Minimum-jerk moves between pseudo-random points at ``rate`` moves per second.

    Seed 003 ch. 3: "a minimum jerk trajectory between two points pseudo-randomly
    distributed between the bounds of FINGER's workspace ... at 1.5 Hz, regardless of
    movement size". Targets are drawn uniformly in [low, high] from the given seeded
    Generator (re-drawn while closer than ``min_distance`` to the previous point, at most
    100 times). ``count`` is the number of moves.
    """
    lo = _vec(low, 'low')
    hi = np.broadcast_to(_vec(high, 'high'), lo.shape)
    if not np.all(hi >= lo):
        raise TrajectoryError('high must be >= low')
    if rate <= 0.0 or count < 1:
        raise TrajectoryError('rate must be > 0 and count >= 1')
    first = 0.5 * (lo + hi) if start is None else np.broadcast_to(_vec(start, 'start'), lo.shape)
    pts = [np.array(first, dtype=float)]
    for _ in range(count):
        cand = rng.uniform(lo, hi)
        for _retry in range(100):
            if np.linalg.norm(cand - pts[-1]) >= min_distance:
                break
            cand = rng.uniform(lo, hi)
        pts.append(cand)
    return PointToPoint(np.array(pts), 1.0 / rate)


def center_out(
    home: FloatArray | Sequence[float],
    radius: float,
    n_targets: int = 8,
    reach_time: float = 1.0,
    rng: np.random.Generator | None = None,
    return_home: bool = True,
    dwell: float = 0.0,
) -> PointToPoint:
    """Centre-out reaching (seed 003 ch. 5): home -> target -> home for N targets on a circle.

    Targets lie at ``home + radius (cos a_k, sin a_k)`` in the first two coordinates with
    ``a_k = 2 pi k / N``; with ``rng`` they are visited in a random order. Each reach lasts
    ``reach_time`` (s; 1 s in the seed).
    """
    h = _vec(home, 'home')
    if h.size < 2:
        raise TrajectoryError('center_out needs at least two coordinates')
    if radius <= 0.0 or n_targets < 1:
        raise TrajectoryError('radius must be > 0 and n_targets >= 1')
    order = np.arange(n_targets) if rng is None else rng.permutation(n_targets)
    pts = [h.copy()]
    for k in order:
        a = 2.0 * math.pi * float(k) / n_targets
        tgt = h.copy()
        tgt[0] += radius * math.cos(a)
        tgt[1] += radius * math.sin(a)
        pts.append(tgt)
        if return_home:
            pts.append(h.copy())
    return PointToPoint(np.array(pts), reach_time, dwell)


class Hold:
    """A constant position (zero velocity and acceleration) for ``duration`` (default inf)."""

    def __init__(
        self, position: FloatArray | Sequence[float] | float, duration: float = math.inf
    ) -> None:
        self.position = _vec(position, 'position')
        self.n = int(self.position.size)
        self.duration = float(duration)

    def sample(self, t: float) -> Sample:
        return self.position.copy(), np.zeros(self.n), np.zeros(self.n)


class Waypoints:
    """Taught way-point path of seed 004 section 5.1, repeated ``cycles`` times.

    The path joins the taught joint-space points by straight lines traversed at constant
    speed ``speed`` (Euclidean norm of the joint velocity, rad/s or m/s). ``mode``:

    * ``'back_and_forth'``: p0 -> ... -> p_last, pause, p_last -> ... -> p0, pause;
    * ``'cycle'``: p0 -> ... -> p_last -> p0, pause.

    ``end_pause`` (s) is the pause at each end (1 s in the seed's single-joint training).
    ``smoothing`` (s) > 0 replaces the corners by a moving average of width ``smoothing``
    over the linear path (the seed's future work): exact parabolic blends (constant
    acceleration) of that duration at each corner, constant speed elsewhere. The position
    is the analytic integral of the piecewise-linear path, so no sampling error enters;
    the smoothed path lags the linear one by ``smoothing / 2`` and lasts ``smoothing``
    longer.
    """

    def __init__(
        self,
        points: FloatArray | Sequence[Sequence[float]],
        speed: float,
        mode: str = 'back_and_forth',
        end_pause: float = 0.0,
        cycles: float = math.inf,
        smoothing: float = 0.0,
    ) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1:
            pts = pts[:, None]
        if pts.ndim != 2 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
            raise TrajectoryError('way-points must be a finite (k, n) array with k >= 2')
        if not speed > 0.0:
            raise TrajectoryError(f'speed must be > 0, got {speed}')
        if mode not in ('back_and_forth', 'cycle'):
            raise TrajectoryError(f"mode must be 'back_and_forth' or 'cycle', got {mode!r}")
        if end_pause < 0.0 or smoothing < 0.0:
            raise TrajectoryError('end_pause and smoothing must be >= 0 s')
        if not cycles > 0:
            raise TrajectoryError('cycles must be > 0')
        self.points = pts
        self.n = int(pts.shape[1])
        self.speed = float(speed)
        self.mode = mode
        self.end_pause = float(end_pause)
        self.smoothing = float(smoothing)
        self.cycles = float(cycles)
        k = pts.shape[0]
        if mode == 'back_and_forth':
            route = [*range(k), *range(k - 2, -1, -1)]
            pause_at = {k - 1, len(route) - 1}
        else:
            route = [*range(k), 0]
            pause_at = {len(route) - 1}
        times: list[float] = [0.0]
        kpts: list[FloatArray] = [pts[route[0]]]
        for step, idx in enumerate(route[1:], start=1):
            dist = float(np.linalg.norm(pts[idx] - kpts[-1]))
            if dist > 0.0:
                times.append(times[-1] + dist / self.speed)
                kpts.append(pts[idx])
            if step in pause_at and self.end_pause > 0.0:
                times.append(times[-1] + self.end_pause)
                kpts.append(pts[idx])
        if times[-1] <= 0.0:
            raise TrajectoryError('way-points do not define any motion')
        self.knot_times = np.array(times)
        self.knot_points = np.array(kpts)
        self.period = float(times[-1])
        if self.smoothing >= self.period:
            raise TrajectoryError('smoothing must be shorter than one period')
        self._path_end = self.period * self.cycles
        self.duration = self._path_end + self.smoothing
        seg_int = 0.5 * (self.knot_points[1:] + self.knot_points[:-1]) * np.diff(
            self.knot_times
        )[:, None]
        self._cum = np.vstack([np.zeros(self.n), np.cumsum(seg_int, axis=0)])

    def segment_index(self, t: float) -> int:
        """Repetition (cycle) index at time t, 0-based."""
        return int(min(max(0.0, t), self._path_end) // self.period)

    def _locate(self, t: float) -> tuple[int, int, float]:
        """(repetition k, knot segment i, local time) for 0 <= t <= path end."""
        k = math.floor(t / self.period)
        tl = t - k * self.period
        i = int(np.searchsorted(self.knot_times, tl, side='right')) - 1
        i = min(max(i, 0), len(self.knot_times) - 2)
        return k, i, tl

    def _linear(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Unsmoothed position and velocity at t (at rest outside the path's span)."""
        inside = 0.0 < t < self._path_end
        t = min(max(t, 0.0), self._path_end)
        _, i, tl = self._locate(t)
        t0, t1 = self.knot_times[i], self.knot_times[i + 1]
        p0, p1 = self.knot_points[i], self.knot_points[i + 1]
        pos = p0 + (p1 - p0) * ((tl - t0) / (t1 - t0))
        vel = (p1 - p0) / (t1 - t0) if inside else np.zeros(self.n)
        return pos, vel

    def _integral(self, t: float) -> FloatArray:
        """Integral of the unsmoothed path from 0 to t (constant extension outside)."""
        if t <= 0.0:
            return np.asarray(self.knot_points[0] * t, dtype=float)
        if t > self._path_end:
            end_pos, _ = self._linear(self._path_end)
            return self._integral(self._path_end) + end_pos * (t - self._path_end)
        k, i, tl = self._locate(t)
        p_t, _ = self._linear(t)
        partial = 0.5 * (self.knot_points[i] + p_t) * (tl - self.knot_times[i])
        return np.asarray(k * self._cum[-1] + self._cum[i] + partial, dtype=float)

    def sample(self, t: float) -> Sample:
        if self.smoothing <= 0.0:
            pos, vel = self._linear(t)
            return pos, vel, np.zeros(self.n)
        w = self.smoothing
        pos = (self._integral(t) - self._integral(t - w)) / w
        p_now, v_now = self._linear(t)
        p_then, v_then = self._linear(t - w)
        return pos, (p_now - p_then) / w, (v_now - v_then) / w


class LeadIn:
    """Approach ``path``'s start from ``start`` by a minimum-jerk move, then run ``path``.

    ``sample(t)`` is the move for ``0 <= t < lead_time`` and ``path.sample(t - lead_time)``
    after it. ``segment_index`` is 0 during the approach and the path's own index + 1 after
    it, so the approach is a segment of its own (metrics that cut cycles at segment changes
    see it as a short extra cycle, not as part of the first repetition).
    """

    def __init__(self, start: FloatArray | Sequence[float], path: Trajectory,
                 lead_time: float) -> None:
        if not lead_time > 0.0:
            raise TrajectoryError(f'lead-in time must be > 0 s, got {lead_time}')
        first = path.sample(0.0)[0]
        x0 = _vec(start, 'start')
        if x0.size != path.n:
            raise TrajectoryError(f'lead-in start has {x0.size} coordinates, the path {path.n}')
        self.approach = MinimumJerk(x0, first, lead_time)
        self.path = path
        self.lead_time = float(lead_time)
        self.n = path.n
        self.duration = self.lead_time + float(path.duration)

    def segment_index(self, t: float) -> int:
        if t < self.lead_time:
            return 0
        inner = getattr(self.path, 'segment_index', None)
        return 1 + (int(inner(t - self.lead_time)) if callable(inner) else 0)

    def sample(self, t: float) -> Sample:
        if t < self.lead_time:
            return self.approach.sample(t)
        return self.path.sample(t - self.lead_time)
