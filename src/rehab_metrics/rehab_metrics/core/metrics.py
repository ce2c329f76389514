"""Therapy metrics of the seeds as pure functions and streaming accumulators (ROS-free).

Units. Joint quantities are in the robot's SI units: rad (revolute) or m (prismatic) for
positions, N*m or N for efforts. Work of a joint effort over its own coordinate is then in J
(N*m x rad or N x m). The seed 000 work index multiplies the *tip force* f_e (N) by the
*joint angle* increment (rad), so its unit is N*rad (numerically J per metre of lever arm);
both are offered and named apart (``work_index`` vs ``work``).

Every batch function has a streaming twin (an ``*Accumulator`` class) that gives the same
number sample by sample, so the live metrics node and the offline analysis agree.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehab_metrics.errors import MetricInputError

FloatArray = NDArray[np.float64]

__all__ = [
    'AssistanceEpisode',
    'AssistanceTracker',
    'BoxStats',
    'CHATTER_SATURATED',
    'CHATTER_SIGN_CHANGES',
    'EFFORT_BANDWIDTH',
    'EffortQuality',
    'FloatArray',
    'INDIVIDUATION_RATIO_LIMIT',
    'PositionError',
    'SUCCESS_WINDOW',
    'SignalAccumulator',
    'SignalStats',
    'SuccessRateWindow',
    'TrackingAccumulator',
    'box_stats',
    'distance_error',
    'effort_quality',
    'effort_ratio',
    'individuation_ratio',
    'individuation_summary',
    'max_rom',
    'motor_function_index',
    'mean_abs_power',
    'position_error',
    'signal_stats',
    'strength_index',
    'success_rate',
    'work_index',
]

SUCCESS_WINDOW = 25
"""Notes in the moving success-rate window (seed 003 ch. 2: "the 25 preceding notes")."""

INDIVIDUATION_RATIO_LIMIT = 1.25
"""Blocked notes with wrong > 1.25 x right finger force are taken as a wrong-note attempt
and dropped from the individuation analysis (seed 003 ch. 2)."""


def _vector(x: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise MetricInputError(f'{name} must be a 1-D sequence of samples, got shape {a.shape}')
    if a.size == 0:
        raise MetricInputError(f'{name} is empty: no samples')
    if not np.all(np.isfinite(a)):
        raise MetricInputError(f'{name} holds non-finite samples (NaN or inf)')
    return a


def _pair(a: ArrayLike, b: ArrayLike, na: str, nb: str) -> tuple[FloatArray, FloatArray]:
    x, y = _vector(a, na), _vector(b, nb)
    if x.shape != y.shape:
        raise MetricInputError(f'{na} has {x.size} samples but {nb} has {y.size}')
    return x, y


# ------------------------------------------------------------------------------------------
# Seed 000: P, ROM, S, W
# ------------------------------------------------------------------------------------------

def motor_function_index(theta_d: ArrayLike, theta: ArrayLike) -> float:
    """Motor function index P = 1 - |sum theta_d - sum theta| / sum |theta_d|, clipped to
    [0, 1] (seed 000 eq. 24).

    ``theta_d`` is the desired (rehab) trajectory, ``theta`` the measured angle, sampled at
    the same instants (rad | m). P = 1 for perfect tracking.

    The seed writes the denominator as sum theta_d and states P in [0, 1]; its trajectory
    (0 .. 2.09 rad) never changes sign. We divide by the reference's total magnitude
    sum |theta_d| instead: for a reference of one sign this *is* the seed's formula (a
    positive reference gives exactly eq. 24, a negative one, such as RehabRoby's elbow
    flexion, the P of its mirror image instead of 2 - P), and for a reference crossing zero
    (sum theta_d near 0, where eq. 24 blows up) it stays well defined: the area mismatch
    relative to the area the reference sweeps. The raw value can fall below 0 (the actual
    sum more than twice the desired); it is clipped to the seed's range [0, 1]. NaN when
    the reference is identically zero (P undefined).
    """
    d, a = _pair(theta_d, theta, 'theta_d', 'theta')
    return _p_index(float(np.sum(d)), float(np.sum(a)), float(np.sum(np.abs(d))))


def _p_index(sum_d: float, sum_a: float, sum_abs_d: float) -> float:
    if sum_abs_d == 0.0:
        return math.nan
    return min(1.0, max(0.0, 1.0 - abs(sum_d - sum_a) / sum_abs_d))


def max_rom(theta: ArrayLike) -> float:
    """Maximum range of motion theta_maxROM = max_k theta(k) (seed 000 eq. 25), rad."""
    return float(np.max(_vector(theta, 'theta')))


def strength_index(force: ArrayLike) -> float:
    """Strength index S = max_k f_e(k) (seed 000 eq. 26), N (or the unit of ``force``)."""
    return float(np.max(_vector(force, 'force')))


def work_index(force: ArrayLike, theta: ArrayLike) -> float:
    """Work index W = sum_k f_e(k) * (theta(k) - theta(k-1)), k = 2..N (seed 000 eq. 27).

    The force of sample k multiplies the increment that ends at sample k. With f_e in N and
    theta in rad this is N*rad (the seed writes J); with a joint effort in N*m it is J.
    Signed: motion against the force counts negative. One sample gives 0.
    """
    f, th = _pair(force, theta, 'force', 'theta')
    return float(np.sum(f[1:] * np.diff(th)))


# ------------------------------------------------------------------------------------------
# Seed 002: position error
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PositionError:
    """Statistics of e = target - actual over the samples (same unit as the inputs)."""

    rms: float
    max_abs: float
    mean_abs: float
    n: int


def position_error(target: ArrayLike, actual: ArrayLike) -> PositionError:
    """RMS, maximum and mean absolute of target - actual (seed 002 Table 4.2)."""
    d, a = _pair(target, actual, 'target', 'actual')
    e = d - a
    return PositionError(rms=float(np.sqrt(np.mean(e * e))), max_abs=float(np.max(np.abs(e))),
                         mean_abs=float(np.mean(np.abs(e))), n=int(e.size))


class _Pending:
    """Rows of ``k`` parallel arrays waiting to be folded into running sums.

    Rows come in blocks of any size (one sample, or many at once) and leave in batches of
    exactly the accumulator's batch size, each a fresh contiguous array: the arithmetic of a
    fold depends on the rows alone, never on how they arrived (live one by one, offline in
    bulk).
    """

    def __init__(self, k: int) -> None:
        self.k = k
        self.blocks: list[tuple[FloatArray, ...]] = []
        self.rows = 0

    def add(self, arrays: tuple[FloatArray, ...]) -> None:
        self.blocks.append(arrays)
        self.rows += int(arrays[0].shape[0])

    def take(self, n: int) -> tuple[FloatArray, ...]:
        """The first ``n`` pending rows (n <= rows)."""
        parts: list[tuple[FloatArray, ...]] = []
        need = n
        while need:
            block = self.blocks[0]
            m = int(block[0].shape[0])
            if m <= need:
                parts.append(block)
                self.blocks.pop(0)
                need -= m
            else:
                parts.append(tuple(x[:need] for x in block))
                self.blocks[0] = tuple(x[need:] for x in block)
                need = 0
        self.rows -= n
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(self.k))

    def all(self) -> tuple[FloatArray, ...]:
        """Every pending row, without taking them."""
        return tuple(np.concatenate([b[i] for b in self.blocks]) for i in range(self.k))

    def copy(self) -> _Pending:
        out = _Pending(self.k)
        out.blocks, out.rows = list(self.blocks), self.rows
        return out


class _TrackingSums:
    """Running sums of :class:`TrackingAccumulator` (one per fold of a batch of samples)."""

    def __init__(self, n: int) -> None:
        self.count = 0
        self.sum_d = np.zeros(n)
        self.sum_abs_d = np.zeros(n)
        self.sum_a = np.zeros(n)
        self.sum_e2 = np.zeros(n)
        self.sum_abs = np.zeros(n)
        self.max_abs = np.zeros(n)
        self.max_pos = np.full(n, -math.inf)
        self.min_pos = np.full(n, math.inf)
        self.max_force = np.full(n, -math.inf)
        self.work = np.zeros(n)
        self.prev: FloatArray | None = None

    def copy(self) -> _TrackingSums:
        out = _TrackingSums(0)
        out.__dict__.update({k: (v.copy() if isinstance(v, np.ndarray) else v)
                             for k, v in self.__dict__.items()})
        return out

    def fold(self, d: FloatArray, a: FloatArray, f: FloatArray) -> None:
        """Add a batch: (rows, n) desired, actual and force samples."""
        e = d - a
        ae = np.abs(e)
        self.count += int(d.shape[0])
        self.sum_d += d.sum(axis=0)
        self.sum_abs_d += np.abs(d).sum(axis=0)
        self.sum_a += a.sum(axis=0)
        self.sum_e2 += (e * e).sum(axis=0)
        self.sum_abs += ae.sum(axis=0)
        self.max_abs = np.maximum(self.max_abs, ae.max(axis=0))
        self.max_pos = np.maximum(self.max_pos, a.max(axis=0))
        self.min_pos = np.minimum(self.min_pos, a.min(axis=0))
        self.max_force = np.maximum(self.max_force, f.max(axis=0))
        path = a if self.prev is None else np.vstack([self.prev[None, :], a])
        fw = f[1:] if self.prev is None else f
        if path.shape[0] > 1:
            self.work += (fw * np.diff(path, axis=0)).sum(axis=0)
        self.prev = a[-1].copy()


class TrackingAccumulator:
    """Streaming P, ROM, S, W and position error for n joints (seed 000 and seed 002).

    ``update(target, position, force)`` takes arrays of shape (n,): desired and measured
    positions (rad | m) and the force used for S and W (any unit; the caller names it);
    ``update_many`` takes many samples as (samples, n) arrays, with the same result as
    updating them one by one. The results equal the batch functions above on the stacked
    samples.

    Samples are folded into the running sums in fixed batches of ``BATCH`` (vectorised: a
    1 kHz stream must cost little); reading a result folds the pending samples into a copy,
    so when and how often results are read never changes the arithmetic (live = offline).
    """

    BATCH = 256

    def __init__(self, n: int) -> None:
        if n <= 0:
            raise MetricInputError(f'a tracking accumulator needs at least one joint, got {n}')
        self.n = n
        self.count = 0
        self._sums = _TrackingSums(n)
        self._rows = _Pending(3)

    def update(self, target: FloatArray, position: FloatArray, force: FloatArray) -> None:
        shape = (self.n,)
        if target.shape != shape or position.shape != shape or force.shape != shape:
            raise MetricInputError(
                f'target, position and force must have shape ({self.n},), got '
                f'{target.shape}, {position.shape}, {force.shape}')
        self.update_many(target[None, :], position[None, :], force[None, :])

    def update_many(self, target: FloatArray, position: FloatArray, force: FloatArray
                    ) -> None:
        """Many samples at once: (samples, n) arrays."""
        shape = (target.shape[0], self.n)
        if target.shape != shape or position.shape != shape or force.shape != shape:
            raise MetricInputError(
                f'target, position and force must have shape (samples, {self.n}), got '
                f'{target.shape}, {position.shape}, {force.shape}')
        self._rows.add((target, position, force))
        self.count += shape[0]
        while self._rows.rows >= self.BATCH:
            self._sums.fold(*self._rows.take(self.BATCH))

    def break_path(self) -> None:
        """Start a new path: the next sample adds no work increment (e.g. a new trial)."""
        if self._rows.rows:
            self._sums.fold(*self._rows.take(self._rows.rows))
        self._sums.prev = None

    def clone(self) -> TrackingAccumulator:
        """An independent copy (the pending sample arrays are shared: never mutated)."""
        out = TrackingAccumulator(self.n)
        out.count = self.count
        out._sums = self._sums.copy()
        out._rows = self._rows.copy()
        return out

    def _view(self) -> _TrackingSums:
        if not self._rows.rows:
            return self._sums
        view = self._sums.copy()
        view.fold(*self._rows.all())
        return view

    def _per_joint(self, values: FloatArray) -> list[float]:
        if self.count == 0:
            return [math.nan] * self.n
        return [float(v) for v in values]

    def motor_function_index(self) -> list[float]:
        """P per joint (see :func:`motor_function_index`)."""
        v = self._view()
        if self.count == 0:
            return [math.nan] * self.n
        return [_p_index(float(sd), float(sa), float(sad))
                for sd, sa, sad in zip(v.sum_d, v.sum_a, v.sum_abs_d, strict=True)]

    def rom_max(self) -> list[float]:
        return self._per_joint(self._view().max_pos)

    def rom_min(self) -> list[float]:
        return self._per_joint(self._view().min_pos)

    def strength(self) -> list[float]:
        return self._per_joint(self._view().max_force)

    def work(self) -> list[float]:
        return self._per_joint(self._view().work)

    def error_rms(self) -> list[float]:
        v = self._view()
        return self._per_joint(np.sqrt(v.sum_e2 / max(self.count, 1)))

    def error_max(self) -> list[float]:
        return self._per_joint(self._view().max_abs)

    def error_mean_abs(self) -> list[float]:
        v = self._view()
        return self._per_joint(v.sum_abs / max(self.count, 1))


# ------------------------------------------------------------------------------------------
# Effort, power and task-space error (statistics of one signal per joint)
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SignalStats:
    """RMS, maximum |x|, mean and mean |x| of one signal's samples (unit of the signal)."""

    rms: float
    max_abs: float
    mean: float
    mean_abs: float
    n: int


