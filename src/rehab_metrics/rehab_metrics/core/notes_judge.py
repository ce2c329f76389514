"""Judging the notes of the FINGER game (seed 003 ch. 2) from finger samples (ROS-free).

Rules (seed 003 section 2.3.4 and Fig. 2.12; the thresholds are ours, the seed gives none):

* A finger *reaches* a note when a sample inside the hit window
  ``[time - window, time + window]`` lies within ``tolerance`` of the target.
* A note is a **hit** when every finger of its lane reaches it (index / middle: one finger;
  both: each of the two, not necessarily on the same sample).
* After reaching a note a finger is *disarmed*: "the subjects must return the finger(s) to
  neutral position in order to hit the upcoming notes". It is re-armed by any sample within
  ``neutral_band`` of ``neutral``. A disarmed finger cannot reach a note.
* The note is judged (its :class:`NoteOutcome` emitted) once the samples pass
  ``time + hold + window``; the peak force of each finger is taken over
  ``[time - window, time + hold + window]`` in the flexion (positive) direction.
* Blocked notes (the robot holds the finger) never count in the success rate; their peak
  force / the subject's isometric maximum is the **effort**, and on single-finger blocked
  notes wrong / right normalised peak force is the **individuation** (exclusions of
  :func:`rehab_metrics.core.metrics.individuation_ratio`). The isometric maximum is the
  subject's own, measured before the game (seed 003 ch. 2); it is an input
  (``isometric_max``), with no default: without it effort and individuation are NaN.
* The success rate is over the last 25 judged non-blocked notes.

Defaults suit the FINGER curl coordinate (0..0.114 m) and the shipped song whose targets are
on levels 0.02 m apart: tolerance 0.01 m (half a level), window +-0.25 s, neutral band
0.02 m (below the lowest target 0.035 m minus the tolerance).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rehab_control.core.notes import Lane
from rehab_metrics.core.metrics import (
    SUCCESS_WINDOW,
    FloatArray,
    SuccessRateWindow,
    effort_ratio,
    individuation_ratio,
    individuation_summary,
    success_rate,
)
from rehab_metrics.errors import MetricInputError

__all__ = ['JudgeConfig', 'NoteJudge', 'NoteOutcome', 'NoteSpec', 'lane_of', 'note_summary']

INF = math.inf


def _p(default: object, description: str, unit: str, rng: tuple[float, float]) -> object:
    return field(default=default, metadata={'description': description, 'unit': unit,
                                            'range': rng})


@dataclass(frozen=True)
class JudgeConfig:
    """Tolerances of note judging (FINGER coordinate in m, force in N)."""

    tolerance: float = _p(0.01, 'distance to the target that counts as reached', 'm',
                          (0.0, 1.0))  # type: ignore[assignment]
    window: float = _p(0.25, 'half width of the hit window around the note time', 's',
                       (0.0, 10.0))  # type: ignore[assignment]
    neutral: float = _p(0.0, 'neutral finger position', 'm',
                        (-1.0, 1.0))  # type: ignore[assignment]
    neutral_band: float = _p(0.02, 'distance to neutral that re-arms a finger', 'm',
                             (0.0, 1.0))  # type: ignore[assignment]
    isometric_max: tuple[float, ...] = _p(
        (), "the subject's isometric maximum force [index, middle] (one value: both), "
        'measured before the game; empty = not known (effort and individuation NaN)', 'N',
        (1e-6, INF))  # type: ignore[assignment]
    min_force: float = _p(0.02, 'normalised force below which a finger applied no '
                          'measurable force', '1', (0.0, 1.0))  # type: ignore[assignment]
    ratio_limit: float = _p(1.25, 'blocked notes with wrong > limit x right are dropped '
                            'from individuation', '1', (0.0, INF))  # type: ignore[assignment]
    success_window: int = _p(SUCCESS_WINDOW, 'notes in the success-rate window', 'notes',
                             (1, 100000))  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if len(self.isometric_max) not in (0, 1, 2):
            raise MetricInputError(
                f'isometric_max needs 1 or 2 values [index, middle] N, got {self.isometric_max}')
        if any(not (v > 0.0 and math.isfinite(v)) for v in self.isometric_max):
            raise MetricInputError(f'isometric_max must be finite and > 0 N, got '
                                   f'{self.isometric_max}')

    def iso(self, finger: int) -> float:
        """Isometric maximum of a finger (N); NaN when not known."""
        if not self.isometric_max:
            return math.nan
        return float(self.isometric_max[finger if len(self.isometric_max) == 2 else 0])


@dataclass(frozen=True)
class NoteSpec:
    """A note to judge, with ``time`` already on the sample clock (s)."""

    id: int
    time: float
    lane: Lane
    target: float
    hold: float
    blocked: bool

    @property
    def close(self) -> float:
        return self.time + self.hold


@dataclass(frozen=True)
class NoteOutcome:
    """The judgement of one note (fields as rehab_interfaces/NoteResult)."""

    id: int
    lane: Lane
    time: float                  # s, note time on the sample clock
    judged_at: float             # s, time of the sample that closed the note
    hit: bool
    blocked: bool
    timing_error: float          # s, closest approach time - note time (NaN: no sample)
    position_error: float        # m, closest approach - target (NaN: no sample)
    peak_force: tuple[float, float]  # N [index, middle]
    effort: float                # blocked: peak / isometric max; else NaN
    individuation: float         # blocked single-finger: wrong / right; else NaN
    success_rate: float          # after this note, over the last non-blocked notes
    count: int                   # notes judged so far, this one included
    isometric_max: tuple[float, float] = (math.nan, math.nan)  # N [index, middle] used

    def as_dict(self) -> dict[str, object]:
        return {'id': self.id, 'lane': int(self.lane), 'time': self.time,
                'judged_at': self.judged_at, 'hit': self.hit, 'blocked': self.blocked,
                'timing_error': self.timing_error, 'position_error': self.position_error,
                'peak_force': list(self.peak_force), 'effort': self.effort,
                'individuation': self.individuation, 'success_rate': self.success_rate,
                'count': self.count, 'isometric_max': list(self.isometric_max)}


@dataclass
class _Pending:
    spec: NoteSpec
    reached: list[bool] = field(default_factory=lambda: [False, False])
    best: list[float] = field(default_factory=lambda: [INF, INF])      # |x - target|
    best_err: list[float] = field(default_factory=lambda: [math.nan, math.nan])
    best_time: list[float] = field(default_factory=lambda: [math.nan, math.nan])
    peak: list[float] = field(default_factory=lambda: [0.0, 0.0])


class NoteJudge:
    """Streaming note judge: ``add`` notes as they are announced, ``update`` with samples.

    ``update(t, position, force)`` takes one sample of both fingers (position in m, force in
    N, shape (2,)) in time order and returns the notes it closed. ``finish()`` judges the
    notes whose hit window had started when the data ended.
    """

    def __init__(self, config: JudgeConfig | None = None) -> None:
        self.config = config or JudgeConfig()
        self._pending: dict[int, _Pending] = {}
        self._judged: set[int] = set()
        self._armed = [True, True]
        self._rate = SuccessRateWindow(self.config.success_window)
        self.outcomes: list[NoteOutcome] = []
        self.last_time = -INF

    def add(self, note: NoteSpec) -> None:
        """Announce a note; repeats of the same id update it until its window opens."""
        if note.id in self._judged:
            return
        if not (math.isfinite(note.time) and math.isfinite(note.target)
                and math.isfinite(note.hold) and note.hold >= 0.0):
            raise MetricInputError(f'note {note.id}: time, target and hold must be finite '
                                   f'(hold >= 0), got {note}')
        old = self._pending.get(note.id)
        if old is not None and self.last_time >= old.spec.time - self.config.window:
            return  # already being judged: keep the announcement it started with
        self._pending[note.id] = _Pending(note)

    def update(self, t: float, position: FloatArray, force: FloatArray) -> list[NoteOutcome]:
        if position.shape != (2,) or force.shape != (2,):
            raise MetricInputError('note judging needs [index, middle] position and force')
        if t < self.last_time:
            raise MetricInputError(f'sample at {t} s is before the previous one '
                                   f'({self.last_time} s)')
        self.last_time = t
        cfg = self.config
        for f in (0, 1):
            if abs(float(position[f]) - cfg.neutral) <= cfg.neutral_band:
                self._armed[f] = True
        closed: list[NoteOutcome] = []
        for pend in sorted(self._pending.values(), key=lambda p: (p.spec.time, p.spec.id)):
            s = pend.spec
            if t < s.time - cfg.window:
                continue
            if t <= s.close + cfg.window:
                for f in (0, 1):
                    pend.peak[f] = max(pend.peak[f], float(force[f]))
            if t <= s.time + cfg.window:
                for f in s.lane.fingers():
                    err = float(position[f]) - s.target
                    if abs(err) < pend.best[f]:
                        pend.best[f] = abs(err)
                        pend.best_err[f] = err
                        pend.best_time[f] = t - s.time
                    if (not pend.reached[f] and self._armed[f] and not s.blocked
                            and abs(err) <= cfg.tolerance):
                        pend.reached[f] = True
                        self._armed[f] = False
            if t > s.close + cfg.window:
                closed.append(self._judge(pend, t))
        return closed

    def _judge(self, pend: _Pending, t: float) -> NoteOutcome:
        s = pend.spec
        cfg = self.config
        del self._pending[s.id]
        self._judged.add(s.id)
        fingers = s.lane.fingers()
        hit = (not s.blocked) and all(pend.reached[f] for f in fingers)
        worst = max(fingers, key=lambda f: pend.best[f])
        iso = (cfg.iso(0), cfg.iso(1))
        norm = [pend.peak[f] / iso[f] for f in (0, 1)]
        effort = math.nan
        indiv = math.nan
        if s.blocked:
            if all(math.isfinite(iso[f]) for f in fingers):
                effort = float(np.mean([effort_ratio(pend.peak[f], iso[f]) for f in fingers]))
            if s.lane is not Lane.BOTH:
                right = int(s.lane)
                indiv = individuation_ratio(norm[1 - right], norm[right], cfg.min_force,
                                            cfg.ratio_limit)
            rate = self._rate.rate()
        else:
            rate = self._rate.add(hit)
        out = NoteOutcome(
            id=s.id, lane=s.lane, time=s.time, judged_at=t, hit=hit, blocked=s.blocked,
            timing_error=pend.best_time[worst], position_error=pend.best_err[worst],
            peak_force=(pend.peak[0], pend.peak[1]), effort=effort, individuation=indiv,
            success_rate=rate, count=len(self.outcomes) + 1, isometric_max=iso)
        self.outcomes.append(out)
        return out

    def finish(self) -> list[NoteOutcome]:
        """Judge every note whose hit window had opened; drop notes never reached in time."""
        cfg = self.config
        out = []
        for pend in sorted(self._pending.values(), key=lambda p: (p.spec.time, p.spec.id)):
            if self.last_time >= pend.spec.time - cfg.window:
                out.append(self._judge(pend, self.last_time))
        self._pending.clear()
        return out

    def summary(self) -> dict[str, float]:
        """Numbers of the game so far (see :func:`note_summary`)."""
        return note_summary(self.outcomes, self.config)

    def success_curve(self) -> list[tuple[float, float]]:
        """(note time s, success rate after it) for every judged non-blocked note."""
        return [(o.time, o.success_rate) for o in self.outcomes if not o.blocked]


def note_summary(outcomes: Sequence[NoteOutcome], config: JudgeConfig) -> dict[str, float]:
    """Game numbers over ``outcomes``: success rate (last window and overall), hits, misses,
    blocked notes, mean effort and the individuation of each finger (seed 003 ch. 2).

    Forces are normalised by the isometric maximum each note was judged with
    (``NoteOutcome.isometric_max``); ``config`` gives the success window and exclusions."""
    played = [o for o in outcomes if not o.blocked]
    blocked = [o for o in outcomes if o.blocked]
    out: dict[str, float] = {
        'notes_judged': float(len(outcomes)),
        'notes_hit': float(sum(o.hit for o in played)),
        'notes_missed': float(sum(not o.hit for o in played)),
        'notes_blocked': float(len(blocked)),
        'success_rate': success_rate([o.hit for o in played], config.success_window),
        'success_rate_overall': (sum(o.hit for o in played) / len(played)
                                 if played else math.nan),
    }
    efforts = [o.effort for o in blocked if math.isfinite(o.effort)]
    out['effort_mean'] = float(np.mean(efforts)) if efforts else math.nan
    for f, name in ((0, 'index'), (1, 'middle')):
        # each note normalised by the isometric maximum it was judged with
        pairs = [(o.peak_force[1 - f] / o.isometric_max[1 - f],
                  o.peak_force[f] / o.isometric_max[f])
                 for o in blocked if o.lane == Lane(f)]
        value, kept = individuation_summary(pairs, config.min_force, config.ratio_limit)
        out[f'individuation.{name}'] = value
        out[f'individuation_notes.{name}'] = float(kept)
    return out


def lane_of(value: int) -> Lane:
    """Lane from a message value, with a clear error for anything else."""
    try:
        return Lane(int(value))
    except ValueError as exc:
        raise MetricInputError(f'note lane {value!r} is not one of 0, 1, 2') from exc


def finger_values(values: Sequence[float], joints: Sequence[int]) -> FloatArray:
    """Pick the [index, middle] values out of a robot's joint array."""
    return np.array([float(values[j]) for j in joints], dtype=np.float64)
