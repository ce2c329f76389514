"""A short lock-step elbow session (sim, supervisor, trajectory, controller, metrics,
recorder): the live summary of metrics_node equals rehab-analyze on the recorded bag."""

from __future__ import annotations

import io
import json
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import Trigger

from rehab_interfaces.msg import Metrics, SessionState
from rehab_interfaces.srv import Summary
from rehab_metrics.cli import analyze
from rehab_metrics.core.bag import BagReader
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient
from tests.support.session_steps import start_when_ready, wait_done

RECORDER_STOP = '/recorder/stop'
TOPICS = (contract.ROBOT_STATE, contract.TARGET, contract.SUPERVISOR_STATE,
          contract.CONTROLLER_STATUS)


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_live_summary_equals_offline_analysis(graph: Graph, ros: RosClient,
                                              tmp_path: Path) -> None:
    bag = tmp_path / 'session' / 'bag' / 'trial1'
    robot = 'elbow'
    graph.start('sim_node', name='sim', params={'robot': robot, 'patient': 'healthy',
                                                'mode': 'lockstep'})
    graph.start('supervisor_node', name='supervisor',
                params={'robot': robot, 'use_sim_time': True})
    graph.start('trajectory_node', name='trajectory',
                params={'robot': robot, 'kind': 'sinusoid', 'amplitude': [1.5],
                        'completion_time': 3.0})
    graph.start('controller_node', name='controller',
                params={'robot': robot, 'controller': 'free_regressor'})
    graph.start('metrics_node', name='metrics', params={'use_sim_time': True})
    graph.start('recorder_node', name='recorder',
                params={'output': str(bag), 'fsync': False, 'discovery_period': 0.1})
    states = ros.collector(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    periodic = ros.collector(Metrics, contract.METRICS, contract.status_qos(100))

    def recorder_subscribed() -> bool:
        return all(any(i.node_name == 'recorder'
                       for i in ros.node.get_subscriptions_info_by_topic('/' + t))
                   for t in TOPICS)

    ros.spin_until(recorder_subscribed, timeouts.NODE_START, 'the recorder subscriptions')
    # Equality needs both observers to get every stream from before the trial on: a
    # subscription that exists has not always matched its publisher yet (once in CI the
    # metrics node's effort_command reader matched mid-trial). The controller answers every
    # state from tick 0, so both must have counted each per-tick stream and the status.
    streams = {'robot_state': contract.ROBOT_STATE, 'target': contract.TARGET,
               'effort_command': contract.EFFORT_COMMAND, 'status': contract.CONTROLLER_STATUS}
    recorded: dict[str, int] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key.endswith('/received'):
                    recorded[kv.key[:-len('/received')]] = int(kv.value)
    ros.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diagnostics, 10)

    def observers_receive_every_stream() -> bool:
        reply = ros.call(Summary, 'summary')
        got = json.loads(reply.json)['input']['received'] if reply.success else {}
        return (all(got.get(k, 0) > 0 for k in streams)
                and all(recorded.get('/' + t, 0) > 0 for t in streams.values()))
    ros.spin_until(observers_receive_every_stream, timeouts.NODE_START,
                   'the metrics node and the recorder to receive every stream')
    start_when_ready(ros, states, SessionState.MODE_PASSIVE, 'metrics-live', 'p7')
    wait_done(ros, states)
    done_at = _stamp_s(states[-1])

    live: dict = {}

    def caught_up() -> bool:
        reply = ros.call(Summary, 'summary')
        assert reply.success, reply.message
        live.clear()
        live.update(json.loads(reply.json))
        return (live['time']['last'] or 0.0) >= done_at + 1.0

    ros.spin_until(caught_up, timeouts.SESSION, 'the metrics node to pass the session end')
    # The recorder's own stop: trajectory_node serves a Trigger `/stop` as well, and an
    # answer from it (issue #6) came before the recorder had finished writing the bag.
    stop = ros.call(Trigger, RECORDER_STOP, Trigger.Request())
    assert stop.success and stop.message.startswith(f'closed {bag}:'), stop.message
    assert ros.node.count_services(RECORDER_STOP) == 1

    # Equality needs the same messages on both sides: first check the recording is gap-free
    # (a failure here is a recording loss, not a metrics difference).
    ticks = sorted(m.msg.tick for m in BagReader(bag).messages(['/' + contract.ROBOT_STATE]))
    gaps = [(a, b) for a, b in zip(ticks, ticks[1:], strict=False) if b - a > 1]
    assert not gaps, f'the bag lost robot_state ticks (recorder / bag writer): {gaps[:5]}'
    # ... and so is controller/status (50 Hz) inside the trial (before it, the recorder may
    # have joined the topic late: the analyzer pairs no trial sample with an earlier status).
    status = sorted(_stamp_s(m.msg) for m in BagReader(bag).messages(
        ['/' + contract.CONTROLLER_STATUS]))
    trial = live['trials'][0]
    inside = [t for t in status if trial['start'] <= t <= trial['end']]
    assert inside and inside[0] - trial['start'] < 0.03, (trial['start'], status[:3])
    holes = [(a, b) for a, b in zip(inside, inside[1:], strict=False) if b - a > 0.03]
    assert not holes, f'the bag lost controller/status messages in the trial: {holes[:5]}'
    assert live['input']['late'] == 0, \
        f'the metrics node got events after their analysis window (DDS delivery): {live["input"]}'
    assert live['input']['missing_ticks'] == 0, \
        f'the metrics node lost robot_state ticks (DDS delivery under load): {live["input"]}'
    assert analyze.main([str(tmp_path / 'session'), '--quiet']) == 0
    offline = json.loads((tmp_path / 'session' / 'metrics.json').read_text())
    # rehab-analyze decodes the recorded bytes in bulk; one message at a time gives the same
    single = analyze.analyze_bag(bag, progress=False, notices=io.StringIO(), bulk=False)
    assert json.dumps(single['trials']) == json.dumps(offline['trials'])
    assert json.dumps(single['session']) == json.dumps(offline['session'])
    assert offline['source']['complete']
    assert len(live['trials']) == 1 and live['trials'][0]['metrics']['samples'] > 2000
    for lt, ot in zip(live['trials'], offline['trials'], strict=True):
        diff = {k: (v, ot['metrics'].get(k)) for k, v in lt['metrics'].items()
                if ot['metrics'].get(k) != v}
        assert not diff, (f'live input {live["input"]}, bag input {offline["input"]}, '
                          f'differences {diff}')
    assert live['trials'] == offline['trials']
    assert live['session'] == offline['session']
    assert live['subject_id'] == offline['subject_id'] == 'p7'
    m = live['trials'][0]['metrics']
    # The robot leads a healthy passive arm: P close to 1, error of a few degrees at most.
    assert 0.9 < m['motor_function_index.elbow'] <= 1.0 + 1e-9
    assert m['position_error_max_deg.elbow'] < 6.0
    # PERIODIC snapshots come from a 1 s timer on the sim clock; the clock keeps running
    # after DONE (the controller still answers), so wait for one instead of assuming it
    # already came while the session ran on a loaded machine.
    ros.spin_until(lambda: any(p.scope == Metrics.SCOPE_PERIODIC for p in periodic),
                   timeouts.MESSAGE, 'a PERIODIC metrics message')