def signal_stats(x: ArrayLike) -> SignalStats:
    """Statistics of a sampled signal, e.g. an actuator effort: a sinusoid of amplitude A
    over whole periods has rms A/sqrt(2), max_abs A, mean 0 and mean_abs 2A/pi."""
    a = _vector(x, 'x')
    return SignalStats(rms=float(np.sqrt(np.mean(a * a))), max_abs=float(np.max(np.abs(a))),
                       mean=float(np.mean(a)), mean_abs=float(np.mean(np.abs(a))),
                       n=int(a.size))


def mean_abs_power(effort: ArrayLike, velocity: ArrayLike) -> float:
    """Mean |effort x velocity| over the samples: the actuator's mean mechanical power, W
    (N*m x rad/s or N x m/s), positive whether the motor drives or brakes the joint."""
    e, v = _pair(effort, velocity, 'effort', 'velocity')
    return float(np.mean(np.abs(e * v)))


def distance_error(target: ArrayLike, actual: ArrayLike) -> PositionError:
    """Statistics of the distance |target - actual| between two points per sample.

    ``target`` and ``actual`` have shape (samples, coordinates), e.g. the hand position
    and its task-space target (m). ``rms`` is sqrt(mean |e|^2), ``max_abs`` max |e|.
    """
    d = np.asarray(target, dtype=np.float64)
    a = np.asarray(actual, dtype=np.float64)
    if d.ndim != 2 or d.shape != a.shape or d.shape[0] == 0:
        raise MetricInputError(f'target and actual must be non-empty (samples, coordinates) '
                               f'arrays of one shape, got {d.shape} and {a.shape}')
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(a))):
        raise MetricInputError('target or actual holds non-finite samples (NaN or inf)')
    dist = np.sqrt(np.sum((d - a) ** 2, axis=1))
    return PositionError(rms=float(np.sqrt(np.mean(dist * dist))),
                         max_abs=float(np.max(dist)), mean_abs=float(np.mean(dist)),
                         n=int(dist.size))


