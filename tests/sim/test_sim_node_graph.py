"""sim_node over DDS: start-up errors, lock-step determinism, watchdog, bad commands, e-stop,
services. Lock-step sim time throughout except the real-time watchdog test."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from rehab_interfaces.msg import EffortCommand, RobotState, SessionState
from rehab_interfaces.srv import SetPatient
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

pytestmark = pytest.mark.graph

ECHO = str(Path(__file__).resolve().parents[1] / 'support' / 'echo_node.py')
STATUS_WATCHDOG, STATUS_LIMIT, STATUS_ESTOP = 1, 2, 4
STATUS_REJECTED, STATUS_FAULT, STATUS_MISS = 8, 16, 32


@pytest.mark.parametrize('params,needle', [
    ({'robot': 'no_such_robot'}, 'valid robots: elbow, finger, lowerlimb, parallel4, '
                                 'planar_arm, rehabroby'),
    ({'patient': 'no_such_patient'}, 'healthy'),
    ({'mode': 'warp'}, 'valid: lockstep, realtime'),
    ({'robot': 'elbow', 'thigh': 0.4}, "'thigh' does not apply to robot 'elbow'"),
])
def test_bad_parameters_exit_2_with_the_valid_names(graph: Graph, params: dict[str, Any],
                                                    needle: str) -> None:
    proc = graph.start('sim_node', name='sim', params=params)
    proc.popen.wait(timeouts.NODE_START)
    assert proc.popen.returncode == 2, proc.log()
    assert needle in proc.log()


def _states_until(ros: RosClient, states: list[RobotState], tick: int) -> dict[int, RobotState]:
    ros.spin_until(lambda: any(s.tick >= tick for s in states), timeouts.SESSION,
                   f'robot_state tick {tick}')
    return {s.tick: s for s in states}


def _run_lockstep_session(graph: Graph, ros: RosClient, n: int) -> list[tuple[Any, ...]]:
    sim = graph.start('sim_node', name='sim', params={
        'robot': 'finger', 'patient': 'moderate', 'patient_seed': 11, 'force_noise': 0.02,
        'noise_seed': 5, 'mode': 'lockstep', 'lockstep_timeout': 5.0,
        # quoted: rcl parses -p values as YAML, the spec must arrive as one string
        'disturbance': "'[{type: sinusoid, joint: index, amplitude: 0.5, frequency: 2.0}]'"})
    states = ros.collector(RobotState, contract.ROBOT_STATE, contract.control_qos(1000))
    ros.wait_for_publisher(contract.ROBOT_STATE)
    echo = graph.start(ECHO, name='echo')
    by_tick = _states_until(ros, states, n)
    echo.stop()
    assert sim.stop() == 0
    assert all(t in by_tick for t in range(n + 1))
    assert all(by_tick[t].deadline_misses == 0 for t in range(n + 1))
    return [(tuple(s.position), tuple(s.velocity), tuple(s.effort), tuple(s.interaction),
              tuple(s.patient_effort), s.header.stamp.sec, s.header.stamp.nanosec)
            for s in (by_tick[t] for t in range(n + 1))]


def test_lockstep_over_dds_is_bit_identical(graph: Graph, ros: RosClient) -> None:
    a = _run_lockstep_session(graph, ros, 150)
    ros2 = RosClient(graph.domain_id, 'test_client_2')
    try:
        b = _run_lockstep_session(graph, ros2, 150)
    finally:
        ros2.close()
    assert a == b
    assert a[150][5:] == (0, 150_000_000)           # stamp = tick * 1 ms exactly
    assert any(row[0] != a[0][0] for row in a)      # it moved


def test_clock_in_lockstep(graph: Graph, ros: RosClient) -> None:
    graph.start('sim_node', name='sim', params={'robot': 'lowerlimb', 'patient': 'none',
                                                'wait_for_controller': False})
    clocks = ros.collect(Clock, contract.CLOCK, 20, qos=contract.clock_qos())
    ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert all(b > a for a, b in zip(ns, ns[1:], strict=False))
    assert all(v % 2_000_000 == 0 for v in ns)  # 500 Hz lower limb


class _Answerer:
    """Answers robot_state from the test process; ``policy(state) -> command | None``."""

    def __init__(self, ros: RosClient, policy: Any) -> None:
        self.pub = ros.node.create_publisher(EffortCommand, contract.EFFORT_COMMAND,
                                             contract.control_qos())
        self.states: list[RobotState] = []
        self.policy = policy
        ros.node.create_subscription(RobotState, contract.ROBOT_STATE, self._on,
                                     contract.control_qos(1000))

    def _on(self, msg: RobotState) -> None:
        self.states.append(msg)
        cmd = self.policy(msg)
        if cmd is not None:
            self.pub.publish(cmd)


def _command(state: RobotState, effort: list[float], names: list[str] | None = None,
             tick: int | None = None) -> EffortCommand:
    cmd = EffortCommand()
    cmd.header = state.header
    cmd.tick = state.tick if tick is None else tick
    cmd.name = list(state.name) if names is None else names
    cmd.effort = effort
    return cmd


def test_bad_commands_rejected_counted_and_never_applied(graph: Graph, ros: RosClient) -> None:
    bad = {
        20: lambda s: _command(s, [0.9], names=['shoulder']),
        40: lambda s: _command(s, [0.9, 0.9]),
        60: lambda s: _command(s, [math.nan]),
        80: lambda s: _command(s, [math.inf]),
        100: lambda s: _command(s, [0.9], tick=s.tick + 5),  # from the future
    }

    def policy(s: RobotState) -> EffortCommand:
        make = bad.get(s.tick)
        return make(s) if make else _command(s, [0.1])

    answer = _Answerer(ros, policy)
    graph.start('sim_node', name='sim', params={
        'robot': 'elbow', 'patient': 'none', 'initial_position': [1.0],
        'lockstep_timeout': 2.0})
    by_tick = _states_until(ros, answer.states, 130)
    for i, tick in enumerate(sorted(bad), start=1):
        after = by_tick[tick + 1]
        assert after.commands_rejected == i, tick
        assert after.status & STATUS_REJECTED, tick
        # safe damping -b q' (b = 0.5 * 1.2 / 4), never the bad 0.9 nor the old 0.1
        assert after.effort[0] * after.velocity[0] <= 0.0, tick
        assert abs(after.effort[0]) <= 0.15 * abs(after.velocity[0]) * 1.2 + 1e-3, tick
        assert not by_tick[tick + 2].status & STATUS_REJECTED     # next good one accepted
        assert by_tick[tick + 2].effort[0] == pytest.approx(0.1)
    assert by_tick[130].commands_rejected == len(bad)
    assert all(abs(s.effort[0]) <= 1.2 for s in answer.states)


def test_lockstep_miss_then_watchdog_within_the_configured_time(graph: Graph,
                                                                ros: RosClient) -> None:
    stop_at = 30

    def policy(s: RobotState) -> EffortCommand | None:
        return _command(s, [0.4, 0.4]) if s.tick < stop_at else None

    answer = _Answerer(ros, policy)
    graph.start('sim_node', name='sim', params={
        'robot': 'finger', 'patient': 'none', 'watchdog_timeout': 0.01,
        'lockstep_timeout': 0.02})
    by_tick = _states_until(ros, answer.states, stop_at + 20)
    assert not by_tick[stop_at].status & STATUS_WATCHDOG
    assert by_tick[stop_at + 1].status & STATUS_MISS      # answer to stop_at never came
    first = min(t for t in by_tick if t > stop_at and by_tick[t].status & STATUS_WATCHDOG)
    # last command answered tick stop_at - 1; 10 ms at 1 kHz later the watchdog holds
    assert first - (stop_at - 1) == pytest.approx(11, abs=1)
    assert by_tick[first].watchdog_trips == 1
    s = by_tick[first + 5]
    assert all(e * v <= 0.0 for e, v in zip(s.effort, s.velocity, strict=True))
    assert s.deadline_misses >= 5


def test_realtime_watchdog_trips_in_wall_time(graph: Graph, ros: RosClient) -> None:
    sending = [True]

    def policy(s: RobotState) -> EffortCommand | None:
        return _command(s, [0.3]) if sending[0] else None

    answer = _Answerer(ros, policy)
    graph.start('sim_node', name='sim', params={
        'robot': 'elbow', 'patient': 'none', 'mode': 'realtime', 'watchdog_timeout': 0.05,
        'initial_position': [1.0]})
    ros.spin_until(lambda: any(s.effort and s.effort[0] == pytest.approx(0.3)
                               for s in answer.states[-20:]), timeouts.NODE_START,
                   'commanded effort applied')
    sending[0] = False
    n0 = len(answer.states)
    last_cmd_stamp = answer.states[-1].header.stamp
    ros.spin_until(lambda: any(s.status & STATUS_WATCHDOG for s in answer.states[n0:]),
                   timeouts.MESSAGE, 'STATUS_WATCHDOG')
    trip = next(s for s in answer.states[n0:] if s.status & STATUS_WATCHDOG)
    dt = (trip.header.stamp.sec - last_cmd_stamp.sec) + \
        (trip.header.stamp.nanosec - last_cmd_stamp.nanosec) * 1e-9
    assert dt <= 0.05 + 0.02          # the configured time plus the answer latency
    assert abs(trip.effort[0]) < 0.3


def test_estop_from_supervisor_forces_safe_torque(graph: Graph, ros: RosClient) -> None:
    answer = _Answerer(ros, lambda s: _command(s, [0.8]))
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.latched_qos())
    graph.start('sim_node', name='sim', params={'robot': 'elbow', 'patient': 'none',
                                                'initial_position': [1.0]})
    _states_until(ros, answer.states, 10)
    sup.publish(SessionState(state=SessionState.STATE_ESTOP))
    ros.spin_until(lambda: any(s.status & STATUS_ESTOP for s in answer.states),
                   timeouts.MESSAGE, 'STATUS_ESTOP')
    first = next(s for s in answer.states if s.status & STATUS_ESTOP)
    _states_until(ros, answer.states, first.tick + 5)
    assert all(abs(s.effort[0]) < 0.1 for s in answer.states if s.tick > first.tick)
    sup.publish(SessionState(state=SessionState.STATE_RUNNING))
    ros.spin_until(lambda: answer.states[-1].effort[0] == pytest.approx(0.8),
                   timeouts.MESSAGE, 'effort restored after e-stop release')


def test_reset_and_set_patient_services(graph: Graph, ros: RosClient) -> None:
    answer = _Answerer(ros, lambda s: _command(s, [0.0]))
    graph.start('sim_node', name='sim', params={'robot': 'elbow', 'patient': 'relaxed'})
    _states_until(ros, answer.states, 50)
    res = ros.call(SetPatient, 'set_patient', SetPatient.Request(profile='no_such'))
    assert not res.success and 'healthy' in res.message
    res = ros.call(SetPatient, 'set_patient', SetPatient.Request(
        profile='healthy', seed=3, overrides_yaml='strength: 0.5'))
    assert res.success, res.message
    res = ros.call(Trigger, 'reset')
    assert res.success
    n0 = len(answer.states)
    ros.spin_until(lambda: any(s.tick == 5 for s in answer.states[n0:]), timeouts.MESSAGE,
                   'ticks after reset')
    assert min(s.tick for s in answer.states[n0:]) == 0
