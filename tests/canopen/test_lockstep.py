"""Lock-step through the CANopen driver and emulated drives is deterministic.

Two fresh graphs (emulated elbow drives + canopen_driver_node, both ``mode: lockstep``),
the same command sequence from this test playing the controller: the states, stamps and
/clock are identical bit for bit, and the stamps are the exact tick times.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from rosgraph_msgs.msg import Clock

from rehab_interfaces.msg import EffortCommand, RobotState
from rehab_sim import contract
from tests.canopen.emulation import (
    DRIVER,
    bus_channel,
    loaded_machine_hardware,
    start_emulated_drives,
)
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

pytestmark = [pytest.mark.graph, pytest.mark.timeout(240)]

TICKS = 400


def _command(tick: int) -> float:
    return 0.6 * math.sin(tick / 40.0)         # within the elbow's 1.2 N*m


def _run(graph: Graph, ros: RosClient, hardware: str) -> list[tuple[Any, ...]]:
    channel = bus_channel(graph, 'lockstep')
    params = {'mode': 'lockstep', 'lockstep_timeout': 2.0}
    start_emulated_drives(graph, 'elbow', channel, hardware=hardware, initial_position=[1.0],
                          **params)
    states: list[RobotState] = []
    clocks: list[Clock] = []
    pub = ros.node.create_publisher(EffortCommand, contract.EFFORT_COMMAND,
                                    contract.control_qos())

    def answer(s: RobotState) -> None:
        if not states or s.tick != states[-1].tick:
            states.append(s)
        pub.publish(EffortCommand(header=s.header, tick=s.tick, name=list(s.name),
                                  effort=[_command(s.tick)], controller='lockstep_test'))

    sub = ros.node.create_subscription(RobotState, contract.ROBOT_STATE, answer,
                                       contract.control_qos())
    csub = ros.node.create_subscription(Clock, contract.CLOCK, clocks.append,
                                        contract.clock_publisher_qos())
    proc = graph.start(DRIVER, name='driver', params={
        'robot': 'elbow', 'hardware': hardware, 'can_channel': channel, **params})
    ros.spin_until(lambda: len(states) > TICKS, timeouts.SESSION, f'{TICKS} lock-step ticks')
    assert proc.stop() == 0
    ros.node.destroy_subscription(sub)
    ros.node.destroy_subscription(csub)
    ros.node.destroy_publisher(pub)
    graph.stop_all()
    period_ns = 1_000_000
    for s in states[:TICKS]:
        assert s.header.stamp.sec * 10 ** 9 + s.header.stamp.nanosec == s.tick * period_ns
        assert not s.status & RobotState.STATUS_LOCKSTEP_MISS
    assert [s.tick for s in states[:TICKS]] == list(range(TICKS))
    assert clocks and clocks[0].clock.sec == 0
    return [(s.tick, tuple(s.position), tuple(s.velocity), tuple(s.effort), s.status,
             tuple(s.sensor_value)) for s in states[:TICKS]]


def test_two_lockstep_runs_are_identical(graph: Graph, ros: RosClient, tmp_path: Path
                                         ) -> None:
    hardware = loaded_machine_hardware('elbow', tmp_path)
    first = _run(graph, ros, hardware)
    second = _run(graph, ros, hardware)
    assert first == second
    # the commands moved the arm (not a run of zeros), applied from the SYNC after them
    efforts = [e[3][0] for e in first]
    assert max(efforts) > 0.5 and min(efforts) < -0.5
    moved = [e[1][0] for e in first]
    assert max(moved) - min(moved) > 0.01
