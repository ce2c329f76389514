"""The supervisor takes a control publisher's data as proof that it is alive.

CI once saw a lock-step graph whose controller answered every tick (the sim ran 16 s of
session time) while the supervisor never got the effort_command publisher's liveliness
event and so never entered READY. With AUTOMATIC liveliness every message asserts its
writer's liveliness, so a message that arrives first must count as well. The supervisor
node is built in this process and its callbacks are called directly, without spinning, so
that no liveliness event can be processed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context

from rehab_interfaces.msg import EffortCommand
from rehab_sim import contract
from tests.support import timeouts


@pytest.fixture
def supervisor(domain: int) -> Iterator[tuple[object, object]]:
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from rehab_control.nodes.supervisor_node import SupervisorNode
    rclpy.init(domain_id=domain, args=['--ros-args', '-p', 'robot:=elbow'])
    other = Context()
    rclpy.init(context=other, domain_id=domain)
    node = SupervisorNode()
    peer = rclpy.create_node('fake_controller', context=other)
    try:
        yield node, peer
    finally:
        node.destroy_node()
        peer.destroy_node()
        rclpy.try_shutdown()
        rclpy.try_shutdown(context=other)


def test_a_command_counts_as_a_liveliness_assertion(supervisor: tuple[object, object]
                                                    ) -> None:
    node, peer = supervisor
    peer.create_publisher(EffortCommand, contract.EFFORT_COMMAND,  # type: ignore[attr-defined]
                          contract.control_qos())
    deadline = time.monotonic() + timeouts.NODE_START
    while node.count_publishers(contract.EFFORT_COMMAND) == 0:  # type: ignore[attr-defined]
        assert time.monotonic() < deadline, 'the fake controller was never discovered'
        time.sleep(0.01)
    before = node._publisher_problem('effort_command', time.monotonic())  # type: ignore[attr-defined]
    assert 'not alive yet' in before   # nothing spun: no liveliness event seen
    msg = EffortCommand()
    msg.name = ['elbow']
    msg.effort = [0.0]
    node._on_command(msg)  # type: ignore[attr-defined]
    assert node._publisher_problem('effort_command', time.monotonic()) == ''  # type: ignore[attr-defined]
