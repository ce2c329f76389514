"""SessionAnalyzer on synthetic event streams built from rehab_interfaces messages."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from rehab_interfaces.msg import (
    ControllerStatus,
    Note,
    NoteArray,
    RobotState,
    SessionState,
    Target,
)
from rehab_metrics.core.notes_judge import JudgeConfig
from rehab_metrics.core.session import AnalyzerConfig, Scope, SessionAnalyzer

RATE = 100.0
PERIOD = 2.0


def _stamp(msg, t: float) -> None:
    msg.header.stamp.sec = int(math.floor(t))
    msg.header.stamp.nanosec = int(round((t - math.floor(t)) * 1e9))


def state(t: float, pos, inter=None, robot='elbow', names=('elbow',), sensors=None,
          effort=None, velocity=None, task=None):
    m = RobotState()
    _stamp(m, t)
    m.robot = robot
    m.name = list(names)
    m.position = [float(p) for p in pos]
    m.velocity = [float(v) for v in (velocity if velocity is not None else [0.0] * len(names))]
    m.effort = [float(e) for e in (effort if effort is not None else [0.5] * len(names))]
    if task:
        m.task_name = list(task)
        m.task_position = [float(v) for v in task.values()]
    m.interaction = [float(x) for x in (inter if inter is not None else [0.0] * len(names))]
    if sensors:
        m.sensor_name = list(sensors)
        m.sensor_value = [float(v) for v in sensors.values()]
    return m


def target(t: float, pos, segment=0, trial=0, active=True, names=('elbow',), space=0):
    m = Target()
    _stamp(m, t)
    m.space = space
    m.name = list(names)
    m.position = [float(p) for p in pos]
    m.velocity = [0.0] * len(names)
    m.acceleration = [0.0] * len(names)
    m.active = active
    m.segment = segment
    m.trial = trial
    return m


def sup(t: float, st: int):
    m = SessionState()
    _stamp(m, t)
    m.state = st
    m.subject_id = 'S4'
    return m


def elbow_events(trial: int = 0, t0: float = 0.0, cycles: int = 3, offset: float = 0.1):
    """Cycles of theta_d = 1 - cos(2 pi t / T); the patient lags by ``offset`` rad; the
    motor applies 0.5 + 0.2 sin(2 pi t / T) N*m at the velocity of theta_d."""
    ev = []
    n = int(cycles * PERIOD * RATE)
    for k in range(n):
        t = t0 + k / RATE
        u = (k / RATE) / PERIOD
        ref = 1.0 - math.cos(2 * math.pi * u)
        seg = int(math.floor(u + 1e-9))
        ev.append(('target', t, target(t, [ref], segment=seg, trial=trial)))
        st = ControllerStatus()
        _stamp(st, t)
        st.name = ['elbow']
        st.assistance_effort = [0.3 * math.sin(2 * math.pi * u)]
        ev.append(('controller/status', t, st))
        vel = 2 * math.pi / PERIOD * math.sin(2 * math.pi * u)
        eff = 0.5 + 0.2 * math.sin(2 * math.pi * u)
        ev.append(('robot_state', t, state(t, [ref - offset], [1.0], sensors={'f_e': 2.0},
                                           effort=[eff], velocity=[vel])))
    return ev


def _metrics(records, scope):
    return [r for r in records if r.scope is scope]


def test_elbow_session_metrics_from_a_synthetic_stream() -> None:
    events = elbow_events()
    events.insert(0, ('supervisor/state', 0.0, sup(0.0, 3)))
    events.append(('supervisor/state', 1.0, sup(1.0, 4)))
    events.append(('supervisor/state', 1.5, sup(1.5, 3)))
    events.sort(key=lambda e: e[1])
    an = SessionAnalyzer(AnalyzerConfig(series_dt=0.0))
    records = an.feed_all(events) + an.finish()
    # two CYCLE records while running (segments 0 -> 1 -> 2) and the last at the trial end
    assert [r.index for r in _metrics(records, Scope.CYCLE)] == [0, 1, 2]
    trial = _metrics(records, Scope.TRIAL)
    assert len(trial) == 1
    m = dict(zip(trial[0].names, trial[0].values, strict=True))
    refs = np.array([1.0 - math.cos(2 * math.pi * (k / RATE) / PERIOD) for k in range(600)])
    assert m['samples'] == 600
    assert m['motor_function_index.elbow'] == pytest.approx(1.0 - 0.1 * 600 / refs.sum())
    assert m['position_error_rms.elbow'] == pytest.approx(0.1)
    assert m['position_error_rms_deg.elbow'] == pytest.approx(math.degrees(0.1))
    assert m['rom_max.elbow'] == pytest.approx(refs.max() - 0.1)
    # f_e = 2 N over the path: W = 2 N x (theta_last - theta_first) in N*rad
    assert m['strength_index.f_e'] == 2.0
    assert m['work_index.f_e'] == pytest.approx(2.0 * (refs[-1] - refs[0]))
    assert m['assistance_count'] == 1
    assert m['assistance_time'] == pytest.approx(0.5)
    # cycle statistics: every cycle lags by 0.1 rad -> eq. 10 = 0.1, eq. 12-13 = 0
    assert m['cycles'] == 3
    assert m['cycle_rms_ref_vs_mean.elbow'] == pytest.approx(0.1, abs=1e-9)
    assert m['cycle_sd_rms.elbow'] == pytest.approx(0.0, abs=1e-9)
    # torque from controller/status: 0.3 sin over the cycle -> RMS 0.3 sqrt(50/101)
    assert m['cycle_torque_rms.elbow'] == pytest.approx(0.3 * math.sqrt(50 / 101), rel=2e-2)
    s = an.summary()
    assert s['subject_id'] == 'S4'
    assert s['trials'][0]['cycles']['torque_source'] == 'assistance'
    assert s['session']['metrics']['assistance_count'] == 1


def test_arrival_order_does_not_change_the_result() -> None:
    events = elbow_events() + elbow_events(trial=1, t0=7.0)
    shuffled = list(events)
    rng = random.Random(1)
    # Swap neighbours inside 0.2 s, as topics interleave differently live and in a bag
    # (each topic keeps its own order).
    for i in range(0, len(shuffled) - 6, 3):
        if rng.random() < 0.5:
            shuffled[i:i + 6] = sorted(shuffled[i:i + 6], key=lambda e: e[0] != 'robot_state')
    a, b = SessionAnalyzer(), SessionAnalyzer()
    a.feed_all(events)
    b.feed_all(shuffled)
    sa, sb = a.summary(), b.summary()
    assert sa['trials'] == sb['trials'] and sa['session'] == sb['session']
    assert len(sa['trials']) == 2
    # summary() does not disturb the live analyzer: feeding on and finishing agrees
    a.finish()
    assert a.summary()['trials'] == sa['trials']


def test_malformed_messages_are_rejected_and_counted() -> None:
    an = SessionAnalyzer()
    an.feed('target', 0.0, target(0.0, [0.5]))
    bad = state(0.0, [0.1])
    bad.position = [0.1, 0.2]            # two positions for one joint name
    an.feed('robot_state', 0.0, bad)
    nan = state(0.01, [math.nan])
    an.feed('/station1/robot_state', 0.01, nan)
    an.feed('/some/other_topic', 0.0, object())
    s = an.summary()
    assert s['input']['rejected'] == {'robot_state': 2}
    assert 'position' in s['input']['reject_examples'][0]
    assert s['input']['skipped_topics'] == {'/some/other_topic': 1}


def test_supervisor_done_closes_the_trial() -> None:
    events = elbow_events(cycles=1) + [('supervisor/state', 2.5, sup(2.5, 7))]
    # the stream goes on (inactive targets) so that DONE leaves the reorder buffer
    for k in range(100):
        t = 3.0 + k / RATE
        events += [('target', t, target(t, [0.0], active=False)),
                   ('robot_state', t, state(t, [0.0]))]
    an = SessionAnalyzer()
    records = an.feed_all(sorted(events, key=lambda e: e[1]))
    trial = _metrics(records, Scope.TRIAL)
    assert len(trial) == 1 and trial[0].t == pytest.approx(1.99)
    assert an.summary()['session']['metrics']['trials'] == 1


def test_lost_and_repeated_ticks_are_counted() -> None:
    an = SessionAnalyzer()
    for k in list(range(10)) + [9] + list(range(15, 20)):   # tick 9 twice, 10..14 lost
        t = k / RATE
        an.feed('target', t, target(t, [1.0]))
        st = state(t, [1.0])
        st.tick = k
        an.feed('robot_state', t, st)
    s = an.summary()
    assert s['input']['missing_ticks'] == 5
    assert s['input']['duplicate_states'] == 1
    assert s['trials'][0]['metrics']['samples'] == 15


def test_states_whose_targets_were_lost_are_not_scored_against_an_old_one() -> None:
    """A reader that lost 0.2 s of targets (a moving ramp) but not the states must not pair
    those states with the last target it has: that would add a phantom error of the ramp's
    travel. They are counted as unpaired; the rest is scored exactly."""
    an = SessionAnalyzer()
    for k in range(100):
        t = k / RATE
        if not 40 <= k < 60:
            an.feed('target', t, target(t, [t]))
        an.feed('robot_state', t, state(t, [t]))    # tracks the ramp exactly
    s = an.summary()
    limit = AnalyzerConfig().max_target_age * RATE  # states within it still pair (held)
    assert s['input']['unpaired_samples'] == 20 - int(limit)
    m = s['trials'][0]['metrics']
    assert m['samples'] == 80 + int(limit)
    # Only the states within max_target_age of the last target carry its (small) lag.
    assert m['position_error_max.elbow'] == pytest.approx(limit / RATE, abs=1e-9)


def test_inactive_targets_are_not_scored() -> None:
    an = SessionAnalyzer()
    for k in range(100):
        t = k / RATE
        an.feed('target', t, target(t, [1.0], active=k >= 50))
        an.feed('robot_state', t, state(t, [0.0 if k < 50 else 1.0]))
    s = an.summary()
    assert s['trials'][0]['metrics']['samples'] == 50
    assert s['trials'][0]['metrics']['motor_function_index.elbow'] == 1.0


@pytest.mark.parametrize('origin', ['clock', 'trial_start'])
def test_note_game_stream_emits_note_records(origin: str) -> None:
    names = ('index', 'middle')
    t_start = 10.0   # the trial starts at stamp 10 s
    # Note.time on the stamp clock (default, as the trajectory node sends it) or relative
    # to the trial start
    an = SessionAnalyzer(AnalyzerConfig(series_dt=0.1, note_time_origin=origin),
                         JudgeConfig(isometric_max=(30.0,)))
    shift = t_start if origin == 'clock' else 0.0
    notes = NoteArray()
    _stamp(notes, 0.5)
    for i, (time, lane, blocked) in enumerate([(1.0, 0, False), (2.0, 1, False),
                                               (3.0, 0, True)]):
        notes.notes.append(Note(id=i, time=shift + time, lane=lane, target=0.06, hold=0.0,
                                blocked=blocked))
    records = []
    for k in range(400):
        t = t_start + k / RATE
        rel = k / RATE
        idx = 0.06 * max(0.0, 1.0 - abs(rel - 1.0) / 0.3)         # reaches note 0
        mid = 0.03 * max(0.0, 1.0 - abs(rel - 2.0) / 0.3)         # falls short of note 1
        push = 12.0 if 2.9 <= rel <= 3.1 else 0.0                 # blocked note 2
        records += an.feed('target', t, target(t, [0.0, 0.0], names=names))
        if k == 1:
            _stamp(notes, t)
            records += an.feed('notes', t, notes)
        records += an.feed('robot_state', t, state(t, [idx, mid], [push, 0.0], robot='finger',
                                                   names=names))
    records += an.finish()
    notes_rec = _metrics(records, Scope.NOTE)
    assert [r.note.id for r in notes_rec] == [0, 1, 2]
    assert [r.note.hit for r in notes_rec] == [True, False, False]
    assert notes_rec[2].note.effort == pytest.approx(12.0 / 30.0)
    assert notes_rec[2].note.individuation == pytest.approx(0.0)
    s = an.summary()
    assert s['session']['metrics']['success_rate'] == pytest.approx(0.5)
    assert s['session']['metrics']['notes_blocked'] == 1
    assert s['success_curve'] == [[t_start + 1.0, 1.0], [t_start + 2.0, 0.5]]
    assert s['joint_unit'] == 'm'


def _status(t: float, names, assistance):
    st = ControllerStatus()
    _stamp(st, t)
    st.name = list(names)
    st.assistance_effort = [float(a) for a in assistance]
    return st


def test_effort_power_and_assistance_at_the_full_rate() -> None:
    """1 kHz over two whole periods: effort A sin -> RMS A/sqrt(2), max A; in phase with a
    velocity B sin -> mean |power| A B / 2; in quadrature (B cos) -> A B / pi."""
    rate, amp_e, amp_v, amp_a = 1000.0, 2.0, 3.0, 0.8
    names = ('inphase', 'quadrature', 'spike')
    an = SessionAnalyzer()          # default 50 Hz series: the metrics must not use it
    for k in range(2000):
        t = k / rate
        w = 2 * math.pi * t
        e = amp_e * math.sin(w)
        spike = 5.0 if k == 1001 else 0.0       # one sample between two series samples
        an.feed('target', t, target(t, [0.0, 0.0, 0.0], names=names))
        an.feed('controller/status', t, _status(t, names, [amp_a * math.sin(w), 0.0, 0.0]))
        an.feed('robot_state', t, state(t, [0.0, 0.0, 0.0], [0.7, -0.7, 0.0], names=names,
                                        effort=[e, e, spike],
                                        velocity=[amp_v * math.sin(w), amp_v * math.cos(w),
                                                  1.0]))
    s = an.summary()
    m, units = s['trials'][0]['metrics'], s['trials'][0]['units']
    assert m['effort_rms.inphase'] == pytest.approx(amp_e / math.sqrt(2), rel=1e-9)
    assert m['effort_max.inphase'] == pytest.approx(amp_e, rel=1e-12)
    assert m['motor_power.inphase'] == pytest.approx(amp_e * amp_v / 2, rel=1e-9)
    assert m['motor_power.quadrature'] == pytest.approx(amp_e * amp_v / math.pi, rel=1e-4)
    assert m['assistance_rms.inphase'] == pytest.approx(amp_a / math.sqrt(2), rel=1e-9)
    assert m['interaction_mean.inphase'] == pytest.approx(0.7)
    assert m['interaction_mean.quadrature'] == pytest.approx(-0.7)
    assert m['interaction_rms.quadrature'] == pytest.approx(0.7)
    # the spike is one 1 kHz sample: in the metrics, not in the decimated series
    assert m['effort_max.spike'] == 5.0
    assert m['motor_power.spike'] == pytest.approx(5.0 / 2000)
    assert max(row[2] for row in s['series']['effort']) == 0.0
    assert units['effort_rms.inphase'] == 'N*m' and units['motor_power.inphase'] == 'W'
    # one trial: the session figures are the same samples
    assert s['session']['metrics']['effort_rms.inphase'] == m['effort_rms.inphase']
    assert s['session']['metrics']['motor_power.quadrature'] == m['motor_power.quadrature']


def test_segment_errors_torque_peaks_and_final_error() -> None:
    """Segment 0: constant 0.1 rad error, assistance 1.5 N*m; segment 1: 0.2 sin error
    over two whole periods, assistance -2.5 N*m."""
    an = SessionAnalyzer()
    errors = []
    for k in range(300):
        t = k / RATE
        seg = 0 if k < 100 else 1
        err = 0.1 if seg == 0 else 0.2 * math.sin(2 * math.pi * (k - 100) / RATE)
        errors.append(err)
        an.feed('target', t, target(t, [1.0], segment=seg))
        an.feed('controller/status', t, _status(t, ['elbow'], [1.5 if seg == 0 else -2.5]))
        an.feed('robot_state', t, state(t, [1.0 - err]))
    records = an.finish()
    m = an.summary()['trials'][0]['metrics']
    assert m['segment0.error_rms.elbow'] == pytest.approx(0.1)
    assert m['segment1.error_rms.elbow'] == pytest.approx(0.2 / math.sqrt(2), rel=1e-9)
    assert m['segment0.torque_peak.elbow'] == 1.5
    assert m['segment1.torque_peak.elbow'] == 2.5
    assert m['final_error.elbow'] == pytest.approx(abs(errors[-1]), abs=1e-12)
    assert 'segment2.error_rms.elbow' not in m
    # the CYCLE record of segment 1 (closed with the trial) says the same
    cyc = [r for r in an.records if r.scope is Scope.CYCLE]
    assert [r.index for r in cyc] == [0, 1] and any(r.scope is Scope.TRIAL for r in records)
    c1 = dict(zip(cyc[1].names, cyc[1].values, strict=True))
    assert c1['cycle.error_rms.elbow'] == pytest.approx(m['segment1.error_rms.elbow'])


def test_task_space_target_is_scored_against_the_hand() -> None:
    """The hand is (3, 4) cm off the task-space target for half the samples, on it for the
    other half: distance RMS 5 cm / sqrt(2), max 5 cm."""
    joints, n = ('shoulder', 'elbow'), 200
    an = SessionAnalyzer()
    for k in range(n):
        t = k / RATE
        goal = {'x': 0.3 + 0.001 * k, 'y': 0.1}
        off = (0.03, 0.04) if k < n // 2 else (0.0, 0.0)
        hand = {'x': goal['x'] - off[0], 'y': goal['y'] - off[1]}
        an.feed('target', t, target(t, list(goal.values()), names=tuple(goal), space=1))
        an.feed('robot_state', t, state(t, [0.2, 0.4], robot='planar_arm', names=joints,
                                        effort=[1.0, -2.0], velocity=[0.5, 0.5], task=hand))
    s = an.summary()
    m = s['trials'][0]['metrics']
    assert m['task_samples'] == n and s['input']['untracked_samples'] == 0
    assert m['task_error_rms'] == pytest.approx(0.05 / math.sqrt(2), rel=1e-9)
    assert m['task_error_max'] == pytest.approx(0.05, rel=1e-9)
    assert m['task_error_rms.x'] == pytest.approx(0.03 / math.sqrt(2), rel=1e-9)
    assert m['task_error_max.y'] == pytest.approx(0.04, rel=1e-9)
    assert s['trials'][0]['units']['task_error_rms'] == 'm'
    assert m['effort_rms.elbow'] == 2.0 and m['motor_power.elbow'] == 1.0
    # no joint target: no joint tracking figure
    assert m['samples'] == 0 and m['position_error_rms.elbow'] is None
    assert s['session']['metrics']['task_error_max'] == m['task_error_max']


def test_task_target_without_matching_coordinates_is_untracked() -> None:
    an = SessionAnalyzer()
    for k in range(50):
        t = k / RATE
        an.feed('target', t, target(t, [0.3, 0.1], names=('x', 'y'), space=1))
        an.feed('robot_state', t, state(t, [0.0], task={'u': 0.3, 'v': 0.1}))
    s = an.summary()
    assert s['input']['untracked_samples'] == 50
    assert s['trials'] == []


def test_more_samples_than_one_stage_lose_none_and_reading_changes_nothing() -> None:
    """A trial of more than STAGE_ROWS scored samples fed with nothing reading the analyzer
    in between (an offline bag, the in-process loop) gives what a live analyzer read every
    second gives: no sample's tracking rows go with the stage flushed at its arrival."""
    from rehab_metrics.core.session import STAGE_ROWS

    events = elbow_events(cycles=int(STAGE_ROWS / (PERIOD * RATE)) + 2)
    scored = sum(1 for topic, _t, _m in events if topic == 'robot_state')
    assert scored > STAGE_ROWS
    alone, read = SessionAnalyzer(), SessionAnalyzer()
    alone.feed_all(events)
    for i, (topic, t, msg) in enumerate(events):
        read.feed(topic, t, msg)
        if i % int(3 * RATE) == 0:
            read.snapshot()
    a, b = alone.summary(), read.summary()
    assert a['trials'][0]['metrics']['samples'] == scored
    assert a['trials'][0]['metrics'] == b['trials'][0]['metrics']