class _SignalSums:
    """Running sums of :class:`SignalAccumulator`."""

    def __init__(self, n: int) -> None:
        self.sum = np.zeros(n)
        self.sum_abs = np.zeros(n)
        self.sum_sq = np.zeros(n)
        self.max_abs = np.zeros(n)

    def copy(self) -> _SignalSums:
        out = _SignalSums(0)
        out.sum, out.sum_abs = self.sum.copy(), self.sum_abs.copy()
        out.sum_sq, out.max_abs = self.sum_sq.copy(), self.max_abs.copy()
        return out

    def fold(self, x: FloatArray) -> None:
        """Add a batch: (rows, n) samples."""
        ax = np.abs(x)
        self.sum += x.sum(axis=0)
        self.sum_abs += ax.sum(axis=0)
        self.sum_sq += (x * x).sum(axis=0)
        self.max_abs = np.maximum(self.max_abs, ax.max(axis=0))


class SignalAccumulator:
    """Streaming :func:`signal_stats` of n channels (joints, or any stacked signals).

    ``update(x)`` takes one sample of shape (n,). Folded in fixed batches like
    :class:`TrackingAccumulator`, so the results do not depend on when they are read.
    Every result is NaN per channel before the first sample.
    """

    BATCH = 256

    def __init__(self, n: int) -> None:
        if n <= 0:
            raise MetricInputError(f'a signal accumulator needs at least one channel, got {n}')
        self.n = n
        self.count = 0
        self._shape = (n,)
        self._sums = _SignalSums(n)
        self._rows = _Pending(1)

    def update(self, x: FloatArray) -> None:
        if x.shape != self._shape:
            raise MetricInputError(f'a sample must have shape ({self.n},), got {x.shape}')
        self.update_many(x[None, :])

    def update_many(self, x: FloatArray) -> None:
        """Many samples at once: a (samples, n) array; the same result as one by one."""
        if x.ndim != 2 or x.shape[1] != self.n:
            raise MetricInputError(f'samples must have shape (samples, {self.n}), got '
                                   f'{x.shape}')
        self._rows.add((x,))
        self.count += int(x.shape[0])
        while self._rows.rows >= self.BATCH:
            self._sums.fold(self._rows.take(self.BATCH)[0])

    def clone(self) -> SignalAccumulator:
        """An independent copy (the pending sample arrays are shared: never mutated)."""
        out = SignalAccumulator(self.n)
        out.count = self.count
        out._sums = self._sums.copy()
        out._rows = self._rows.copy()
        return out

    def _view(self) -> _SignalSums:
        if not self._rows.rows:
            return self._sums
        view = self._sums.copy()
        view.fold(self._rows.all()[0])
        return view

    def _per_channel(self, values: FloatArray) -> list[float]:
        if self.count == 0:
            return [math.nan] * self.n
        return [float(v) for v in values]

    def rms(self) -> list[float]:
        return self._per_channel(np.sqrt(self._view().sum_sq / max(self.count, 1)))

    def max_abs(self) -> list[float]:
        return self._per_channel(self._view().max_abs)

    def mean(self) -> list[float]:
        return self._per_channel(self._view().sum / max(self.count, 1))

    def mean_abs(self) -> list[float]:
        return self._per_channel(self._view().sum_abs / max(self.count, 1))


