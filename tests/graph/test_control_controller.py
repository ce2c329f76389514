"""controller_node alone against the test-side lock-step plant.

The test plays the supervisor (a latched SessionState) and the robot; there is no
trajectory node, so the controller tracks the current position (no target yet).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from std_srvs.srv import Trigger
from test_control_plant import LockstepPlant

from rehab_interfaces.msg import ControllerStatus, Note, NoteArray, NoteResult, SessionState
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient


def setup(graph: Graph, ros: RosClient, params: dict[str, object], robot: str = 'elbow',
          names: tuple[str, ...] = ('elbow',)) -> tuple[LockstepPlant, list[ControllerStatus],
                                                        object]:
    proc = graph.start('controller_node', name='controller',
                       params={'robot': robot, 'status_rate': 1000.0, **params})
    status = ros.collector(ControllerStatus, contract.CONTROLLER_STATUS, contract.status_qos())
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.latched_qos())
    ros.wait_for_subscriber(contract.ROBOT_STATE)
    ros.wait_for_publisher(contract.EFFORT_COMMAND)
    plant = LockstepPlant(ros, list(names), 1000.0, start=[0.05] * len(names),
                          robot=robot)
    sup.publish(SessionState(state=SessionState.STATE_RUNNING,
                             mode=SessionState.MODE_ACTIVE_ASSIST))
    ros.spin_until(lambda: plant.step().state == SessionState.STATE_RUNNING,
                   timeouts.MESSAGE, 'the controller obeying RUNNING')
    return plant, status, proc


def test_one_command_per_state_with_its_stamp_and_a_fault_zeroes_it(
        graph: Graph, ros: RosClient) -> None:
    plant, status, _ = setup(graph, ros, {'controller': 'rbf_aan'}, robot='finger',
                             names=('index', 'middle'))
    for _ in range(20):
        msg = plant.state_message()
        cmd = plant.step(msg)
        assert cmd.tick == msg.tick and cmd.header.stamp == msg.header.stamp
        assert list(cmd.name) == ['index', 'middle'] and cmd.controller == 'rbf_aan'
    assert not plant.commands  # exactly one answer per state
    # A malformed state (NaN) is answered with zero effort and counted, not latched.
    bad = plant.state_message()
    bad.position = [math.nan, 0.0]
    assert list(plant.step(bad).effort) == [0.0, 0.0]
    ros.spin_until(lambda: any('robot_state rejected' in s.fault_reason for s in status),
                   timeouts.MESSAGE, 'the rejection in controller/status')
    assert plant.step().state == SessionState.STATE_RUNNING
    # An absurd (finite) velocity drives the RBF adaptation to NaN: the controller faults,
    # commands zero effort from then on and reports it.
    plant.qd[:] = 1e300
    plant.step()
    plant.qd[:] = 0.0
    ros.spin_until(lambda: any(s.fault for s in status), timeouts.MESSAGE, 'a fault status')
    fault = next(s for s in status if s.fault)
    assert 'non-finite' in fault.fault_reason and fault.state == SessionState.STATE_FAULT
    for _ in range(10):
        cmd = plant.step()
        assert list(cmd.effort) == [0.0, 0.0] and cmd.state == SessionState.STATE_FAULT


def test_state_file_saved_at_shutdown_and_loaded_at_start(graph: Graph, ros: RosClient,
                                                          tmp_path: Path) -> None:
    path = tmp_path / 'patient.json'
    plant, status, proc = setup(graph, ros, {'controller': 'free_regressor',
                                             'state_file': str(path)})
    plant.run(0.3)
    last = plant.tick - 1
    assert proc.stop() == 0, proc.log()
    # The last command of a stopping controller is zero effort (for the last tick seen).
    ros.spin_until(lambda: last in plant.commands, timeouts.MESSAGE, 'the final command')
    assert plant.commands[last].effort[0] == 0.0
    data = json.loads(path.read_text())
    assert data['controller'] == 'free_regressor' and data['robot'] == 'elbow'
    assert set(data['state']) == {'I_hat', 'B_hat', 'G_hat'}
    # Load: a new controller starts from the saved estimates.
    data['state']['G_hat'] = [2.5]
    path.write_text(json.dumps(data))
    status.clear()
    plant2, _, _ = setup(graph, ros, {'controller': 'free_regressor', 'state_file': str(path)})
    ros.spin_until(lambda: plant2.step() is not None and 'G_hat' in status[-1].parameter_name,
                   timeouts.MESSAGE, 'a status with the estimates')
    params = dict(zip(status[-1].parameter_name, status[-1].parameter_value, strict=True))
    assert abs(params['G_hat'] - 2.5) < 0.01
    # A file for another controller is refused at start-up (exit 2).
    bad = graph.start('controller_node', params={'robot': 'elbow', 'controller': 'pid',
                                                 'state_file': str(path)})
    assert bad.popen.wait(timeouts.NODE_START) == 2
    assert "holds 'free_regressor'" in bad.log()


def test_note_results_adapt_and_blocked_notes_block(graph: Graph, ros: RosClient) -> None:
    plant, status, _ = setup(graph, ros, {'controller': 'success_rate_pd'}, robot='finger',
                             names=('index', 'middle'))
    res = ros.node.create_publisher(NoteResult, contract.NOTE_RESULT, contract.status_qos())
    notes = ros.node.create_publisher(NoteArray, contract.NOTES, contract.status_qos())
    ros.spin_until(lambda: res.get_subscription_count() > 0, timeouts.DISCOVERY, 'note_result')
    res.publish(NoteResult(id=1, lane=Note.LANE_INDEX, hit=False, blocked=False))
    res.publish(NoteResult(id=2, lane=7, hit=True))  # malformed lane: rejected, no crash

    def kp() -> float:
        plant.step()
        s = status[-1]
        return dict(zip(s.parameter_name, s.parameter_value, strict=True))['kp[0]']

    ros.spin_until(lambda: kp() == 100.0 + 3.0 * 5.0, timeouts.MESSAGE, 'kp raised by alpha rho')
    t = plant.tick * plant.dt
    notes.publish(NoteArray(lookahead=3.0, notes=[Note(id=3, time=t + 0.2, hold=0.2,
                                                       blocked=True)]))

    def blocked() -> float:
        plant.step()
        s = status[-1]
        return dict(zip(s.parameter_name, s.parameter_value, strict=True))['blocked']

    ros.spin_until(lambda: blocked() == 1.0, timeouts.MESSAGE, 'the blocked note active')
    reset = ros.call(Trigger, 'reset_adaptation')
    assert reset.success
    ros.spin_until(lambda: kp() == 100.0, timeouts.MESSAGE, 'kp back to kp_init')
    assert np.isfinite(status[-1].compute_time)
