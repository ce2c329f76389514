"""The in-process fast path (rehab_control fastpath_node) against the two-process shape.

The same lock-step session - seed 000's sinusoid on the elbow with a healthy virtual
patient, free-regressor adaptive impedance in passive mode - runs once with sim_node and
controller_node as separate processes and once with the controller hosted in the sim's
loop. Both must track the trajectory within the same bound and give (almost) the same error,
the fast path must answer every tick exactly once without a lock-step miss, and the rest of
the graph (supervisor, e-stop) must see the hosted controller like a separate one.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import Trigger

from rehab_interfaces.msg import ControllerStatus, EffortCommand, RobotState, SessionState
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient
from tests.support.session_steps import start_when_ready, wait_done

ROBOT = 'elbow'
SIM = {'robot': ROBOT, 'patient': 'healthy', 'mode': 'lockstep', 'use_sim_time': False}
CTRL = {'robot': ROBOT, 'controller': 'free_regressor', 'use_sim_time': True}
TRAJ = {'robot': ROBOT, 'kind': 'sinusoid', 'amplitude': [1.5], 'completion_time': 3.0,
        'use_sim_time': True}
SUP = {'robot': ROBOT, 'use_sim_time': True}


def start_graph(graph: Graph, tmp_path: Path, fastpath: bool) -> None:
    if fastpath:
        # One process, two nodes: node-addressed parameters (use_sim_time differs).
        params = tmp_path / 'fastpath.params.yaml'
        params.write_text(yaml.safe_dump({'/**/sim': {'ros__parameters': SIM},
                                          '/**/controller': {'ros__parameters': CTRL}}))
        graph.start('fastpath_node', ros_args=['--params-file', str(params)])
    else:
        graph.start('sim_node', name='sim', params=SIM)
        graph.start('controller_node', name='controller', params=CTRL)
    graph.start('supervisor_node', name='supervisor', params=SUP)
    graph.start('trajectory_node', name='trajectory', params=TRAJ)


def run(graph: Graph, ros: RosClient, tmp_path: Path, fastpath: bool) -> dict[str, Any]:
    states = ros.collector(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    status = ros.collector(ControllerStatus, contract.CONTROLLER_STATUS, 1000)
    commands = ros.collector(EffortCommand, contract.EFFORT_COMMAND, 10_000)
    robot = ros.collector(RobotState, contract.ROBOT_STATE, 10_000)
    diagnostics = ros.collector(DiagnosticArray, contract.DIAGNOSTICS, 10)
    start_graph(graph, tmp_path, fastpath)
    start_when_ready(ros, states, SessionState.MODE_PASSIVE, 'fastpath')
    wait_done(ros, states)
    # Tracking error from the controller's own reports (50 Hz on the robot clock; best
    # effort, so a loaded test process may miss some: the test readers cannot hold up a
    # lock-step graph that runs faster than real time).
    running = [m for m in status if m.state == SessionState.STATE_RUNNING]
    assert len(running) > 50, len(running)
    return {'error': max(abs(m.error[0]) for m in running), 'commands': commands,
            'robot': robot, 'diagnostics': diagnostics, 'states': states}


@pytest.mark.slow   # the non-default shape (--shape fastpath): 30-43 s of CI, make test-all
def test_fastpath_tracks_like_the_two_process_loop(graph: Graph, ros: RosClient,
                                                   tmp_path: Path) -> None:
    fast = run(graph, ros, tmp_path, fastpath=True)
    # Every state tick answered by exactly one command of that tick (the test's readers
    # are reliable with deep histories; lock-step waits for nobody but the trajectory).
    # No tick answered twice (among the commands this reader received), and the sim saw
    # no lock-step miss and no rejected command: every tick had its one command.
    ticks = [int(c.tick) for c in fast['commands']]
    assert len(ticks) == len(set(ticks)), 'a tick was answered twice'
    values = {kv.key: kv.value for d in fast['diagnostics'] for st in d.status
              for kv in st.values}
    assert values.get('lockstep_misses') == '0', values
    assert values.get('rejected_commands') == '0', values
    graph.stop_all()

    # The same session in the two-process shape, on a fresh graph (same domain).
    slow = run(graph, ros, tmp_path, fastpath=False)
    for r in (fast, slow):
        assert r['error'] < math.radians(6.0), math.degrees(r['error'])
    assert abs(fast['error'] - slow['error']) < math.radians(0.5), (
        math.degrees(fast['error']), math.degrees(slow['error']))


def test_fastpath_obeys_the_estop(graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    states = ros.collector(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    commands = ros.collector(EffortCommand, contract.EFFORT_COMMAND, 10_000)
    start_graph(graph, tmp_path, fastpath=True)
    start_when_ready(ros, states, SessionState.MODE_PASSIVE, 'fastpath')
    ros.spin_until(lambda: any(c.state == SessionState.STATE_RUNNING
                               and np.any(np.abs(c.effort) > 0) for c in commands),
                   timeouts.MESSAGE, 'a non-zero command while RUNNING')
    assert ros.call(Trigger, 'estop').success
    ros.spin_until(lambda: commands[-1].state == SessionState.STATE_ESTOP,
                   timeouts.MESSAGE, 'a command in ESTOP')
    n = len(commands)
    ros.spin_until(lambda: len(commands) >= n + 50, timeouts.MESSAGE, '50 more commands')
    assert all(c.state == SessionState.STATE_ESTOP and not np.any(c.effort)
               for c in commands[n - 1:]), 'effort after the e-stop'
