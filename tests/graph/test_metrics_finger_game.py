"""The finger game over DDS in lock-step: trajectory notes -> metrics_node judges them ->
note_result -> the success-rate controller adapts its gains (seed 003 ch. 2)."""

from __future__ import annotations

import json
from pathlib import Path

from rehab_interfaces.msg import ControllerStatus, NoteResult, SessionState
from rehab_interfaces.srv import StartSession, Summary
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

SONG = """title: six notes
tempo: 60
notes:
  - {time: 1.5, lane: index, target: 0.05, hold: 0.0}
  - {time: 2.5, lane: middle, target: 0.07, hold: 0.0}
  - {time: 3.5, lane: index, target: 0.07, hold: 0.0}
  - {time: 4.5, lane: middle, target: 0.05, hold: 0.0}
  - {time: 5.5, lane: both, target: 0.06, hold: 0.0}
  - {time: 6.5, lane: index, target: 0.05, hold: 0.0}
"""


def test_notes_are_judged_live_and_adapt_the_controller(graph: Graph, ros: RosClient,
                                                        tmp_path: Path) -> None:
    song = tmp_path / 'song.yaml'
    song.write_text(SONG)
    robot = 'finger'
    graph.start('sim_node', name='sim', params={'robot': robot, 'patient': 'healthy',
                                                'mode': 'lockstep'})
    graph.start('supervisor_node', name='supervisor',
                params={'robot': robot, 'use_sim_time': True})
    graph.start('trajectory_node', name='trajectory',
                params={'robot': robot, 'kind': 'notes', 'song': str(song),
                        'blocked_fraction': 0.0})
    graph.start('controller_node', name='controller',
                params={'robot': robot, 'controller': 'success_rate_pd'})
    graph.start('metrics_node', name='metrics', params={'use_sim_time': True})
    states = ros.collector(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    results = ros.collector(NoteResult, contract.NOTE_RESULT, contract.status_qos(100))
    status = ros.collector(ControllerStatus, contract.CONTROLLER_STATUS, contract.status_qos())
    ros.wait_for_publisher(contract.NOTE_RESULT)
    ros.spin_until(lambda: bool(states) and states[-1].state == SessionState.STATE_READY,
                   timeouts.NODE_START, 'supervisor READY')
    res = ros.call(StartSession, 'start_session', StartSession.Request(
        session_id='game', protocol='test', subject_id='p3',
        mode=SessionState.MODE_ACTIVE_ASSIST, trial=1))
    assert res.success, res.message
    ros.spin_until(lambda: len(results) >= 6 or states[-1].state in (
        SessionState.STATE_ESTOP, SessionState.STATE_FAULT), timeouts.SESSION,
        'six note results')
    assert len(results) == 6, (states[-1].reason, [r.id for r in results])
    assert [r.id for r in results] == [0, 1, 2, 3, 4, 5]
    assert [r.count for r in results] == [1, 2, 3, 4, 5, 6]
    hits = [r.hit for r in results]
    print('hits', hits, 'position errors', [round(r.position_error, 4) for r in results],
          'timing', [round(r.timing_error, 3) for r in results])
    # A healthy virtual patient with PD assistance hits most notes: the note times and
    # the finger samples are on the same clock.
    assert sum(hits) >= 3, hits
    # success rate over the notes so far, as published
    for k, r in enumerate(results):
        assert abs(r.success_rate - sum(hits[:k + 1]) / (k + 1)) < 1e-12
    assert all(abs(r.timing_error) <= 0.25 for r in results if r.hit)
    reply = ros.call(Summary, 'summary')
    summary = json.loads(reply.json)
    assert [n['hit'] for n in summary['notes']] == hits
    # The controller consumed the results: its gains moved after the first note.
    def gains(st: ControllerStatus) -> list[float]:
        return [v for n, v in zip(st.parameter_name, st.parameter_value, strict=True)
                if n.startswith('kp')]
    ros.spin_until(lambda: len({tuple(gains(st)) for st in status}) > 1,
                   timeouts.SESSION, 'the controller gains to adapt')
