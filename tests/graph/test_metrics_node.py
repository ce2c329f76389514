"""metrics_node in its own process: NoteResult / Metrics out, and a live summary that equals
the offline SessionAnalyzer on the same messages."""

from __future__ import annotations

import json
import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rehab_interfaces.msg import Metrics, Note, NoteArray, NoteResult, RobotState, Target
from rehab_interfaces.srv import Summary
from rehab_metrics.core.notes_judge import JudgeConfig
from rehab_metrics.core.session import SessionAnalyzer
from rehab_sim import contract
from tests.metrics.test_session import _stamp, state, target
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

RATE = 100.0
T0 = 5.0


def _deep_qos() -> QoSProfile:
    # Keep every sample until the node acknowledged it: nothing is overwritten in a burst.
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _stream() -> list[tuple[str, object]]:
    names = ('index', 'middle')
    notes = NoteArray()
    for i, (time, lane, blocked) in enumerate([(1.0, 0, False), (2.0, 1, False),
                                               (3.0, 0, True)]):
        # Note.time on the stamp clock, as the trajectory node publishes it
        notes.notes.append(Note(id=i, time=T0 + time, lane=lane, target=0.06, hold=0.0,
                                blocked=blocked))
    out: list[tuple[str, object]] = []
    for k in range(450):
        t = T0 + k / RATE
        rel = k / RATE
        idx = 0.06 * max(0.0, 1.0 - abs(rel - 1.0) / 0.3)
        mid = 0.03 * max(0.0, 1.0 - abs(rel - 2.0) / 0.3)
        push = 12.0 if 2.9 <= rel <= 3.1 else 0.0
        out.append((contract.TARGET, target(t, [0.0, 0.0], segment=int(rel), names=names)))
        if k == 1:
            _stamp(notes, t)
            out.append((contract.NOTES, notes))
        out.append((contract.ROBOT_STATE, state(t, [idx, mid], [push, 0.0], robot='finger',
                                                names=names)))
    return out


def test_live_metrics_equal_offline(graph: Graph, ros: RosClient) -> None:
    # the subject's isometric maximum (seed 003: measured before the game), 30 N per finger
    proc = graph.start('metrics_node', name='metrics',
                       params={'series_dt': 0.05, 'note_isometric_max': [30.0, 30.0]})
    results = ros.collector(NoteResult, contract.NOTE_RESULT, contract.status_qos(100))
    metrics = ros.collector(Metrics, contract.METRICS, contract.status_qos(100))
    pubs = {topic: ros.node.create_publisher(tp, topic, _deep_qos())
            for topic, tp in ((contract.TARGET, Target), (contract.ROBOT_STATE, RobotState),
                              (contract.NOTES, NoteArray))}
    for topic in pubs:
        ros.wait_for_subscriber(topic)
    ros.wait_for_publisher(contract.NOTE_RESULT)

    def summary() -> dict:
        reply = ros.call(Summary, 'summary')
        assert reply.success, reply.message
        return json.loads(reply.json)

    stream = _stream()
    # The note chart goes first and is waited for, as the trajectory node's latched chart
    # is in a live session; the burst that follows covers 4.5 s of stamps in a few
    # milliseconds, and a chart that arrived after 0.5 s of them would (rightly) be late.
    pubs[contract.NOTES].publish(next(msg for topic, msg in stream if topic == contract.NOTES))
    ros.spin_until(lambda: summary()['input']['received'].get('notes', 0) == 1,
                   timeouts.MESSAGE, 'the metrics node to receive the note chart')
    for topic, msg in stream:
        if topic != contract.NOTES:
            pubs[topic].publish(msg)
    # Every topic must be in before the summary is compared: a summary taken when the last
    # states are in but their targets are not would (rightly) score them differently.
    expected_counts = {key: sum(1 for topic, _ in stream if topic == name)
                       for key, name in (('robot_state', contract.ROBOT_STATE),
                                         ('target', contract.TARGET),
                                         ('notes', contract.NOTES))}

    live: dict = {}

    def all_received() -> bool:
        live.update(summary())
        received = live['input']['received']
        return all(received.get(key, 0) == n for key, n in expected_counts.items())

    ros.spin_until(all_received, timeouts.NODE_START, 'the metrics node to receive every message')
    assert live['input']['late'] == 0, live['input']
    offline = SessionAnalyzer(judge_config=JudgeConfig(isometric_max=(30.0, 30.0)))
    offline.feed_all((topic, 0.0, msg) for topic, msg in stream)
    expected = offline.summary()
    assert live['trials'] == expected['trials']
    assert live['session'] == expected['session']
    assert live['notes'] == expected['notes']
    assert [n['hit'] for n in live['notes']] == [True, False, False]
    assert live['session']['metrics']['success_rate'] == 0.5
    # The two played notes and the blocked one were published as they were judged (the
    # third closes only when the stream moves 0.5 s past it, which it does).
    ros.spin_until(lambda: len(results) >= 3, timeouts.MESSAGE, 'three note results')
    assert [r.id for r in results] == [0, 1, 2]
    assert [r.hit for r in results] == [True, False, False]
    assert math.isclose(results[2].effort, 12.0 / 30.0)
    assert results[1].success_rate == 0.5 and results[1].count == 2
    scopes = {m.scope for m in metrics}
    assert Metrics.SCOPE_NOTE in scopes and Metrics.SCOPE_CYCLE in scopes
    assert proc.stop() == 0, proc.log()
