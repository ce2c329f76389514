"""The offline bulk path (layouts decoded in bulk, events fed in bag order) gives the same
summary as the per-message path, bit for bit, on generated session bags with every kind of
trouble a real one has: malformed and undecodable messages, a late latched message, lost
and repeated ticks, a layout change mid-stream, notes, task-space targets, several trials."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from rehab_interfaces.msg import ControllerStatus, EffortCommand, Note, NoteArray, SessionState
from rehab_metrics.cli.analyze import analyze_bag
from rehab_metrics.core.bag import BagReader, BagWriter
from rehab_sim.core.cdr import CdrLayoutError, plan_layout, rows_of
from tests.metrics.test_session import _stamp, state, sup, target

TYPES = {
    '/robot_state': 'rehab_interfaces/msg/RobotState',
    '/target': 'rehab_interfaces/msg/Target',
    '/controller/status': 'rehab_interfaces/msg/ControllerStatus',
    '/supervisor/state': 'rehab_interfaces/msg/SessionState',
    '/notes': 'rehab_interfaces/msg/NoteArray',
    '/effort_command': 'rehab_interfaces/msg/EffortCommand',
}
RATE = 200.0


def _status(t: float, names, assistance) -> ControllerStatus:
    st = ControllerStatus()
    _stamp(st, t)
    st.name = list(names)
    st.assistance_effort = [float(a) for a in assistance]
    return st


def _elbow_session(seconds: float = 12.0) -> list[tuple[str, float, object]]:
    """Two trials of a 2 s cyclic reference with status, supervisor changes and trouble."""
    ev: list[tuple[str, float, object]] = []
    n = int(seconds * RATE)
    ev.append(('/supervisor/state', 0.0, sup(0.0, SessionState.STATE_RUNNING)))
    for k in range(n):
        t = k / RATE
        trial = 0 if t < 6.0 else 1
        u = (t % 2.0) / 2.0
        ref = 1.0 - math.cos(2 * math.pi * u)
        seg = int(t // 2.0)
        tg = target(t, [ref], segment=seg, trial=trial, active=not (5.8 <= t < 6.0 or t >= 9.0))
        ev.append(('/target', t, tg))
        if k % 4 == 0:
            assist = [0.3 * math.sin(2 * math.pi * u)]
            if k == 404:
                assist = [math.nan]               # malformed status
            ev.append(('/controller/status', t, _status(t, ['elbow'], assist)))
        pos = [ref - 0.05 - 0.02 * math.sin(7 * t)]
        vel = [math.sin(2 * math.pi * u)]
        if k == 333:
            vel = [math.nan]                      # optional field: the sample has no power
        if k == 500:
            pos = [math.nan]                      # malformed state
        s = state(t, pos, [1.5 * math.cos(t)], sensors={'load_cell': 3.0 + math.sin(t)},
                  effort=[0.4 * math.sin(3 * t)], velocity=vel)
        s.tick = k if k < 1000 else k + 3         # three ticks lost
        if k == 700:
            s.header.frame_id = 'elbow_base'       # another layout, same stream
        if k == 900:
            s.effort = [0.1, 0.2]                  # wrong length: malformed
        ev.append(('/robot_state', t, s))
        cmd = EffortCommand(name=['elbow'], effort=[0.4 * math.sin(3 * t) + 0.01 * (-1) ** k],
                            controller='pid', tick=k)
        _stamp(cmd, t)
        if k == 610:
            cmd.effort = [math.inf]                # malformed command
        ev.append(('/effort_command', t, cmd))
        if k == 1200:
            ev.append(('/robot_state', t, s))      # a repeated state
    ev.append(('/supervisor/state', 2.0, sup(2.0, SessionState.STATE_ASSISTING)))
    ev.append(('/supervisor/state', 2.5, sup(2.5, SessionState.STATE_RUNNING)))
    ev.append(('/supervisor/state', 9.0, sup(9.0, SessionState.STATE_DONE)))
    return ev


def _finger_session() -> list[tuple[str, float, object]]:
    names = ('index', 'middle')
    notes = NoteArray()
    for i, (time, lane, blocked) in enumerate([(1.0, 0, False), (2.0, 1, False),
                                               (3.0, 0, True), (3.6, 2, False)]):
        notes.notes.append(Note(id=i, time=time, lane=lane, target=0.06, hold=0.1,
                                blocked=blocked))
    ev: list[tuple[str, float, object]] = []
    for k in range(int(4.5 * RATE)):
        t = k / RATE
        if k == 2:
            _stamp(notes, t)
            ev.append(('/notes', t, notes))
        idx = 0.06 * max(0.0, 1.0 - abs(t - 1.0) / 0.3) + 0.06 * max(0.0, 1 - abs(t - 3.6) / .3)
        mid = 0.03 * max(0.0, 1.0 - abs(t - 2.0) / 0.3) + 0.06 * max(0.0, 1 - abs(t - 3.6) / .3)
        push = 12.0 if 2.9 <= t <= 3.1 else 0.5
        ev.append(('/target', t, target(t, [0.0, 0.0], names=names)))
        ev.append(('/robot_state', t, state(t, [idx, mid], [push, 0.2], robot='finger',
                                            names=names,
                                            sensors={'index_force': push,
                                                     'middle_force': 0.2})))
    return ev


def _task_session() -> list[tuple[str, float, object]]:
    ev: list[tuple[str, float, object]] = []
    for k in range(400):
        t = k / RATE
        goal = {'x': 0.3 + 0.1 * math.sin(t), 'y': 0.1}
        hand = {'x': goal['x'] - 0.01 * math.cos(3 * t), 'y': 0.1 + 0.004}
        if k == 50:
            hand = {'x': math.nan, 'y': 0.1}      # optional task position: not scored
        ev.append(('/target', t, target(t, list(goal.values()), names=tuple(goal), space=1)))
        ev.append(('/robot_state', t, state(t, [0.2, 0.4 + 0.01 * t], robot='planar_arm',
                                            names=('shoulder', 'elbow'), effort=[1.0, -2.0],
                                            velocity=[0.5, 0.5], task=hand,
                                            sensors={'hand_fx': 1.0, 'hand_fy': -1.0})))
    return ev


def _write(path: Path, events: list[tuple[str, float, object]]) -> Path:
    with BagWriter(path, chunk_size=8192, fsync=False) as w:
        for topic, msgtype in TYPES.items():
            w.add_topic(topic, msgtype)
        for topic, t, msg in events:
            w.write(topic, int(round(t * 1e9)) + 300_000, serialize_message(msg))
        # garbage bytes on an analysed topic (cannot be deserialized) and a latched
        # supervisor state recorded late, with a stamp from long before
        w.write('/robot_state', int(3.0e9), b'\x00\x01\x00\x00garbage')
        late = sup(0.5, SessionState.STATE_RUNNING)
        w.write('/supervisor/state', int(20e9), serialize_message(late))
    return path


def _both(bag: Path) -> tuple[dict, dict]:
    single = analyze_bag(bag, progress=False, notices=io.StringIO(), bulk=False)
    bulk = analyze_bag(bag, progress=False, notices=io.StringIO(), bulk=True)
    return single, bulk


@pytest.mark.parametrize('session', [_elbow_session, _finger_session, _task_session])
def test_bulk_path_equals_the_per_message_path(tmp_path: Path, session) -> None:
    bag = _write(tmp_path / 'bag', sorted(session(), key=lambda e: e[1]))
    single, bulk = _both(bag)
    assert json.dumps(bulk, sort_keys=True) == json.dumps(single, sort_keys=True)
    # the trouble was seen, the same way by both
    inp = bulk['input']
    assert inp['late'] == 1
    assert any('cannot deserialize' in e for e in bulk['source']['errors'])
    m = bulk['session']['metrics']
    assert bulk['trials'] and m['samples'] + m.get('task_samples', 0) > 100


def test_the_elbow_bag_exercises_rejects_and_ticks(tmp_path: Path) -> None:
    bag = _write(tmp_path / 'bag', sorted(_elbow_session(), key=lambda e: e[1]))
    _, bulk = _both(bag)
    inp = bulk['input']
    assert inp['rejected'] == {'robot_state': 2, 'status': 1, 'effort_command': 1}
    m = bulk['trials'][0]['metrics']
    assert 0.0 < m['effort_sign_changes_per_s.elbow'] < 20.0       # the wobble is small
    assert m['effort_saturated_share.elbow'] == 0.0
    # three ticks lost, two rejected: five states never scored
    assert inp['missing_ticks'] == 5 and inp['duplicate_states'] == 1
    assert [tr['index'] for tr in bulk['trials']] == [0, 1]
    assert any("'effort' has 2 values" in e for e in inp['reject_examples'])


def test_layouts_decode_what_rosbags_decodes(tmp_path: Path) -> None:
    """Every field of a planned layout equals the per-message decoder's value; a message
    of another shape does not match the layout."""
    bag = _write(tmp_path / 'bag', sorted(_elbow_session(2.0), key=lambda e: e[1]))
    reader = BagReader(bag)
    store, _ = reader._typestore()
    fields = lambda t: store.fielddefs[t][1]  # noqa: E731
    raws = [m for m in reader.raw_messages('/robot_state') if len(m.data) > 20]
    layout = plan_layout(fields, raws[0].msgtype, raws[0].data)
    same = [m for m in raws if len(m.data) == len(raws[0].data)]
    offsets = np.cumsum([0] + [len(m.data) for m in same])[:-1].astype(np.int64)
    rows = rows_of(b''.join(m.data for m in same), offsets, len(same[0].data))
    assert layout.matches(rows).all()
    pos = layout.column(rows, 'position')
    ticks = layout.column(rows, 'tick')
    for i, m in enumerate(same):
        msg = reader.deserialize(m.data, m.msgtype)
        assert np.array_equal(pos[i], msg.position, equal_nan=True)
        assert int(ticks[i]) == msg.tick
    assert layout.strings['name'] == ('elbow',) and layout.strings['robot'] == 'elbow'
    with pytest.raises(CdrLayoutError):
        plan_layout(fields, raws[0].msgtype, b'\x00\x01\x00\x00garbage')


def _jittered_stream(seed: int, late: bool) -> list[tuple[str, object]]:
    """A 2-trial elbow stream whose topics interleave irregularly (arrival jitter up to
    0.3 s, equal stamps across topics), optionally with a latched state arriving late."""
    rng = np.random.default_rng(seed)
    ev: list[tuple[float, str, object]] = []
    for k in range(1500):
        t = k / RATE
        trial = 0 if t < 4.0 else 1
        ref = math.sin(t)
        ev.append((t + rng.uniform(0, 0.3), '/target', target(t, [ref], segment=int(t),
                                                                trial=trial)))
        s = state(t, [ref - 0.01], [0.5], sensors={'load_cell': 1.0}, velocity=[0.2])
        s.tick = k
        ev.append((t + rng.uniform(0, 0.3), '/robot_state', s))
        if k % 7 == 0:
            ev.append((t + rng.uniform(0, 0.3), '/controller/status',
                       _status(t, ['elbow'], [0.1 * ref])))
        if k % 97 == 0:
            bad = state(t, [math.nan])
            ev.append((t + rng.uniform(0, 0.3), '/robot_state', bad))
    ev.append((2.0, '/supervisor/state', sup(2.0, SessionState.STATE_ASSISTING)))
    ev.append((2.5, '/supervisor/state', sup(2.5, SessionState.STATE_RUNNING)))
    if late:
        ev.append((6.0, '/supervisor/state', sup(1.0, SessionState.STATE_RUNNING)))
    ev.sort(key=lambda e: e[0])
    return [(topic, msg) for _, topic, msg in ev]


@pytest.mark.parametrize('seed,late', [(1, False), (2, False), (3, True)])
def test_batched_reorder_equals_event_by_event(seed: int, late: bool) -> None:
    """feed_parsed in batches of random sizes (the heap bypass, and the event-by-event
    fallback when a late event is in a batch) equals feed() of every message."""
    from rehab_metrics.core.session import SessionAnalyzer, classify_topic, parse_message

    stream = _jittered_stream(seed, late)
    one = SessionAnalyzer()
    recs_one = [r.as_dict() for topic, msg in stream for r in one.feed(topic, 0.0, msg)]
    recs_one += [r.as_dict() for r in one.finish()]
    items = []
    for topic, msg in stream:
        kind = classify_topic(topic)
        try:
            items.append((topic, kind, parse_message(kind, msg)))
        except ValueError as exc:
            items.append((topic, kind, str(exc)))
    rng = np.random.default_rng(seed)
    many = SessionAnalyzer()
    recs_many = []
    i = 0
    while i < len(items):
        n = int(rng.integers(1, 400))
        recs_many += [r.as_dict() for r in many.feed_parsed(items[i:i + n])]
        i += n
        if n % 5 == 0:
            many.summary()          # taking a summary midway changes nothing
    recs_many += [r.as_dict() for r in many.finish()]
    assert json.dumps(recs_many) == json.dumps(recs_one)
    assert json.dumps(many.summary()) == json.dumps(one.summary())
    assert one.summary()['input']['late'] == (1 if late else 0)
