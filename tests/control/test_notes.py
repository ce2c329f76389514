"""Note stream of the FINGER game: song format, look-ahead, finger trajectory, blocking."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rehab_control.core.notes import (
    Lane,
    NoteTrajectory,
    choose_blocked,
    default_song_path,
    load_song,
    parse_song,
)
from rehab_control.errors import SongError


def test_default_song_has_104_notes_over_160_s_within_finger_range() -> None:
    song = load_song(default_song_path())
    assert len(song.notes) == 104
    assert song.duration == pytest.approx(160.0)
    assert song.notes[-1].end <= 160.0
    assert all(0.0 <= n.target <= 0.114 for n in song.notes)
    assert {n.lane for n in song.notes} == {Lane.INDEX, Lane.MIDDLE, Lane.BOTH}


def test_note_trajectory_hits_every_target_at_its_time_and_returns_to_neutral() -> None:
    song = load_song(default_song_path())
    traj = NoteTrajectory(song)
    assert traj.n == 2
    for k, note in enumerate(song.notes):
        pos, vel, _ = traj.sample(note.time)
        for finger in note.lane.fingers():
            assert pos[finger] == pytest.approx(note.target, abs=1e-12)
            assert vel[finger] == pytest.approx(0.0, abs=1e-12)
        # held until the end of the hold, then back to neutral before the finger's next note
        mid_hold = traj.sample(note.time + 0.5 * note.hold)[0]
        for finger in note.lane.fingers():
            assert mid_hold[finger] == pytest.approx(note.target, abs=1e-12)
            later = [m for m in song.notes[k + 1:] if finger in m.lane.fingers()]
            if later:
                gap_mid = 0.5 * (note.end + later[0].time)
                assert traj.sample(gap_mid)[0][finger] == pytest.approx(0.0, abs=1e-12)
    assert np.all(traj.sample(-1.0)[0] == 0.0) and np.all(traj.sample(200.0)[0] == 0.0)


def test_blocked_selection_is_seeded_and_blocked_notes_hold_neutral() -> None:
    song = load_song(default_song_path())
    blocked = choose_blocked(len(song.notes), np.random.default_rng(9))
    assert blocked == choose_blocked(len(song.notes), np.random.default_rng(9))
    assert len(blocked) == round(0.15 * 104) and len(set(blocked)) == len(blocked)
    marked = song.with_blocked(blocked)
    traj = NoteTrajectory(marked)
    for i in blocked:
        note = marked.notes[i]
        assert note.blocked
        for finger in note.lane.fingers():
            assert traj.sample(note.time)[0][finger] == 0.0


def test_lookahead_window() -> None:
    song = load_song(default_song_path())
    t = song.notes[10].time - 0.1
    window = song.window(t, 3.0)
    assert window and all(t <= n.time <= t + 3.0 for n in window)
    assert window[0].index == 10
    assert len(song.window(t, 3.0)) == sum(t <= n.time <= t + 3.0 for n in song.notes)


@pytest.mark.parametrize(('note', 'message'), [
    ({'time': 1.0, 'lane': 'thumb', 'target': 0.05}, 'note 1: lane'),
    ({'time': 1.0, 'lane': 'index', 'target': 0.5}, 'note 1: target'),
    ({'time': 1.0, 'lane': 'index', 'target': 0.05, 'hold': -1}, 'note 1: hold'),
    ({'time': 0.1, 'lane': 'index', 'target': 0.05}, 'note 1: notes must be in time order'),
    ({'time': 0.6, 'lane': 'both', 'target': 0.05}, 'note 1: starts at'),
    ({'lane': 'index', 'target': 0.05}, 'note 1: give exactly one'),
])
def test_bad_songs_name_file_and_note(tmp_path: Path, note: dict, message: str) -> None:
    import yaml

    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump({'tempo': 90, 'notes': [
        {'time': 0.5, 'lane': 'index', 'target': 0.05, 'hold': 0.2}, note]}))
    with pytest.raises(SongError) as info:
        load_song(path)
    assert str(path) in str(info.value) and message in str(info.value)


def test_beats_convert_with_tempo() -> None:
    song = parse_song({'tempo': 120, 'notes': [{'beat': 4, 'lane': 2, 'target': 0.03}]})
    assert song.notes[0].time == pytest.approx(2.0) and song.notes[0].lane is Lane.BOTH
    with pytest.raises(SongError, match='cannot read'):
        load_song('/nonexistent/song.yaml')
