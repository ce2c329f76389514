"""Issue 16's metric defects, each against an analytic answer (these fail on the old code):
the work index of a force channel uses its own joint's motion, P is bounded and does not
depend on the direction a joint moves, the effort of a blocked note is relative to the
subject's own isometric maximum, and the edge cases (one cycle, NaN, zero forces, torque
channels) say what they are."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from rehab_interfaces.msg import Note, NoteArray
from rehab_metrics.cli.analyze import analyze_bag
from rehab_metrics.core.bag import BagWriter
from rehab_metrics.core.cycles import Cycle, cycle_statistics
from rehab_metrics.core.metrics import (
    TrackingAccumulator,
    box_stats,
    individuation_ratio,
    individuation_summary,
    motor_function_index,
    success_rate,
)
from rehab_metrics.core.notes_judge import JudgeConfig
from rehab_metrics.core.session import AnalyzerConfig, SessionAnalyzer
from rehab_metrics.errors import MetricInputError
from tests.metrics.test_session import _stamp, state, target

RATE = 100.0
ROBY = ('shoulder_abduction', 'shoulder_flexion', 'shoulder_rotation', 'elbow', 'forearm',
        'wrist')


# --- a. work index: each channel with its own joint ----------------------------------------

def test_rehabroby_work_index_uses_the_elbow_and_shoulder_flexion_angles() -> None:
    """The shoulder abducts 0 -> 0.5 rad, shoulder flexion goes 0 -> 0.3 rad and the elbow
    flexes 0 -> -1 rad (RehabRoby's elbow flexion is negative) under constant press forces
    of 4 N (elbow cuff) and 2 N (upper arm): W = 4 x (-1) and 2 x 0.3 N*rad."""
    an = SessionAnalyzer()
    n = 101
    for k in range(n):
        t, u = k / RATE, k / (n - 1)
        q = [0.5 * u, 0.3 * u, 0.0, -1.0 * u, 0.0, 0.0]
        an.feed('target', t, target(t, q, names=ROBY))
        an.feed('robot_state', t, state(t, q, robot='rehabroby', names=ROBY,
                                        sensors={'elbow_force': 4.0, 'shoulder_force': 2.0}))
    s = an.summary()
    m, units = s['trials'][0]['metrics'], s['trials'][0]['units']
    assert m['work_index.elbow_force'] == pytest.approx(-4.0, abs=1e-12)
    assert m['work_index.shoulder_force'] == pytest.approx(0.6, abs=1e-12)
    assert units['work_index.elbow_force'] == 'N*rad'
    assert s['force_channel_coordinates'] == {'elbow_force': 'elbow',
                                              'shoulder_force': 'shoulder_flexion'}


def test_lowerlimb_torque_channels_use_their_joints_and_are_in_newton_metres() -> None:
    """The hip moves 0 -> 0.2 rad, the knee 0 -> 1.0 rad, the ankle stays; joint torque
    sensors read 10, 5 and 3 N*m: W = 2 J, 5 J and 0 J (torque x own angle), and S is in
    N*m on torque channels."""
    names = ('hip', 'knee', 'ankle')
    an = SessionAnalyzer()
    for k in range(51):
        t, u = k / RATE, k / 50
        q = [0.2 * u, 1.0 * u, 0.0]
        an.feed('target', t, target(t, q, names=names))
        an.feed('robot_state', t, state(t, q, robot='lowerlimb', names=names,
                                        sensors={'hip_torque': 10.0, 'knee_torque': 5.0,
                                                 'ankle_torque': 3.0}))
    tr = an.summary()['trials'][0]
    m, units = tr['metrics'], tr['units']
    assert m['work_index.hip_torque'] == pytest.approx(2.0, abs=1e-12)
    assert m['work_index.knee_torque'] == pytest.approx(5.0, abs=1e-12)
    assert m['work_index.ankle_torque'] == 0.0
    assert units['work_index.knee_torque'] == 'J'
    assert units['strength_index.knee_torque'] == 'N*m'
    assert m['strength_index.knee_torque'] == 5.0


def test_task_space_force_channels_use_the_hand_coordinates() -> None:
    """Planar arm: the hand moves 0.1 m in x and 0.05 m in y under 2 N and -1 N: W = 0.2 J
    and -0.05 J, whatever the joints do."""
    an = SessionAnalyzer()
    for k in range(21):
        t, u = k / RATE, k / 20
        an.feed('target', t, target(t, [0.3, 0.6], names=('shoulder', 'elbow')))
        an.feed('robot_state', t, state(t, [0.3 + u, 0.6 - u], robot='planar_arm',
                                        names=('shoulder', 'elbow'),
                                        task={'x': 0.1 * u, 'y': 0.05 * u},
                                        sensors={'hand_fx': 2.0, 'hand_fy': -1.0}))
    tr = an.summary()['trials'][0]
    assert tr['metrics']['work_index.hand_fx'] == pytest.approx(0.2, abs=1e-12)
    assert tr['metrics']['work_index.hand_fy'] == pytest.approx(-0.05, abs=1e-12)
    assert tr['units']['work_index.hand_fx'] == 'J'


# --- b. P ----------------------------------------------------------------------------------

def _ramp(n: int = 200) -> np.ndarray:
    return np.linspace(0.0, 1.5, n)


def test_p_does_not_depend_on_the_direction_of_motion() -> None:
    """A joint flexing negatively gets the P of its mirror image, not 2 - P."""
    ref = _ramp()
    lag = ref - 0.05
    p_pos = motor_function_index(ref, lag)
    assert p_pos == pytest.approx(1.0 - 0.05 * ref.size / ref.sum())
    assert motor_function_index(-ref, -lag) == pytest.approx(p_pos, abs=1e-15)
    acc = TrackingAccumulator(1)
    for d, a in zip(-ref, -lag, strict=True):
        acc.update(np.array([d]), np.array([a]), np.zeros(1))
    assert acc.motor_function_index()[0] == pytest.approx(p_pos, abs=1e-15)


def test_p_of_a_reference_crossing_zero_is_bounded_and_analytic() -> None:
    """theta_d = sin over whole periods sums to ~0; a 1 mrad offset gives
    P = 1 - N * 0.001 / sum |sin| = 1 - 0.001 * pi / 2 (mean |sin| = 2 / pi)."""
    n = 4000
    ref = np.sin(2 * np.pi * np.arange(n) / 1000.0)
    p = motor_function_index(ref, ref + 0.001)
    assert p == pytest.approx(1.0 - 0.001 * n / np.abs(ref).sum(), abs=1e-12)
    assert p == pytest.approx(1.0 - 0.001 * math.pi / 2, abs=1e-6)


def test_p_is_clipped_to_the_unit_interval() -> None:
    ref = _ramp()
    assert motor_function_index(ref, 3.0 * ref) == 0.0        # raw formula: -1
    assert motor_function_index(ref, ref) == 1.0
    assert math.isnan(motor_function_index(np.zeros(5), np.ones(5)))


def test_p_of_the_negative_rehabroby_elbow_in_the_analyzer() -> None:
    an = SessionAnalyzer()
    ref = -_ramp(101)
    for k, r in enumerate(ref):
        t = k / RATE
        q = [0.0, 0.0, 0.0, r, 0.0, 0.0]
        a = [0.0, 0.0, 0.0, r + 0.02, 0.0, 0.0]
        an.feed('target', t, target(t, q, names=ROBY))
        an.feed('robot_state', t, state(t, a, robot='rehabroby', names=ROBY))
    m = an.summary()['session']['metrics']
    expected = 1.0 - 0.02 * ref.size / np.abs(ref).sum()
    assert m['motor_function_index.elbow'] == pytest.approx(expected, abs=1e-12)
    assert m['motor_function_index.elbow'] < 1.0
    assert m['motor_function_index.wrist'] is None               # reference all zero


# --- c. effort relative to the subject's isometric maximum ---------------------------------

def _finger_game_events(measure: float | None = None, push: float = 12.0) -> list:
    """Optionally an isometric measurement trial (the subject pushes up to ``measure`` N
    with both fingers), then a game trial with one blocked note on the index pushed at
    ``push`` N."""
    names = ('index', 'middle')
    ev: list = []
    t0 = 0.0
    if measure is not None:
        for k in range(101):
            t = k / RATE
            tg = target(t, [0.0, 0.0], names=names, trial=0)
            tg.kind = 'isometric'
            f = measure * math.sin(math.pi * k / 100)
            ev += [('target', t, tg),
                   ('robot_state', t, state(t, [0.0, 0.0], [f, f], robot='finger',
                                            names=names))]
        t0 = 1.5
    notes = NoteArray()
    notes.notes.append(Note(id=7, time=t0 + 1.0, lane=0, target=0.06, hold=0.0, blocked=True))
    for k in range(200):
        t = t0 + k / RATE
        ev.append(('target', t, target(t, [0.0, 0.0], names=names, trial=1)))
        if k == 1:
            _stamp(notes, t)
            ev.append(('notes', t, notes))
        f = push if abs(t - (t0 + 1.0)) < 0.1 else 0.0
        ev.append(('robot_state', t, state(t, [0.0, 0.0], [f, 0.0], robot='finger',
                                           names=names)))
    return ev


def _finger_game(an: SessionAnalyzer, measure: float | None = None) -> list:
    return an.feed_all(_finger_game_events(measure)) + an.finish()


def _note(records) -> object:
    return next(r.note for r in records if r.note is not None)


def test_blocked_note_effort_without_an_isometric_maximum_is_undefined() -> None:
    """No fixed 30 N: without the subject's isometric maximum the effort is NaN."""
    an = SessionAnalyzer()
    note = _note(_finger_game(an))
    assert math.isnan(note.effort)
    assert an.summary()['isometric_max']['source'] == 'none'


def test_blocked_note_effort_uses_the_configured_isometric_maximum() -> None:
    an = SessionAnalyzer(judge_config=JudgeConfig(isometric_max=(16.5, 20.0)))
    note = _note(_finger_game(an))
    assert note.effort == pytest.approx(12.0 / 16.5)
    iso = an.summary()['isometric_max']
    assert iso == {'value': [16.5, 20.0], 'source': 'parameter'}


def test_blocked_note_effort_uses_the_measurement_phase_in_the_bag() -> None:
    """A trial whose targets are of kind 'isometric' measures each finger's maximum push
    (15 N here); the notes after it are normalised by it."""
    an = SessionAnalyzer()
    note = _note(_finger_game(an, measure=15.0))
    assert note.effort == pytest.approx(12.0 / 15.0)
    iso = an.summary()['isometric_max']
    assert iso['source'] == 'measured' and iso['value'] == pytest.approx([15.0, 15.0])


def test_rehab_analyze_takes_the_isometric_maximum_from_the_session_metadata(
        tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    types = {'robot_state': 'RobotState', 'target': 'Target', 'notes': 'NoteArray'}
    meta = {'subject_id': 'S1', 'parameters': json.dumps({'isometric_max': [16.5, 18.0]})}
    with BagWriter(bag, metadata=meta, fsync=False) as w:
        for topic, name in types.items():
            w.add_topic('/' + topic, f'rehab_interfaces/msg/{name}')
        for topic, t, msg in _finger_game_events():
            w.write('/' + topic, int(t * 1e9) + 1000, serialize_message(msg))
    summary = analyze_bag(bag, progress=False, notices=io.StringIO())
    assert summary['notes'][0]['effort'] == pytest.approx(12.0 / 16.5)
    assert summary['isometric_max'] == {'value': [16.5, 18.0], 'source': 'metadata'}
    given = analyze_bag(bag, judge=JudgeConfig(isometric_max=(24.0,)), progress=False,
                        notices=io.StringIO())
    assert given['notes'][0]['effort'] == pytest.approx(0.5)   # a parameter wins
    from rehab_metrics.cli import analyze
    assert analyze.main([str(bag), '--quiet', '--isometric-max', '20,30',
                         '--out', str(tmp_path / 'out')]) == 0
    data = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert data['notes'][0]['effort'] == pytest.approx(0.6)
    assert data['session']['metrics']['isometric_max.middle'] == 30.0


# --- d. edge cases -------------------------------------------------------------------------

def _cycle(offset: float) -> Cycle:
    t = np.linspace(0.0, 1.0, 50)
    ref = np.sin(2 * np.pi * t)
    return Cycle(t, ref - offset, ref, np.ones_like(t))


def test_the_sd_of_one_cycle_is_undefined() -> None:
    st = cycle_statistics([_cycle(0.1)])
    assert st.mean_cycle_rms == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(st.sd_cycle_rms)
    assert np.all(np.isnan(st.sd_angle)) and np.all(np.isnan(st.sd_torque))
    # three cycles off the mean by 0.2, 0.1, 0.3: mean 0.2, population SD sqrt(0.02 / 3)
    three = cycle_statistics([_cycle(0.1), _cycle(0.2), _cycle(0.6)])
    assert three.mean_cycle_rms == pytest.approx(0.2)
    assert three.sd_cycle_rms == pytest.approx(math.sqrt(0.02 / 3))
    assert math.isnan(box_stats([3.0]).sd)


def test_box_of_values_equal_but_for_rounding() -> None:
    """Two trials whose metric differs by 2 ulps (0.1 +- 1 ulp): the quartiles round onto
    0.1, yet both values are data of the box, not outliers (the old code raised)."""
    b = box_stats([0.10000000000000002, 0.09999999999999999])
    assert b.outliers == () and b.whisker_low == 0.09999999999999999
    assert b.whisker_high == 0.10000000000000002
    assert box_stats([1.0, 1.0, 1.0, 5.0]).outliers == (5.0,)


def test_cycle_statistics_refuse_nan() -> None:
    bad = _cycle(0.1)
    bad.angle[10] = math.nan
    with pytest.raises(MetricInputError, match='cycle 1'):
        cycle_statistics([_cycle(0.1), bad])


def test_individuation_with_no_force_at_all_is_undefined() -> None:
    assert math.isnan(individuation_ratio(0.0, 0.0, min_force=0.0))
    assert math.isnan(individuation_ratio(0.1, 0.0, min_force=0.0))
    assert individuation_ratio(0.1, 0.4, min_force=0.0) == pytest.approx(0.25)
    value, kept = individuation_summary([(0.0, 0.0), (0.0, 0.0)], min_force=0.0)
    assert math.isnan(value) and kept == 0


def test_a_nan_note_is_not_a_hit() -> None:
    assert success_rate([True, math.nan, False]) == 0.5
    assert math.isnan(success_rate([math.nan]))


def test_strength_index_unit_follows_the_channel() -> None:
    an = SessionAnalyzer(AnalyzerConfig())
    for k in range(10):
        t = k / RATE
        an.feed('target', t, target(t, [0.0]))
        an.feed('robot_state', t, state(t, [0.0], sensors={'load_cell': 2.0,
                                                           'elbow_torque': 0.5}))
    units = an.summary()['trials'][0]['units']
    assert units['strength_index.load_cell'] == 'N'
    assert units['strength_index.elbow_torque'] == 'N*m'


def test_every_robot_sensor_channel_has_its_coordinate() -> None:
    """SENSOR_CHANNELS covers every sensor of every robot spec, each along one of that
    robot's joints or task coordinates, moments on the *_torque / *_tz channels."""
    from rehab_metrics.core.channels import SENSOR_CHANNELS, resolve_channels
    from rehab_sim.core.robots import get_robot, robot_names

    for name in robot_names():
        spec = get_robot(name)
        assert set(SENSOR_CHANNELS[name]) == set(spec.sensor_names), name
        for ch in resolve_channels(name, spec.sensor_names, spec.joint_names, spec.task_names):
            assert ch.coordinate in (*spec.joint_names, *spec.task_names), (name, ch)
            assert ch.moment == ch.name.endswith(('_torque', '_tz')), (name, ch)
