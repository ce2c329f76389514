"""sim_node over DDS: start-up errors, lock-step determinism, watchdog, bad commands, e-stop,
services. Lock-step sim time throughout except the real-time watchdog test."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from rosgraph_msgs.msg import Clock

from rehab_interfaces.msg import RobotState
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

pytestmark = pytest.mark.graph

ECHO = str(Path(__file__).resolve().parents[1] / 'support' / 'echo_node.py')
STATUS_WATCHDOG, STATUS_LIMIT, STATUS_ESTOP = 1, 2, 4
STATUS_REJECTED, STATUS_FAULT, STATUS_MISS = 8, 16, 32


BAD = [
    ({'robot': 'no_such_robot'}, 'valid robots: elbow, finger, lowerlimb, parallel4, '
                                 'planar_arm, rehabroby'),
    ({'patient': 'no_such_patient'}, 'valid profiles: arm_healthy'),
    ({'mode': 'warp'}, 'valid: lockstep, realtime'),
    ({'robot': 'elbow', 'thigh': 0.4}, "'thigh' does not apply to robot 'elbow'"),
    ({'robot': 'lowerlimb', 'control_rate': 300.0}, 'integer multiple of physics_dt'),
]


def test_bad_parameters_exit_2_with_the_valid_names(graph: Graph) -> None:
    # all at once: each is a process start (rclpy + mujoco imports)
    procs = [(graph.start('sim_node', name=f'sim{i}', params=p), needle)
             for i, (p, needle) in enumerate(BAD)]
    for proc, needle in procs:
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
    a = _run_lockstep_session(graph, ros, 100)
    ros2 = RosClient(graph.domain_id, 'test_client_2')
    try:
        b = _run_lockstep_session(graph, ros2, 100)
    finally:
        ros2.close()
    assert a == b
    assert a[100][5:] == (0, 100_000_000)           # stamp = tick * 1 ms exactly
    assert any(row[0] != a[0][0] for row in a)      # it moved


def test_clock_in_lockstep(graph: Graph, ros: RosClient) -> None:
    # seed 004 records at 100 Hz: the lower limb's control_rate may be lowered to it
    graph.start('sim_node', name='sim', params={'robot': 'lowerlimb', 'patient': 'none',
                                                'wait_for_controller': False,
                                                'control_rate': 100.0})
    clocks = ros.collect(Clock, contract.CLOCK, 20, qos=contract.clock_qos())  # best effort
    ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert all(b > a for a, b in zip(ns, ns[1:], strict=False))
    assert all(v % 10_000_000 == 0 for v in ns)  # 100 Hz ticks


def test_aux_rate_decimates_joint_states_and_wrench(graph: Graph, ros: RosClient) -> None:
    """aux_rate 100 Hz on the 1 kHz elbow: robot_state every tick, joint_states and
    interaction_wrench on every tenth tick only (stamps on the 10 ms grid)."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    states = ros.collector(RobotState, contract.ROBOT_STATE, contract.control_qos(1000))
    joints = ros.collector(JointState, contract.JOINT_STATES, contract.control_qos(1000))
    wrench = ros.collector(WrenchStamped, contract.INTERACTION_WRENCH,
                           contract.control_qos(1000))
    sim = graph.start('sim_node', name='sim', params={
        'robot': 'elbow', 'patient': 'none', 'mode': 'lockstep', 'aux_rate': 100.0,
        'lockstep_timeout': 5.0})
    ros.wait_for_publisher(contract.ROBOT_STATE)
    echo = graph.start(ECHO, name='echo')
    by_tick = _states_until(ros, states, 300)
    echo.stop()
    assert sim.stop() == 0
    ros.spin_for(0.3)
    assert all(t in by_tick for t in range(301))
    ns = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in joints]
    assert ns and all(v % 10_000_000 == 0 for v in ns), ns[:5]
    # Lock-step repeats tick 0 (state and joint_states) until it is answered, so ticks
    # and stamps are counted once each (CI: 47 joint_states, tick 0 twice, 457 states).
    ticks = {m.tick for m in states}
    assert 28 <= len(set(ns)) <= len(ticks) // 10 + 2, (len(set(ns)), len(ticks))
    assert abs(len(wrench) - len(joints)) <= 1


def test_patient_subject_draws_that_person_of_the_population(graph: Graph,
                                                             ros: RosClient) -> None:
    from rehab_sim.core.patient import load_profile, subject

    sim = graph.start('sim_node', name='sim', params={
        'robot': 'elbow', 'patient': 'healthy', 'patient_subject': 2, 'population_seed': 7,
        'mode': 'lockstep'})
    ros.wait_for_publisher(contract.ROBOT_STATE)
    person = subject(load_profile('healthy'), 2, 7)
    assert sim.stop() == 0
    assert (f"virtual subject 2 of 'healthy' (population seed 7): strength "
            f'{person.strength:.3g} x healthy, feedback_stiffness '
            f'{person.feedback_stiffness:.3g} N*m/rad, reaction_delay '
            f'{person.reaction_delay:.3g} s'
            in sim.log()), sim.log()
