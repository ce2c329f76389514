"""A recorded session replayed by replay_node into a fresh metrics_node (its own process):
the node's live ``summary`` equals rehab-analyze on the same bag.

The bag is written with BagWriter as recorder_node writes one (receive-time log stamps,
the publishers' offered QoS, CDR bytes): a finger session at 500 Hz with a note chart,
controller status, supervisor states with an assistance episode and a tail after DONE.

Ordering: the note chart is the one message that must reach the node before the states it
judges (the analyzer counts a chart that arrives later than its reorder horizon as late).
It is replayed alone first, and the rest is played only once the node has counted it. The
rest is paced by its log time (rate 1), so cross-topic arrival order at the node stays well
inside the analyzer's reorder horizon. Completeness: nothing is compared before the node
has received every message of every topic.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from rehab_interfaces.msg import ControllerStatus, Note, NoteArray, SessionState
from rehab_interfaces.srv import Summary
from rehab_metrics.cli import analyze
from rehab_metrics.core.bag import BagWriter, format_qos_profiles
from rehab_metrics.nodes.recorder_node import qos_to_dict
from rehab_sim import contract
from tests.metrics.test_bag import exact_cdr
from tests.metrics.test_session import _stamp, state, target
from tests.support import timeouts
from tests.support.ros_harness import Graph, NodeProcess, RosClient

RATE_HZ = 500.0
SIM0 = 20.0                              # s, stamp clock (sim time) at the first tick
WALL0 = 1_750_000_000_000_000_000        # ns, recorder receive time of the first tick
TRIAL_S = 4.5                            # active targets, trial 1
TAIL_S = 0.6                             # inactive targets after DONE
CYCLE_S = 1.5                            # Target.segment changes every cycle
NAMES = ('index', 'middle')
SENSORS = ('f_index', 'f_middle')
#: Receive delays of the recorder per topic (log time - stamp offset), ns.
DELAY_NS = {'robot_state': 300_000, 'target': 400_000, 'controller/status': 500_000,
            'supervisor/state': 600_000, 'notes': 600_000}
ANALYZED = ('robot_state', 'target', 'controller/status', 'supervisor/state', 'notes')
#: Topic -> the key of its count in the summary's ``input.received``.
KEYS = {'robot_state': 'robot_state', 'target': 'target', 'controller/status': 'status',
        'supervisor/state': 'supervisor', 'notes': 'notes'}

QOS = {
    'robot_state': contract.control_qos(),
    'target': contract.control_qos(),
    'controller/status': contract.status_qos(),
    'notes': contract.status_qos(),
    'supervisor/state': contract.latched_qos(),
}
TYPES = {
    'robot_state': 'rehab_interfaces/msg/RobotState',
    'target': 'rehab_interfaces/msg/Target',
    'controller/status': 'rehab_interfaces/msg/ControllerStatus',
    'notes': 'rehab_interfaces/msg/NoteArray',
    'supervisor/state': 'rehab_interfaces/msg/SessionState',
}


def _session_state(t: float, st: int, assists: int, assist_time: float) -> SessionState:
    m = SessionState(state=st, mode=SessionState.MODE_ACTIVE_ASSIST, session_id='replay-1',
                     protocol='finger-notes', subject_id='s023', trial=1,
                     assistance_count=assists, assistance_time=assist_time)
    _stamp(m, t)
    return m


def _finger(rel: float) -> tuple[list[float], list[float]]:
    """Finger positions (m) and interaction forces (N) at ``rel`` s into the trial: index
    reaches the first note's target, middle falls short of the second, and the blocked third
    note is pushed against."""
    idx = 0.06 * max(0.0, 1.0 - abs(rel - 1.0) / 0.3) + 0.05 * max(
        0.0, 1.0 - abs(rel - 3.8) / 0.3)
    mid = 0.03 * max(0.0, 1.0 - abs(rel - 2.0) / 0.3)
    push = 12.0 if 2.9 <= rel <= 3.1 else 0.0
    return [idx, mid], [push, 0.5 * push]


def session_events() -> list[tuple[str, float, Any]]:
    """(topic, stamp s, message) of the session, in stamp order."""
    events: list[tuple[str, float, Any]] = []
    chart = NoteArray(lookahead=2.0, notes=[
        Note(id=0, time=SIM0 + 1.0, lane=Note.LANE_INDEX, target=0.06, hold=0.0),
        Note(id=1, time=SIM0 + 2.0, lane=Note.LANE_MIDDLE, target=0.06, hold=0.0),
        Note(id=2, time=SIM0 + 3.0, lane=Note.LANE_INDEX, target=0.06, hold=0.0,
             blocked=True),
        Note(id=3, time=SIM0 + 3.8, lane=Note.LANE_INDEX, target=0.05, hold=0.0)])
    _stamp(chart, SIM0 - 1.0)           # latched at start-up, long before the exercise
    events.append(('notes', SIM0 - 1.0, chart))
    events.append(('supervisor/state', SIM0 - 0.5,
                   _session_state(SIM0 - 0.5, SessionState.STATE_READY, 0, 0.0)))
    sup_changes = {
        0: (SessionState.STATE_RUNNING, 0, 0.0),
        int(2.2 * RATE_HZ): (SessionState.STATE_ASSISTING, 1, 0.0),
        int(3.2 * RATE_HZ): (SessionState.STATE_RUNNING, 1, 1.0),
        int(TRIAL_S * RATE_HZ): (SessionState.STATE_DONE, 1, 1.0),
    }
    for k in range(int((TRIAL_S + TAIL_S) * RATE_HZ)):
        rel = k / RATE_HZ
        t = SIM0 + rel
        active = rel < TRIAL_S
        if k in sup_changes:
            st, count, spent = sup_changes[k]
            events.append(('supervisor/state', t, _session_state(t, st, count, spent)))
        pos, force = _finger(rel)
        ref = [0.04 * (1.0 - math.cos(2.0 * math.pi * rel / CYCLE_S))] * 2
        events.append(('target', t, target(t, ref, segment=int(rel // CYCLE_S), trial=1,
                                           active=active, names=NAMES)))
        if k % 10 == 0:
            status = ControllerStatus(tick=k, controller='rbf_aan', name=list(NAMES),
                                      assistance_effort=[0.2 * math.sin(rel), 0.1])
            _stamp(status, t)
            events.append(('controller/status', t, status))
        msg = state(t, pos, force, robot='finger', names=NAMES,
                    sensors=dict(zip(SENSORS, force, strict=True)))
        msg.tick = k
        events.append(('robot_state', t, msg))
    return events


def make_session_bag(path: Path) -> dict[str, int]:
    """Write the session as recorder_node would have; returns the message count per topic
    (keyed as the summary's ``input.received``)."""
    counts = dict.fromkeys(KEYS.values(), 0)
    with BagWriter(path, metadata={'robot': 'finger', 'subject_id': 's023'}) as writer:
        for name in ANALYZED:
            writer.add_topic('/' + name, TYPES[name],
                             format_qos_profiles([qos_to_dict(QOS[name])]))
        for name, t, msg in session_events():
            log_ns = WALL0 + round((t - SIM0) * 1e9) + DELAY_NS[name]
            assert writer.write('/' + name, log_ns, exact_cdr(msg))
            counts[KEYS[name]] += 1
    return counts


def start_replay(graph: Graph, bag: Path, name: str, topics: list[str],
                 **params: Any) -> NodeProcess:
    values: dict[str, Any] = {'bag': str(bag), 'topics': topics, 'at_end': 'idle',
                              'wait_for_subscribers': timeouts.DISCOVERY}
    values.update(params)
    return graph.start('replay_node', name=name, params=values)


def test_replayed_bag_gives_a_fresh_metrics_node_the_offline_summary(
        graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    bag = tmp_path / 'bag' / 'trial1'
    counts = make_session_bag(bag)
    offline_dir = tmp_path / 'offline'
    assert analyze.main([str(bag), '--out', str(offline_dir), '--quiet']) == 0
    offline = json.loads((offline_dir / 'metrics.json').read_text())
    assert offline['source']['complete'] and offline['input']['received'] == counts

    metrics = graph.start('metrics_node', name='metrics', params={'use_sim_time': True})

    def summary() -> dict[str, Any]:
        reply = ros.call(Summary, 'summary')
        assert reply.success, reply.message
        data: dict[str, Any] = json.loads(reply.json)
        return data

    assert summary()['input']['received'] == {}       # fresh: nothing seen yet
    for name in ANALYZED:
        ros.wait_for_subscriber('/' + name)

    # 1. The note chart alone; the rest only once the node has counted it.
    chart = start_replay(graph, bag, 'replay_chart', ['/notes'], publish_clock=False)
    ros.spin_until(lambda: summary()['input']['received'].get('notes', 0) == 1,
                   timeouts.DISCOVERY + timeouts.MESSAGE, 'the metrics node to get the chart')
    assert chart.stop() == 0, chart.log()

    # 2. Everything else at the recorded timing, with /clock from the bag.
    rest = ['/' + n for n in ANALYZED if n != 'notes']
    play = start_replay(graph, bag, 'replay', rest)
    published = sum(counts.values()) - counts['notes']
    span_s = TRIAL_S + TAIL_S + 1.0
    ros.spin_until(lambda: f'end of bag: {published} messages published' in play.log(),
                   timeouts.DISCOVERY + span_s + timeouts.MESSAGE,
                   f'replay_node to publish {published} messages')
    live: dict[str, Any] = {}

    def all_received() -> bool:
        live.clear()
        live.update(summary())
        return bool(live['input']['received'] == counts)

    # Reliable, deep queues: what was published arrives; wait for it, never compare early.
    ros.spin_until(all_received, timeouts.MESSAGE,
                   f'the metrics node to receive {counts} (got {live.get("input")})')
    assert play.stop() == 0, play.log()

    assert live['input']['late'] == 0 == offline['input']['late'], live['input']
    assert live['input']['missing_ticks'] == 0 and live['input']['rejected'] == {}
    assert live['subject_id'] == offline['subject_id'] == 's023'
    assert len(live['trials']) == 1
    trial = live['trials'][0]['metrics']
    assert trial['samples'] == int(TRIAL_S * RATE_HZ)
    diff = {k: (v, offline['trials'][0]['metrics'].get(k)) for k, v in trial.items()
            if offline['trials'][0]['metrics'].get(k) != v}
    assert not diff, f'live vs offline trial metrics: {diff}'
    assert live['trials'] == offline['trials']
    assert live['session'] == offline['session']
    assert live['notes'] == offline['notes']
    assert [n['hit'] for n in live['notes']] == [True, False, False, True]
    assert live['assistance_episodes'] == offline['assistance_episodes'] != []
    # Everything else the summary holds (series, records, distributions, times) too.
    assert {k: v for k, v in offline.items() if k != 'source'} == live
    assert metrics.stop() == 0, metrics.log()
