"""Supervisor, controller and trajectory nodes against a test-side lock-step plant.

Seed 002's deviation logic end to end: a relaxed patient falls behind the target, the
supervisor enters ASSISTING at a periodic check, the PD position loop brings the limb back
within epsilon, the supervisor returns to RUNNING and counts the assistance; a patient who
follows needs fewer assistances.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import Trigger
from test_control_plant import LockstepPlant

from rehab_interfaces.msg import SessionState
from rehab_interfaces.srv import SetMode, StartSession
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

RATE = 1000.0
SUP = {'robot': 'elbow', 'use_sim_time': True, 'check_period': 0.5, 'blend_time': 0.1,
       'min_assist_time': 0.1}
TRAJ = {'robot': 'elbow', 'kind': 'sinusoid', 'amplitude': [0.6], 'completion_time': 3.0}


def start_graph(graph: Graph, ros: RosClient, controller: str = 'transparent',
                ctrl_params: dict[str, Any] | None = None) -> list[SessionState]:
    graph.start('supervisor_node', name='supervisor', params=SUP)
    graph.start('controller_node', name='controller',
                params={'robot': 'elbow', 'controller': controller, 'use_sim_time': True,
                        'modes.blend_time': 0.1, **(ctrl_params or {})})
    graph.start('trajectory_node', name='trajectory', params=TRAJ)
    states = ros.collector(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    for topic in (contract.EFFORT_COMMAND, contract.TARGET):
        ros.wait_for_publisher(topic)
    ros.wait_for_subscriber(contract.ROBOT_STATE)
    ros.spin_until(lambda: ros.node.count_subscribers(contract.ROBOT_STATE) >= 3,
                   timeouts.NODE_START, 'three robot_state subscribers')
    return states


def run_until_ready(plant: LockstepPlant, ros: RosClient, states: list[SessionState]) -> None:
    plant.wait_target = True
    deadline = plant.tick + int(20.0 * RATE)
    while not (states and states[-1].state == SessionState.STATE_READY):
        plant.step()
        assert plant.tick < deadline, f'never READY: {[s.reason for s in states[-3:]]}'


def start_session(ros: RosClient, mode: int) -> None:
    res = ros.call(StartSession, 'start_session',
                   StartSession.Request(session_id='t', protocol='test', subject_id='s1',
                                        mode=mode, trial=1))
    assert res.success, res.message


def session(graph: Graph, ros: RosClient, patient_kp: float, patient_kd: float
            ) -> tuple[LockstepPlant, list[SessionState]]:
    states = start_graph(graph, ros)
    plant = LockstepPlant(ros, ['elbow'], RATE, start=[0.2], patient_kp=patient_kp,
                          patient_kd=patient_kd)
    run_until_ready(plant, ros, states)
    start_session(ros, SessionState.MODE_ACTIVE_ASSIST)
    # Run past the end of the 3 s sinusoid, until the supervisor reports DONE.
    deadline = plant.tick + int(6.0 * RATE)
    while not states[-1].state == SessionState.STATE_DONE:
        plant.step()
        assert plant.tick < deadline, f'never DONE: {states[-1].reason}'
    return plant, states


def assistance_episodes(plant: LockstepPlant) -> list[tuple[float, float]]:
    eps, start = [], None
    for t, st in zip(plant.log.t, plant.log.state, strict=True):
        if st == SessionState.STATE_ASSISTING and start is None:
            start = t
        elif st != SessionState.STATE_ASSISTING and start is not None:
            eps.append((start, t))
            start = None
    return eps


def test_relaxed_patient_is_assisted_at_checks_and_returns(graph: Graph, ros: RosClient
                                                            ) -> None:
    plant, states = session(graph, ros, patient_kp=0.0, patient_kd=0.0)
    final = states[-1]
    # The first message of each run of ASSISTING is the transition (later ones are the
    # periodic re-publications).
    entries = [s for i, s in enumerate(states) if s.state == SessionState.STATE_ASSISTING
               and (i == 0 or states[i - 1].state != SessionState.STATE_ASSISTING)]
    assert len(entries) == final.assistance_count
    assert final.assistance_count >= 2, [s.reason for s in states]
    assert final.assistance_time > 0.0
    returns = [s for i, s in enumerate(states) if i and s.state == SessionState.STATE_RUNNING
               and states[i - 1].state == SessionState.STATE_ASSISTING]
    for s in entries:
        assert 'at the periodic check' in s.reason and s.deviation >= math.radians(1.5)
    assert returns and all('back below epsilon' in s.reason for s in returns)
    # Entries happen only at the periodic checks: whole periods (0.5 s of robot time) after
    # the start or after the return from the previous assistance (the SessionState stamp is
    # the robot_state stamp the supervisor judged).
    def stamp(m: SessionState) -> float:
        return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec

    start = next(s for s in states if s.state == SessionState.STATE_RUNNING)
    anchors = [stamp(start)] + [stamp(r) for r in returns]
    for s in entries:
        t = stamp(s)
        base = max(a for a in anchors if a < t)
        periods = (t - base) / 0.5
        assert periods > 0.99 and abs(periods - round(periods)) < 0.01, (t, base)
    episodes = assistance_episodes(plant)
    assert len(episodes) >= 2
    # Bumpless: the command never jumps by more than a small fraction of the limit.
    eff = np.array([e[0] for e in plant.log.effort])
    assert np.max(np.abs(np.diff(eff))) < 0.1 * 1.2
    # While assisting the deviation falls back below epsilon: at every return, the robot
    # state the supervisor judged (its stamp is the tick) is within epsilon in the plant's
    # own log. An assistance still running when the trajectory ends closes with DONE
    # instead (how often that happens depends on which states the supervisor sampled).
    for r in returns:
        k = int(round(stamp(r) * RATE))
        assert abs(plant.log.t[k] - k / RATE) < 1e-9
        dev = abs(plant.log.target[k][0] - plant.log.position[k][0])
        assert dev < math.radians(1.5) + 1e-3, (stamp(r), dev, r.deviation)
    assert len(episodes) >= len(returns)


def test_following_patient_needs_fewer_assistances(graph: Graph, ros: RosClient) -> None:
    plant, states = session(graph, ros, patient_kp=40.0, patient_kd=1.0)
    healthy = states[-1].assistance_count
    assert healthy <= 1, [s.reason for s in states]
    err = max(abs(t[0] - p[0]) for t, p in zip(plant.log.target, plant.log.position,
                                                strict=True))
    assert err < math.radians(3.0)


def test_services_refuse_illegal_requests_and_estop_latches(graph: Graph, ros: RosClient
                                                           ) -> None:
    states = start_graph(graph, ros)
    diagnostics = ros.collector(DiagnosticArray, contract.DIAGNOSTICS, 10)
    plant = LockstepPlant(ros, ['elbow'], RATE, start=[0.2])
    refused = ros.call(Trigger, 'stop_session')
    assert not refused.success and 'not allowed' in refused.message
    run_until_ready(plant, ros, states)
    bad = ros.call(SetMode, 'set_mode', SetMode.Request(mode=9))
    assert not bad.success and 'unknown mode 9' in bad.message
    start_session(ros, SessionState.MODE_ACTIVE_ASSIST)
    again = ros.call(StartSession, 'start_session', StartSession.Request(mode=1))
    assert not again.success and 'only from READY' in again.message
    plant.run(0.3)
    assert ros.call(Trigger, 'estop').success
    ros.spin_until(lambda: states[-1].state == SessionState.STATE_ESTOP, timeouts.MESSAGE,
                   'ESTOP')
    # The controller obeys at once: zero effort from the first command after it knows.
    cmd = plant.step()
    while cmd.state != SessionState.STATE_ESTOP:
        cmd = plant.step()
    for _ in range(20):
        assert plant.step().effort[0] == 0.0
    mode = ros.call(SetMode, 'set_mode', SetMode.Request(mode=2))
    assert not mode.success and 'latched' in mode.message
    # The limb is still moving after the sinusoid's start: reset refused until at rest.
    plant.qd[:] = 1.0
    plant.step()
    moving = ros.call(Trigger, 'reset')
    assert not moving.success and 'not at rest' in moving.message
    plant.qd[:] = 0.0
    plant.step()
    ok = ros.call(Trigger, 'reset')
    assert ok.success, ok.message
    run_until_ready(plant, ros, states)
    ros.spin_until(lambda: any(d.status and d.status[0].name.startswith('supervisor')
                               for d in diagnostics), timeouts.MESSAGE, '/diagnostics')
    values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
    assert values['time_model'] == 'lock-step' and 'assistance_count' in values