# ------------------------------------------------------------------------------------------
# Quality of a commanded effort (issue 16): is the command smooth or does it chatter?
# ------------------------------------------------------------------------------------------

SATURATION_FRACTION = 0.99
"""A sample is *at the limit* when |effort| >= this fraction of the joint's effort limit."""

SWING_FLOOR = 0.1
"""Sign changes are counted among samples with |effort| above this fraction of the peak
|effort| (smaller swings around zero are noise, as ``shared/tools/effort_check.py`` has it)."""

EFFORT_BANDWIDTH = 10.0
"""Hz: the therapy movements of the seeds are below a few Hz (seed 003's FINGER loop has an
8 Hz bandwidth); effort variance above this is not the movement's."""

CHATTER_SIGN_CHANGES = 20.0
"""Sign changes per second above which a joint's command chatters (issue 16)."""

CHATTER_SATURATED = 0.05
"""Share of samples at the limit above which a joint's command chatters (issue 16)."""


@dataclass(frozen=True)
class EffortQuality:
    """Smoothness figures of one joint's commanded effort over a stretch of samples.

    ``saturated_share``: share of samples with |u| >= 0.99 x limit (1; NaN without a limit);
    ``sign_changes_per_s``: sign changes of u among the samples above a tenth of the peak,
    per second of the stretch (1/s); ``hf_power_share``: share of u's variance at
    frequencies above ``bandwidth`` (1); ``peak``: max |u|; ``n`` samples; ``duration`` s.
    """

    saturated_share: float
    sign_changes_per_s: float
    hf_power_share: float
    peak: float
    n: int
    duration: float

    @property
    def chatters(self) -> bool:
        """More than 20 sign changes a second or more than 5 % of the samples at the limit
        (issue 16's bounds; NaN figures never chatter)."""
        return bool(self.sign_changes_per_s > CHATTER_SIGN_CHANGES
                    or self.saturated_share > CHATTER_SATURATED)


