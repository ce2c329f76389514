"""Foundation: a rehab_interfaces message and a service call cross a process boundary."""

from __future__ import annotations

import time
from pathlib import Path

from rehab_interfaces.msg import EffortCommand, RobotState
from rehab_interfaces.srv import SetMode
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

ECHO = str(Path(__file__).resolve().parents[1] / 'support' / 'echo_node.py')


def test_custom_message_and_service_cross_processes(graph: Graph, ros: RosClient) -> None:
    proc = graph.start(ECHO, name='echo')
    commands = ros.collector(EffortCommand, contract.EFFORT_COMMAND, contract.control_qos())
    pub = ros.node.create_publisher(RobotState, contract.ROBOT_STATE, contract.control_qos())
    ros.wait_for_subscriber(contract.ROBOT_STATE)
    ros.wait_for_publisher(contract.EFFORT_COMMAND)

    sent = []
    for tick in range(5):
        msg = RobotState()
        msg.tick = tick
        msg.header.stamp.sec = tick
        msg.name = ['elbow']
        msg.position = [0.1 * tick]
        sent.append(msg)
    # Publish one at a time and wait for each answer: no reliance on timing. A reader the
    # graph already lists may not have matched our writer yet (a volatile late joiner never
    # gets what was sent before): the first state is repeated until it is answered.
    for msg in sent:
        deadline = time.monotonic() + timeouts.MESSAGE
        wait = timeouts.HANDSHAKE_RESEND if msg.tick == 0 else timeouts.MESSAGE
        while True:
            pub.publish(msg)
            try:
                ros.spin_until(lambda m=msg: any(c.tick == m.tick for c in commands),
                               wait, f'the answer to tick {msg.tick}')
                break
            except TimeoutError:
                if msg.tick != 0 or time.monotonic() > deadline:
                    raise

    by_tick = {c.tick: c for c in commands}
    for msg in sent:
        answer = by_tick[msg.tick]
        assert answer.header.stamp.sec == msg.header.stamp.sec
        assert list(answer.name) == ['elbow']
        assert answer.effort[0] == -msg.position[0]

    ok = ros.call(SetMode, 'set_mode', SetMode.Request(mode=1),
                  resend_every=timeouts.SERVICE_RESEND)
    assert ok.success
    refused = ros.call(SetMode, 'set_mode', SetMode.Request(mode=7),
                       resend_every=timeouts.SERVICE_RESEND)
    assert not refused.success and 'unknown mode 7' in refused.message

    assert proc.stop() == 0, proc.log()
