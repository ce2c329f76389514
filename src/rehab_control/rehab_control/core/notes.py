"""Note stream of the FINGER game (seed 003 ch. 2): songs, look-ahead, finger trajectory.

Song file format (YAML, one mapping)::

    title: Lantern Walk          # free text
    tempo: 90                    # beats per minute (> 0); informational and for `beat:`
    duration: 160.0              # s, optional; defaults to the last note's end + 2 s
    finger_range: [0.0, 0.114]   # m, optional; allowed target range (SPEC 1.3)
    notes:                       # in time order
      - time: 4.0                # s from the song start at which the note hits the line
        lane: index              # index | middle | both   (or 0 | 1 | 2)
        target: 0.080            # m of finger flexion to reach at `time`
        hold: 0.30               # s to stay at the target (>= 0)
      - beat: 8                  # alternatively the time in beats: time = beat * 60 / tempo
        lane: both
        target: 0.060
        hold: 0.0

Lane values equal ``rehab_interfaces/Note.LANE_*``. A finger's next note must start after
its previous note's hold has ended (the finger has to return to neutral in between).
"""

from __future__ import annotations

import bisect
import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rehab_control.core.base import FloatArray
from rehab_control.core.trajectories import Sample, min_jerk_profile
from rehab_control.errors import SongError

__all__ = [
    'FINGER_RANGE',
    'Lane',
    'Note',
    'NoteTrajectory',
    'Song',
    'choose_blocked',
    'default_song_path',
    'load_song',
    'parse_song',
]

FINGER_RANGE = (0.0, 0.114)
"""FINGER flexion coordinate range (m), SPEC section 1.3."""


class Lane(enum.IntEnum):
    """Which finger(s) a note is for; values equal rehab_interfaces Note.LANE_*."""

    INDEX = 0
    MIDDLE = 1
    BOTH = 2

    def fingers(self) -> tuple[int, ...]:
        """Joint indices (0 = index, 1 = middle) the lane moves."""
        return (0, 1) if self is Lane.BOTH else (int(self),)


@dataclass(frozen=True)
class Note:
    """One note: reach ``target`` (m) at ``time`` (s) with the lane's finger(s), then hold."""

    index: int
    time: float
    lane: Lane
    target: float
    hold: float
    blocked: bool = False

    @property
    def end(self) -> float:
        """End of the hold (s)."""
        return self.time + self.hold


@dataclass(frozen=True)
class Song:
    """A parsed song: notes in time order plus metadata."""

    title: str
    tempo: float
    duration: float
    notes: tuple[Note, ...]
    finger_range: tuple[float, float] = FINGER_RANGE

    def window(self, t: float, lookahead: float, behind: float = 0.0) -> list[Note]:
        """Notes with ``t - behind <= time <= t + lookahead`` (the notes on screen)."""
        times = [n.time for n in self.notes]
        lo = bisect.bisect_left(times, t - behind)
        hi = bisect.bisect_right(times, t + lookahead)
        return list(self.notes[lo:hi])

    def with_blocked(self, indices: Iterable[int]) -> Song:
        """Copy of the song with the given note indices marked blocked."""
        chosen = set(indices)
        notes = tuple(replace(n, blocked=n.index in chosen) for n in self.notes)
        return replace(self, notes=notes)


_LANES = {'index': Lane.INDEX, 'middle': Lane.MIDDLE, 'both': Lane.BOTH}