def effort_quality(t: ArrayLike, effort: ArrayLike, limit: float,
                   bandwidth: float = EFFORT_BANDWIDTH) -> EffortQuality:
    """Smoothness of a commanded effort ``effort(t)`` (one joint, N*m | N; t in s).

    * at the limit: mean(|u| >= 0.99 ``limit``); NaN when the limit is unknown (NaN, <= 0);
    * sign changes per second: the samples with |u| > max(0.1 peak, 1e-12) keep their sign;
      changes of sign between consecutive kept samples, divided by t[-1] - t[0];
    * high-frequency share: the mean is removed, the samples are taken as uniformly spaced
      at the median step (a control loop's period; ticks lost on the way blur the spectrum
      a little, they do not move power across the band), and the power of the FFT bins above
      ``bandwidth`` is divided by the power of all bins but DC. A constant command has no
      variance and gives 0; NaN when the sampling cannot resolve ``bandwidth`` (Nyquist at
      or below it) or there are fewer than 2 samples.
    """
    tt, u = _pair(t, effort, 't', 'effort')
    n = int(u.size)
    au = np.abs(u)
    peak = float(au.max())
    sat = (float(np.mean(au >= SATURATION_FRACTION * limit))
           if math.isfinite(limit) and limit > 0.0 else math.nan)
    duration = float(tt[-1] - tt[0])
    if n < 2 or not duration > 0.0:
        return EffortQuality(sat, math.nan, math.nan, peak, n, max(duration, 0.0))
    kept = np.sign(u[au > max(SWING_FLOOR * peak, 1e-12)])
    changes = int(np.count_nonzero(kept[1:] != kept[:-1]))
    dt = float(np.median(np.diff(tt)))
    hf = math.nan
    if dt > 0.0 and 0.5 / dt > bandwidth:
        x = u - u.mean()
        power = np.abs(np.fft.rfft(x)) ** 2
        freq = np.fft.rfftfreq(n, dt)
        total = float(power[1:].sum())
        hf = float(power[freq > bandwidth].sum()) / total if total > 0.0 else 0.0
    return EffortQuality(sat, changes / duration, hf, peak, n, duration)


