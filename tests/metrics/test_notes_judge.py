"""Note judging of the finger game: hit, miss, return to neutral, blocked-note effort."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.notes import Lane
from rehab_metrics.core.notes_judge import JudgeConfig, NoteJudge, NoteSpec, note_summary

DT = 0.01

# Key points (time s, position m) of each finger; linear in between.
INDEX = [(0.0, 0.0), (0.7, 0.0), (1.0, 0.06), (1.5, 0.0),     # note 0: hit
         (1.7, 0.0), (2.0, 0.045), (2.4, 0.0),                # note 1: short by 15 mm
         (2.7, 0.0), (3.0, 0.06), (3.6, 0.07), (4.0, 0.07),   # note 2 hit; note 3 without
         (4.4, 0.0), (9.0, 0.0)]                              # returning to neutral
MIDDLE = [(0.0, 0.0), (5.0, 0.0), (5.4, 0.06), (5.8, 0.0), (9.0, 0.0)]  # note 4: too late

NOTES = [
    NoteSpec(0, 1.0, Lane.INDEX, 0.06, 0.0, False),
    NoteSpec(1, 2.0, Lane.INDEX, 0.06, 0.0, False),
    NoteSpec(2, 3.0, Lane.INDEX, 0.06, 0.0, False),
    NoteSpec(3, 3.6, Lane.INDEX, 0.07, 0.0, False),
    NoteSpec(4, 5.0, Lane.MIDDLE, 0.06, 0.0, False),
    NoteSpec(5, 7.0, Lane.INDEX, 0.06, 0.5, True),
]


def _interp(keys: list[tuple[float, float]], t: float) -> float:
    ts, xs = zip(*keys, strict=True)
    return float(np.interp(t, ts, xs))


def _force(t: float) -> np.ndarray:
    # Blocked note 5 (index, 7.0 .. 7.5 s): index pushes up to 15 N, middle up to 3 N.
    if 6.9 <= t <= 7.6:
        bump = math.sin(math.pi * (t - 6.9) / 0.7)
        return np.array([15.0 * bump, 3.0 * bump])
    return np.zeros(2)


def _run(judge: NoteJudge) -> list:
    out = []
    for k in range(int(9.0 / DT) + 1):
        t = k * DT
        pos = np.array([_interp(INDEX, t), _interp(MIDDLE, t)])
        out += judge.update(t, pos, _force(t))
    return out


def test_hit_miss_and_return_to_neutral() -> None:
    judge = NoteJudge(JudgeConfig(isometric_max=(30.0, 30.0)))
    for n in NOTES:
        judge.add(n)
    outcomes = {o.id: o for o in _run(judge)}
    assert sorted(outcomes) == [0, 1, 2, 3, 4, 5]
    assert outcomes[0].hit
    assert outcomes[0].timing_error == pytest.approx(0.0, abs=DT / 2)
    assert outcomes[0].position_error == pytest.approx(0.0, abs=1e-9)
    # note 1: closest approach 0.045 m at the note time -> 15 mm short, a miss
    assert not outcomes[1].hit
    assert outcomes[1].position_error == pytest.approx(-0.015, abs=1e-9)
    assert outcomes[2].hit
    # note 3: the finger is at 0.07 m inside the window, but it has not returned to
    # neutral since note 2, so the note is not credited
    assert not outcomes[3].hit
    assert abs(outcomes[3].position_error) < 1e-9
    # note 4: reached 0.4 s late, outside the +-0.25 s window
    assert not outcomes[4].hit
    # note 5 (blocked): never a hit, effort 15 / 30 (the subject's isometric maximum),
    # individuation (3/30) / (15/30)
    b = outcomes[5]
    assert b.blocked and not b.hit
    assert b.effort == pytest.approx(0.5, rel=1e-3)
    assert b.individuation == pytest.approx(0.2, rel=1e-3)
    assert b.peak_force[0] == pytest.approx(15.0, rel=1e-3)
    # success over the played notes: hit, miss, hit, miss, miss; the blocked one keeps it
    rates = [outcomes[i].success_rate for i in range(6)]
    assert rates == pytest.approx([1.0, 0.5, 2 / 3, 0.5, 0.4, 0.4])
    assert [outcomes[i].count for i in range(6)] == [1, 2, 3, 4, 5, 6]
    assert math.isnan(outcomes[0].effort) and math.isnan(outcomes[0].individuation)


def test_without_the_neutral_rule_note_3_would_hit() -> None:
    # A neutral band covering the whole range re-arms the finger on every sample: the same
    # movement then hits note 3, proving the return-to-neutral rule decides it above.
    judge = NoteJudge(JudgeConfig(neutral_band=1.0))
    for n in NOTES:
        judge.add(n)
    outcomes = {o.id: o for o in _run(judge)}
    assert outcomes[3].hit


def test_summary_and_finish() -> None:
    judge = NoteJudge(JudgeConfig(isometric_max=(30.0, 30.0)))
    for n in NOTES:
        judge.add(n)
    _run(judge)
    s = note_summary(judge.outcomes, judge.config)
    assert s['notes_hit'] == 2 and s['notes_missed'] == 3 and s['notes_blocked'] == 1
    assert s['success_rate'] == pytest.approx(0.4)
    assert s['effort_mean'] == pytest.approx(0.5, rel=1e-3)
    assert s['individuation.index'] == pytest.approx(0.2, rel=1e-3)
    assert s['individuation_notes.index'] == 1
    assert math.isnan(s['individuation.middle'])
    # A note whose window opened before the data ended is judged by finish(); one that
    # never started is dropped.
    j2 = NoteJudge()
    j2.add(NoteSpec(10, 1.0, Lane.BOTH, 0.05, 0.0, False))
    j2.add(NoteSpec(11, 5.0, Lane.BOTH, 0.05, 0.0, False))
    j2.update(0.9, np.array([0.05, 0.05]), np.zeros(2))
    done = j2.finish()
    assert [o.id for o in done] == [10]
    assert done[0].hit


def test_both_lane_needs_both_fingers() -> None:
    judge = NoteJudge()
    judge.add(NoteSpec(0, 1.0, Lane.BOTH, 0.05, 0.0, False))
    out = []
    for k in range(200):
        t = k * DT
        out += judge.update(t, np.array([0.05 if t >= 0.9 else 0.0, 0.0]), np.zeros(2))
    assert len(out) == 1 and not out[0].hit
    # the middle finger never came closer than 0.05 m: that is the reported error
    assert out[0].position_error == pytest.approx(-0.05)
