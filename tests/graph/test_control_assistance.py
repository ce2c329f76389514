"""Seed 002's assistance counting with sim_node's virtual patient (lock-step).

Active-assisted therapy on the elbow robot: the as-needed controller (seed 000's
impedance + free-regressor law, compliant around the target) runs, the patient moves the
elbow along the rehabilitation sinusoid; every 2 s the supervisor compares the deviation
with epsilon = 1.5 deg and assists by position control when it is exceeded. A relaxed
patient falls behind and needs more assistance than a healthy one.

``slow`` (make test-all): two graph sessions, 40-80 s of CI; the same comparison through the
in-process loop (the same cores in the station's tick order) is in CI:
tests/bringup/test_assistance_inprocess.py.
"""

from __future__ import annotations

import pytest

from rehab_interfaces.msg import SessionState
from rehab_interfaces.srv import StartSession
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

ROBOT = 'elbow'


def assistances(graph: Graph, ros: RosClient, patient: str) -> SessionState:
    graph.start('sim_node', name='sim', params={'robot': ROBOT, 'patient': patient,
                                                'mode': 'lockstep'})
    graph.start('supervisor_node', name='supervisor',
                params={'robot': ROBOT, 'use_sim_time': True})
    graph.start('trajectory_node', name='trajectory',
                params={'robot': ROBOT, 'kind': 'sinusoid', 'amplitude': [1.5],
                        'completion_time': 8.0})
    graph.start('controller_node', name='controller',
                params={'robot': ROBOT, 'controller': 'free_regressor', 'use_sim_time': True,
                        # stiff position control while assisting: full effort at 3 deg
                        'modes.assist_error': [0.05]})
    states = ros.collector(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    ros.spin_until(lambda: bool(states) and states[-1].state == SessionState.STATE_READY,
                   timeouts.NODE_START, 'READY')
    res = ros.call(StartSession, 'start_session', StartSession.Request(
        session_id=patient, mode=SessionState.MODE_ACTIVE_ASSIST, trial=1))
    assert res.success, res.message
    ros.spin_until(lambda: states[-1].state in (SessionState.STATE_DONE,
                                                SessionState.STATE_ESTOP),
                   timeouts.SESSION, 'the end of the session')
    final = states[-1]
    assert final.state == SessionState.STATE_DONE, final.reason
    codes = graph.stop_all()
    assert all(c == 0 for c in codes.values()), codes
    return final


@pytest.mark.slow
def test_relaxed_patient_needs_more_assistance_than_healthy(graph: Graph, ros: RosClient
                                                            ) -> None:
    relaxed = assistances(graph, ros, 'relaxed')
    healthy = assistances(graph, ros, 'healthy')
    print(f'\nassistances relaxed {relaxed.assistance_count} ({relaxed.assistance_time:.2f} s)'
          f', healthy {healthy.assistance_count} ({healthy.assistance_time:.2f} s)')
    assert relaxed.assistance_count >= 1
    assert relaxed.assistance_count >= healthy.assistance_count
    # More assistance: more entries, or - when the elbow's 1.2 N*m motor cannot bring the
    # fully relaxed arm back within epsilon and the assistance lasts to the end - a much
    # longer one (the plant test in test_control_supervisor.py checks the counts alone).
    assert (relaxed.assistance_count > healthy.assistance_count
            or relaxed.assistance_time > 2.0 * healthy.assistance_time)