# ------------------------------------------------------------------------------------------
# Seed 002: assistance episodes from the supervisor state
# ------------------------------------------------------------------------------------------

@dataclass
class AssistanceEpisode:
    """One stay in the ASSISTING state: start and end time (s); ``end`` None while open."""

    start: float
    end: float | None = None

    def duration(self, now: float) -> float:
        return (self.end if self.end is not None else now) - self.start


@dataclass
class AssistanceTracker:
    """Counts entries into the assisting state and the time spent in it (seed 002 Table 4.3).

    ``update(t, assisting)`` is called with every supervisor state (time in s, True while
    the supervisor is in position-control assistance). Each False -> True edge opens an
    episode, True -> False closes it. Out-of-order times are ignored (kept monotonic).
    """

    episodes: list[AssistanceEpisode] = field(default_factory=list)
    last_time: float = -math.inf
    assisting: bool = False

    def update(self, t: float, assisting: bool) -> None:
        if t < self.last_time:
            return
        self.last_time = t
        if assisting and not self.assisting:
            self.episodes.append(AssistanceEpisode(start=t))
        elif not assisting and self.assisting:
            self.episodes[-1].end = t
        self.assisting = assisting

    def count(self, t0: float = -math.inf, t1: float = math.inf) -> int:
        """Episodes that started in [t0, t1)."""
        return sum(1 for e in self.episodes if t0 <= e.start < t1)

    def duration(self, now: float, t0: float = -math.inf, t1: float = math.inf) -> float:
        """Assisting time (s) inside [t0, min(t1, now)] (open episodes end at ``now``)."""
        total = 0.0
        hi_all = min(t1, now)
        for e in self.episodes:
            lo = max(e.start, t0)
            hi = min(e.end if e.end is not None else now, hi_all)
            if hi > lo:
                total += hi - lo
        return total