def _num(source: str, where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SongError(f'{source}: {where}: {key!r} must be a number, got {value!r}')
    v = float(value)
    if not math.isfinite(v):
        raise SongError(f'{source}: {where}: {key!r} must be finite, got {value!r}')
    return v


def parse_song(data: Any, source: str = '<song>') -> Song:
    """Validate a song mapping (as loaded from YAML) and build a :class:`Song`.

    Raises SongError naming ``source`` and the note index for any problem.
    """
    if not isinstance(data, dict):
        raise SongError(f'{source}: the song must be a mapping with a "notes" list')
    unknown = set(data) - {'title', 'tempo', 'duration', 'finger_range', 'notes'}
    if unknown:
        raise SongError(f'{source}: unknown song keys {sorted(unknown)}')
    tempo = _num(source, 'song', 'tempo', data.get('tempo', 60.0))
    if tempo <= 0.0:
        raise SongError(f'{source}: song: tempo must be > 0 beats/min, got {tempo}')
    rng_raw = data.get('finger_range', list(FINGER_RANGE))
    if not isinstance(rng_raw, list | tuple) or len(rng_raw) != 2:
        raise SongError(f'{source}: finger_range must be [low, high] in m')
    f_lo = _num(source, 'song', 'finger_range', rng_raw[0])
    f_hi = _num(source, 'song', 'finger_range', rng_raw[1])
    raw_notes = data.get('notes')
    if not isinstance(raw_notes, list) or not raw_notes:
        raise SongError(f'{source}: "notes" must be a non-empty list')
    notes: list[Note] = []
    last_end = [-math.inf, -math.inf]
    for i, raw in enumerate(raw_notes):
        where = f'note {i}'
        if not isinstance(raw, dict):
            raise SongError(f'{source}: {where}: expected a mapping, got {raw!r}')
        bad = set(raw) - {'time', 'beat', 'lane', 'target', 'hold'}
        if bad:
            raise SongError(f'{source}: {where}: unknown keys {sorted(bad)}')
        if ('time' in raw) == ('beat' in raw):
            raise SongError(f'{source}: {where}: give exactly one of "time" (s) or "beat"')
        if 'time' in raw:
            time = _num(source, where, 'time', raw['time'])
        else:
            time = _num(source, where, 'beat', raw['beat']) * 60.0 / tempo
        if time < 0.0:
            raise SongError(f'{source}: {where}: time must be >= 0 s, got {time}')
        lane_raw = raw.get('lane')
        if isinstance(lane_raw, str) and lane_raw.lower() in _LANES:
            lane = _LANES[lane_raw.lower()]
        elif type(lane_raw) is int and lane_raw in (0, 1, 2):
            lane = Lane(lane_raw)
        else:
            raise SongError(
                f'{source}: {where}: lane must be index, middle or both (0, 1, 2), '
                f'got {lane_raw!r}'
            )
        if 'target' not in raw:
            raise SongError(f'{source}: {where}: missing "target" (m)')
        target = _num(source, where, 'target', raw['target'])
        if not f_lo <= target <= f_hi:
            raise SongError(
                f'{source}: {where}: target {target} m is outside the finger range '
                f'[{f_lo}, {f_hi}] m'
            )
        hold = _num(source, where, 'hold', raw.get('hold', 0.0))
        if hold < 0.0:
            raise SongError(f'{source}: {where}: hold must be >= 0 s, got {hold}')
        if notes and time < notes[-1].time:
            raise SongError(
                f'{source}: {where}: notes must be in time order ({time} s < '
                f'{notes[-1].time} s of note {i - 1})'
            )
        for finger in lane.fingers():
            if time <= last_end[finger]:
                raise SongError(
                    f'{source}: {where}: starts at {time} s before the same finger finished '
                    f'its previous note ({last_end[finger]} s); it must return to neutral'
                )
        for finger in lane.fingers():
            last_end[finger] = time + hold
        notes.append(Note(index=i, time=time, lane=lane, target=target, hold=hold))
    duration = data.get('duration')
    end = max(n.end for n in notes)
    if duration is None:
        dur = end + 2.0
    else:
        dur = _num(source, 'song', 'duration', duration)
        if dur < end:
            raise SongError(f'{source}: duration {dur} s ends before the last note ({end} s)')
    title = str(data.get('title', Path(source).stem))
    return Song(title=title, tempo=tempo, duration=dur, notes=tuple(notes),
                finger_range=(f_lo, f_hi))


def load_song(path: str | Path) -> Song:
    """Read and validate a YAML song file; errors name the file and the note index."""
    import yaml  # local import: only song loading needs PyYAML

    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except OSError as exc:
        raise SongError(f'{p}: cannot read song file ({exc.strerror})') from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SongError(f'{p}: not valid YAML: {exc}') from exc
    return parse_song(data, str(p))


def default_song_path() -> Path:
    """Path of the shipped 104-note, 160 s song (config/songs/default.yaml)."""
    return Path(__file__).resolve().parent.parent / 'config' / 'songs' / 'default.yaml'


def choose_blocked(
    n_notes: int, rng: np.random.Generator, fraction: float = 0.15, skip_first: int = 0
) -> list[int]:
    """Pick ``round(fraction * n)`` distinct note indices at random to block (seed 003).

    "On a randomly selected subset consisting of roughly 15 % of the notes ... the robot
    was used to block the subject's movements". The seeded Generator makes the choice
    reproducible; ``skip_first`` keeps the first notes unblocked (warm-up).
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f'fraction must be in [0, 1], got {fraction}')
    pool = np.arange(skip_first, n_notes)
    k = min(len(pool), round(fraction * n_notes))
    return sorted(int(i) for i in rng.choice(pool, size=k, replace=False))


class NoteTrajectory:
    """Desired flexion of the two fingers (index, middle) for a song, shape (2,).

    For every note each of its fingers rises from where it is to the target by a
    minimum-jerk move that ends exactly at the note time, holds the target for ``hold``
    seconds and returns to ``neutral`` by a minimum-jerk move. Rise and return last
    ``rise_time`` / ``return_time`` (s), shortened to half the gap when notes are closer.
    Blocked notes keep the finger at neutral when ``hold_blocked`` is true: the robot holds
    the finger while the person pushes (seed 003 effort measurement).
    """

    def __init__(
        self,
        song: Song,
        neutral: float | Sequence[float] = 0.0,
        rise_time: float = 0.5,
        return_time: float = 0.5,
        hold_blocked: bool = True,
    ) -> None:
        if rise_time <= 0.0 or return_time <= 0.0:
            raise ValueError('rise_time and return_time must be > 0 s')
        self.song = song
        self.n = 2
        self.duration = song.duration
        self.neutral = np.broadcast_to(np.asarray(neutral, dtype=float), (2,)).copy()
        # Per finger: sorted segment start times and (t0, t1, x0, x1) min-jerk segments.
        self._segments: list[list[tuple[float, float, float, float]]] = [[], []]
        for finger in (0, 1):
            mine = [n for n in song.notes if finger in n.lane.fingers()]
            if hold_blocked:
                mine = [n for n in mine if not n.blocked]
            rest = float(self.neutral[finger])
            prev_end = -math.inf
            segs = self._segments[finger]
            for k, note in enumerate(mine):
                # Halving both gaps guarantees each return completes before the next rise,
                # so every rise starts from neutral at rest.
                rise = min(rise_time, 0.5 * (note.time - prev_end))
                segs.append((note.time - rise, note.time, rest, note.target))
                nxt = mine[k + 1].time if k + 1 < len(mine) else math.inf
                ret = min(return_time, 0.5 * (nxt - note.end))
                segs.append((note.end, note.end + ret, note.target, rest))
                prev_end = note.end + ret
        self._starts = [[s[0] for s in segs] for segs in self._segments]

    def sample(self, t: float) -> Sample:
        pos = self.neutral.copy()
        vel = np.zeros(2)
        acc = np.zeros(2)
        for finger in (0, 1):
            segs = self._segments[finger]
            i = bisect.bisect_right(self._starts[finger], t) - 1
            if i < 0:
                continue
            t0, t1, x0, x1 = segs[i]
            if t >= t1:
                # Between segments: at rest at the end of the last one (target while held).
                pos[finger] = x1
                continue
            dur = t1 - t0
            s, ds, dds = min_jerk_profile((t - t0) / dur)
            pos[finger] = x0 + (x1 - x0) * s
            vel[finger] = (x1 - x0) * ds / dur
            acc[finger] = (x1 - x0) * dds / dur**2
        return pos, vel, acc

    def desired_at(self, t: float) -> FloatArray:
        """Desired positions only (m), shape (2,)."""
        return self.sample(t)[0]
