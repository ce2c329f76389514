"""Closed loop over DDS in lock-step: sim_node + supervisor + controller + trajectory nodes.

Each test runs one shortened exercise on a MuJoCo robot with a virtual patient and checks
that the trajectory is tracked within a stated bound, that the controller reports its
errors, and that the session ends in DONE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from rehab_interfaces.msg import ControllerStatus, SessionState
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient
from tests.support.session_steps import start_when_ready, wait_done


@dataclass
class Session:
    status: list[ControllerStatus]
    states: list[SessionState]

    def running(self) -> list[ControllerStatus]:
        return [s for s in self.status if s.state in (SessionState.STATE_RUNNING,
                                                      SessionState.STATE_ASSISTING)]

    def max_error(self) -> np.ndarray:
        return np.max(np.abs(np.array([s.error for s in self.running()])), axis=0)


def run_session(graph: Graph, ros: RosClient, robot: str, controller: str, patient: str,
                trajectory: dict[str, Any], mode: int, controller_params: dict[str, Any]
                | None = None, supervisor_params: dict[str, Any] | None = None,
                sim_params: dict[str, Any] | None = None,
                run_time: float = timeouts.SESSION) -> Session:
    """Start the graph, wait for READY, start a session, wait for DONE (bounded: lock-step
    runs as fast as the machine lets the loop; a loaded CI runner made a 4 s session take
    more than 30 s of wall time)."""
    graph.start('sim_node', name='sim', params={'robot': robot, 'patient': patient,
                                                'mode': 'lockstep', **(sim_params or {})})
    graph.start('supervisor_node', name='supervisor',
                params={'robot': robot, 'use_sim_time': True, **(supervisor_params or {})})
    graph.start('trajectory_node', name='trajectory', params={'robot': robot, **trajectory})
    graph.start('controller_node', name='controller',
                params={'robot': robot, 'controller': controller, 'use_sim_time': True,
                        **(controller_params or {})})
    states = ros.collector(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    status = ros.collector(ControllerStatus, contract.CONTROLLER_STATUS, contract.status_qos())
    start_when_ready(ros, states, mode, 'closed-loop')
    wait_done(ros, states, run_time)
    assert status, 'no controller/status received'
    return Session(status, states)


def test_elbow_free_regressor_tracks_the_sinusoid(graph: Graph, ros: RosClient) -> None:
    """Seed 000 sinusoid shortened (1.5 rad in 4 s instead of 2.09 rad in 20 s), healthy
    patient, passive mode (the robot leads; measured max error about 4 deg)."""
    s = run_session(graph, ros, 'elbow', 'free_regressor', 'healthy',
                    {'kind': 'sinusoid', 'amplitude': [1.5], 'completion_time': 4.0},
                    SessionState.MODE_PASSIVE)
    run = s.running()
    # 50 Hz status over >= 4 s of robot time is 200 messages; the status writer keeps a
    # short history (contract.status_qos, depth 10), so a test process that falls behind
    # a lock-step graph running faster than real time may miss some (CI: 141 of ~200, idle).
    assert len(run) > 50, len(run)
    # Errors are reported: target - position, and the adapted estimates.
    assert run[0].controller == 'free_regressor' and list(run[0].name) == ['elbow']
    names = set(run[-1].parameter_name)
    assert {'I_hat', 'B_hat', 'G_hat'} <= names
    err = s.max_error()
    assert err[0] < math.radians(6.0), f'max |error| {math.degrees(err[0]):.2f} deg'
    assert not any(st.fault for st in s.status)


@pytest.mark.slow   # in CI: the elbow above, and this controller in-process (protocols)
def test_rehabroby_admittance_dob_tracks_min_jerk(graph: Graph, ros: RosClient) -> None:
    """Seed 002: elbow (theta4) flexion by minimum jerk; flexion is negative on RehabRoby."""
    end = [0.0, 0.0, 0.0, -1.0, 0.0, 0.0]
    s = run_session(graph, ros, 'rehabroby', 'admittance_dob', 'healthy',
                    {'kind': 'min_jerk', 'end': end, 'duration': 3.0},
                    SessionState.MODE_PASSIVE,
                    controller_params={
                        # Table 4.1 per axis: M-bar, B_v, K_tr.
                        'gains.inertia': [17.0, 10.0, 48.0, 2.0, 30.0, 1.0],
                        'gains.viscous': [0.0139, 0.0379, 0.0029, 0.0139, 0.0014, 0.0011],
                        'gains.torque_constant': [3.96, 2.77, 16.0664, 1.98, 16.712, 2.59]})
    err = s.max_error()
    assert err[3] < math.radians(3.0), f'elbow max |error| {math.degrees(err[3]):.2f} deg'
    assert np.all(err < math.radians(3.0)), np.degrees(err)
    assert 'd_hat[3]' in s.running()[-1].parameter_name


@pytest.mark.slow   # in CI: the elbow above, and this controller in-process (protocols)
def test_lowerlimb_exp_impedance_tracks_a_knee_move(graph: Graph, ros: RosClient) -> None:
    """Seed 004: hip/knee/ankle moved by minimum jerk with controller B's law (relaxed)."""
    s = run_session(graph, ros, 'lowerlimb', 'exp_impedance', 'relaxed',
                    {'kind': 'min_jerk', 'end': [0.3, 0.8, 0.2], 'duration': 3.0},
                    SessionState.MODE_ACTIVE_ASSIST,
                    controller_params={'gains.max_error': [0.07, 0.05, 0.05]},
                    # Start seated with the shank hanging: zero effort before the session
                    # (IDLE/READY are transparent) must not let the leg fall.
                    sim_params={'initial_position': [0.0, 1.5, 0.0]})
    err = s.max_error()
    assert np.all(err < 0.1), err
    assert 'K1[1]' in s.running()[-1].parameter_name