# ------------------------------------------------------------------------------------------
# Seed 003 ch. 2: success rate, effort, individuation
# ------------------------------------------------------------------------------------------

def _played(hit: object) -> bool:
    """A note outcome that was judged: a NaN (an unjudged note) is not a note played."""
    return not (isinstance(hit, float) and math.isnan(hit))


def success_rate(hits: Sequence[bool | float], window: int = SUCCESS_WINDOW) -> float:
    """Fraction of hits among the last ``window`` notes (seed 003 ch. 2).

    Before ``window`` notes have been played the rate is over the notes so far (the window
    is not padded with misses). A NaN entry is a note without a judgement: it is neither a
    hit nor a miss and takes no place in the window. NaN with no notes.
    """
    if window <= 0:
        raise MetricInputError(f'window must be >= 1 note, got {window}')
    last = [h for h in hits if _played(h)][-window:]
    if not last:
        return math.nan
    return sum(1 for h in last if h) / len(last)


class SuccessRateWindow:
    """Streaming form of :func:`success_rate`: ``add(hit)`` returns the rate after it."""

    def __init__(self, window: int = SUCCESS_WINDOW) -> None:
        if window <= 0:
            raise MetricInputError(f'window must be >= 1 note, got {window}')
        self.window = window
        self._last: deque[bool] = deque(maxlen=window)
        self.count = 0

    def add(self, hit: bool | float) -> float:
        if _played(hit):
            self._last.append(bool(hit))
            self.count += 1
        return self.rate()

    def rate(self) -> float:
        if not self._last:
            return math.nan
        return sum(self._last) / len(self._last)


def effort_ratio(peak_force: float, isometric_max: float) -> float:
    """Effort on a blocked note = peak force / isometric maximum of that finger (seed 003)."""
    if not isometric_max > 0.0 or not math.isfinite(isometric_max):
        raise MetricInputError(f'isometric_max must be a finite force > 0 N, got {isometric_max}')
    return float(peak_force) / float(isometric_max)


def individuation_ratio(wrong: float, right: float, min_force: float,
                        ratio_limit: float = INDIVIDUATION_RATIO_LIMIT) -> float:
    """Individuation of one blocked single-finger note: wrong / right normalised force.

    ``wrong`` and ``right`` are the peak forces of the finger that should stay still and of
    the finger that should move, each already normalised by its isometric maximum (seed 003
    ch. 2). Returns NaN for the notes the seed excludes: wrong > ``ratio_limit`` x right
    (the subject tried the wrong note) or neither finger above ``min_force`` (no measurable
    force: the note was missed entirely; also a right finger with no force at all, so that
    ``min_force = 0`` never divides by zero). 0 = perfect individuation.
    """
    if not (math.isfinite(wrong) and math.isfinite(right)):
        return math.nan
    if right <= 0.0 or (wrong < min_force and right < min_force):
        return math.nan      # the right finger applied no force: nothing to compare with
    if wrong > ratio_limit * right:
        return math.nan
    return wrong / right


