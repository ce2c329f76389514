"""A minimal node for harness tests: answers each RobotState with an EffortCommand of the
same stamp and tick (effort = -position), and serves SetMode (accepts modes 0..2)."""

from __future__ import annotations

import sys

from rclpy.node import Node

from rehab_interfaces.msg import EffortCommand, RobotState
from rehab_interfaces.srv import SetMode
from rehab_sim import contract
from rehab_sim.ros_util import run_node


class EchoNode(Node):
    def __init__(self) -> None:
        super().__init__('echo')
        self.pub = self.create_publisher(EffortCommand, contract.EFFORT_COMMAND,
                                         contract.control_qos())
        self.create_subscription(RobotState, contract.ROBOT_STATE, self.on_state,
                                 contract.control_qos())
        self.create_service(SetMode, 'set_mode', self.on_set_mode)

    def on_state(self, msg: RobotState) -> None:
        cmd = EffortCommand()
        cmd.header = msg.header
        cmd.tick = msg.tick
        cmd.name = list(msg.name)
        cmd.effort = [-p for p in msg.position]
        cmd.controller = 'echo'
        self.pub.publish(cmd)

    def on_set_mode(self, req: SetMode.Request, res: SetMode.Response) -> SetMode.Response:
        res.success = req.mode <= 2
        res.message = 'ok' if res.success else f'unknown mode {req.mode}'
        return res


if __name__ == '__main__':
    sys.exit(run_node(EchoNode))
