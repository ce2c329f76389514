"""Parameter validation of the control nodes: exit 2 at start-up, refusal at run time."""

from __future__ import annotations

from typing import Any

import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient


@pytest.mark.parametrize(('executable', 'params', 'message'), [
    ('controller_node', {'controller': 'nope'}, "unknown controller 'nope'"),
    ('controller_node', {'robot': 'hexapod'}, "unknown robot 'hexapod'"),
    ('controller_node', {'controller': 'free_regressor', 'gains.feedback_gain': [-1.0]},
     "'feedback_gain' = (-1.0,) is outside"),
    ('controller_node', {'controller': 'pid', 'gains.effort_limit': [5.0]},
     'exceeds the robot limits'),
    ('controller_node', {'controller': 'pid', 'modes.blend_time': 50.0}, 'blend_time'),
    ('supervisor_node', {'epsilon': -0.1}, 'epsilon'),
    ('supervisor_node', {'mode': 7}, 'mode 7 unknown'),
    ('trajectory_node', {'kind': 'spiral'}, "kind 'spiral' unknown"),
    ('trajectory_node', {'kind': 'min_jerk', 'end': [0.1, 0.2]}, 'end: expected 1 or 1'),
])
def test_invalid_start_up_parameters_exit_2(graph: Graph, executable: str,
                                            params: dict[str, Any], message: str) -> None:
    proc = graph.start(executable, params={'robot': 'elbow', **params})
    code = proc.popen.wait(timeouts.NODE_START)
    assert code == 2, proc.log()
    assert message in proc.log(), proc.log()


def double_array(name: str, values: list[float]) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                     double_array_value=values))


def set_params(ros: RosClient, *params: Parameter) -> list[Any]:
    res = ros.call(SetParameters, '/controller/set_parameters',
                   SetParameters.Request(parameters=list(params)),
                   resend_every=timeouts.SERVICE_RESEND)
    return list(res.results)


def get_array(ros: RosClient, name: str) -> list[float]:
    res = ros.call(GetParameters, '/controller/get_parameters',
                   GetParameters.Request(names=[name]), resend_every=timeouts.SERVICE_RESEND)
    return list(res.values[0].double_array_value)


def test_run_time_changes_validated_old_value_kept(graph: Graph, ros: RosClient) -> None:
    graph.start('controller_node', name='controller',
                params={'robot': 'elbow', 'controller': 'pid', 'gains.kp': [4.0]})
    bad = set_params(ros, double_array('gains.kp', [-5.0]))
    assert not bad[0].successful and "'kp'" in bad[0].reason and 'outside' in bad[0].reason
    assert get_array(ros, 'gains.kp') == [4.0]
    over = set_params(ros, double_array('gains.effort_limit', [5.0]))
    assert not over[0].successful and 'exceeds the robot limits' in over[0].reason
    good = set_params(ros, double_array('gains.kp', [6.0]))
    assert good[0].successful, good[0].reason
    assert get_array(ros, 'gains.kp') == [6.0]
    frozen = set_params(ros, Parameter(name='robot', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value='finger')))
    assert not frozen[0].successful
    assert frozen[0].reason == 'Trying to set a read-only parameter: robot.'
    modes = set_params(ros, double_array('modes.pd_kp', [-1.0]))
    assert not modes[0].successful


def double(name: str, value: float) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                     double_value=value))


def test_gains_stay_near_their_session_start_values_while_a_session_runs(
        graph: Graph, ros: RosClient) -> None:
    """Issue 15: feedback_gain 1e6 while RUNNING made the elbow buzz at +-1.2 N*m."""
    from test_control_plant import LockstepPlant

    from rehab_interfaces.msg import SessionState
    from rehab_sim import contract

    graph.start('controller_node', name='controller',
                params={'robot': 'elbow', 'controller': 'free_regressor',
                        'gains.feedback_gain': [100.0]})
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.latched_qos())
    ros.wait_for_subscriber(contract.ROBOT_STATE)
    ros.wait_for_publisher(contract.EFFORT_COMMAND)
    plant = LockstepPlant(ros, ['elbow'], 1000.0, start=[0.05], robot='elbow')

    def enter(state: int) -> None:
        sup.publish(SessionState(state=state, mode=SessionState.MODE_ACTIVE_ASSIST))
        ros.spin_until(lambda: plant.step().state == state, timeouts.MESSAGE,
                       f'the controller obeying state {state}')

    enter(SessionState.STATE_RUNNING)
    huge = set_params(ros, double_array('gains.feedback_gain', [1e6]))
    assert not huge[0].successful
    assert 'feedback_gain[0] = 1e+06 is 1e+04 x its value 100 at the start' in huge[0].reason
    assert get_array(ros, 'gains.feedback_gain') == [100.0]
    assert set_params(ros, double_array('gains.feedback_gain', [150.0]))[0].successful
    # bounded against the session's start, not the last value: no walking up in steps
    walk = set_params(ros, double_array('gains.feedback_gain', [250.0]))
    assert not walk[0].successful and 'x its value 100' in walk[0].reason
    zero = set_params(ros, double_array('gains.arm_weight_moment', [0.5]))   # from 0: no ratio
    assert not zero[0].successful and 'arm_weight_moment[0]' in zero[0].reason
    assert set_params(ros, double_array('gains.effort_limit', [0.3]))[0].successful  # less torque
    blend = set_params(ros, double('modes.blend_time', 5.0))
    assert not blend[0].successful and 'modes.blend_time' in blend[0].reason
    enter(SessionState.STATE_IDLE)   # between sessions any valid value again
    assert set_params(ros, double_array('gains.feedback_gain', [300.0]))[0].successful
    assert get_array(ros, 'gains.feedback_gain') == [300.0]


@pytest.mark.parametrize(('executable', 'name', 'param', 'value'), [
    ('supervisor_node', 'supervisor', 'epsilon', 0.5),
    ('supervisor_node', 'supervisor', 'position_margin', 0.5),
    ('trajectory_node', 'trajectory', 'completion_time', 3.0),
    ('sim_node', 'sim', 'watchdog_timeout', 5.0),
    ('controller_node', 'controller', 'target_timeout', 5.0),
])
def test_parameters_read_at_start_are_refused_at_run_time(
        graph: Graph, ros: RosClient, executable: str, name: str, param: str,
        value: float) -> None:
    """A parameter a node reads only at start is read-only: a run-time change is refused
    with its name (it used to be accepted and never applied), the old value kept."""
    graph.start(executable, name=name, params={'robot': 'elbow'})
    before = ros.call(GetParameters, f'/{name}/get_parameters',
                      GetParameters.Request(names=[param]),
                      resend_every=timeouts.SERVICE_RESEND).values[0].double_value
    res = ros.call(SetParameters, f'/{name}/set_parameters',
                   SetParameters.Request(parameters=[double(param, value)]),
                   resend_every=timeouts.SERVICE_RESEND).results[0]
    assert not res.successful and 'read-only' in res.reason and param in res.reason, res.reason
    after = ros.call(GetParameters, f'/{name}/get_parameters',
                     GetParameters.Request(names=[param]),
                     resend_every=timeouts.SERVICE_RESEND).values[0].double_value
    assert after == before != value