def individuation_summary(pairs: Iterable[tuple[float, float]], min_force: float,
                          ratio_limit: float = INDIVIDUATION_RATIO_LIMIT) -> tuple[float, int]:
    """Session individuation of one finger: mean wrong / mean right over the kept notes.

    ``pairs`` are (wrong, right) normalised peak forces of blocked notes aimed at that
    finger. The seed divides "the average maximum normalized force applied by the incorrect
    finger by that of the correct finger" after the exclusions of
    :func:`individuation_ratio`. Returns (value, number of notes kept); NaN when none kept.
    """
    kept = [(w, r) for w, r in pairs
            if not math.isnan(individuation_ratio(w, r, min_force, ratio_limit))]
    if not kept:
        return math.nan, 0
    mean_w = sum(w for w, _ in kept) / len(kept)
    mean_r = sum(r for _, r in kept) / len(kept)
    return mean_w / mean_r, len(kept)


# ------------------------------------------------------------------------------------------
# Distributions (seed 000 Fig. 13-16)
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BoxStats:
    """Box-plot numbers of a sample: quartiles by linear interpolation, Tukey whiskers.

    ``whisker_low``/``whisker_high`` are the most extreme data within 1.5 IQR of the box
    (the convention of MATLAB's boxplot, which the seed's "+" outliers in Fig. 15 follow);
    ``minimum``/``maximum`` are the extreme data points; ``outliers`` lie beyond the whiskers.
    """

    n: int
    mean: float
    sd: float
    median: float
    q1: float
    q3: float
    whisker_low: float
    whisker_high: float
    minimum: float
    maximum: float
    outliers: tuple[float, ...]

    def as_dict(self) -> dict[str, object]:
        return {'n': self.n, 'mean': self.mean, 'sd': self.sd, 'median': self.median,
                'q1': self.q1, 'q3': self.q3, 'whisker_low': self.whisker_low,
                'whisker_high': self.whisker_high, 'min': self.minimum, 'max': self.maximum,
                'outliers': list(self.outliers)}


def box_stats(values: ArrayLike, whisker: float = 1.5) -> BoxStats:
    """Median, quartiles, whiskers and outliers of ``values`` (NaNs dropped).

    ``sd`` is the sample standard deviation (n - 1); NaN for a single value (undefined).
    """
    a = np.asarray(values, dtype=np.float64).ravel()
    a = a[~np.isnan(a)]
    if a.size == 0:
        raise MetricInputError('box statistics need at least one finite value')
    if not np.all(np.isfinite(a)):
        raise MetricInputError('box statistics got an infinite value')
    q1, med, q3 = (float(v) for v in np.percentile(a, [25.0, 50.0, 75.0]))
    iqr = q3 - q1
    # A few ulps of slack: values equal but for rounding (0.1 +- 1 ulp) interpolate to
    # quartiles that round onto one number, and a zero-width box would hold none of them.
    slack = 4.0 * float(np.spacing(max(abs(q1), abs(q3))))
    lo_fence, hi_fence = q1 - whisker * iqr - slack, q3 + whisker * iqr + slack
    inside = a[(a >= lo_fence) & (a <= hi_fence)]
    outliers = tuple(float(v) for v in np.sort(a[(a < lo_fence) | (a > hi_fence)]))
    return BoxStats(n=int(a.size), mean=float(np.mean(a)),
                    sd=float(np.std(a, ddof=1)) if a.size > 1 else math.nan,
                    median=med, q1=q1, q3=q3,
                    whisker_low=float(np.min(inside)), whisker_high=float(np.max(inside)),
                    minimum=float(np.min(a)), maximum=float(np.max(a)), outliers=outliers)
