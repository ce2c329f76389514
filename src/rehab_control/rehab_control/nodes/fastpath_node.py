"""fastpath_node: the in-process fast path - sim_node with controller_node inside its loop.

One process, two nodes on one executor, like a ros2_control controller plugin in the
controller manager: the driver (``sim``) publishes each RobotState and then asks the
controller (``controller``, built with ``direct=True``) for that state's command by a plain
function call, so no DDS round trip sits in the control loop. Everything the rest of the
graph sees is unchanged: the same topics (the command is still published on
``effort_command`` for the supervisor, metrics and recorder), the same services and
parameters - the union of both nodes' (``robot`` is shared; a params file may address them
as ``sim:`` and ``controller:``). The separate ``controller_node`` stays the default shape;
use this one where the cross-process loop cannot hold the rate (docs/benchmarks.md).

Safety is unchanged in kind: the sim applies the hosted controller's command through the
same validation, its own e-stop subscription and limits; a core failure in the controller
gives zero effort (controller_node's fault path); the process dying takes both nodes down
at once, which the supervisor sees as a lost driver (ESTOP).

Usage: ros2 run rehab_control fastpath_node --ros-args -p robot:=elbow -p mode:=realtime
       -p controller:=pid -p gains.kp:=[20.0]
"""

from __future__ import annotations

import sys

from rclpy.node import Node

from rehab_control.nodes.controller_node import ControllerNode
from rehab_sim.nodes.sim_node import SimNode
from rehab_sim.nodes.sim_node import main as sim_main


def _build() -> tuple[SimNode, list[Node]]:
    sim = SimNode(hosted_controller=True)
    controller = ControllerNode(direct=True)
    if controller.spec.name != sim.robot.name:
        raise ValueError(f'controller robot {controller.spec.name!r} differs from the sim '
                         f'robot {sim.robot.name!r}')
    sim.host_controller(controller.answer_direct, controller.on_target)
    return sim, [controller]


def main(args: list[str] | None = None) -> int:
    return sim_main(args, host=_build)


if __name__ == '__main__':
    sys.exit(main())
