"""station_node: the time-critical part of a station in one process and one loop.

Four nodes on one executor, like controllers in ros2_control's controller manager or
components in a ROS 2 container: the driver (``sim``, the MuJoCo simulator with the virtual
patient), the ``trajectory``, the ``controller`` and the ``supervisor``. Each keeps its own
name, parameters, services and published topics, so the rest of the graph (metrics,
recorder, UI, tools) sees exactly what the separate processes publish. What changes is the
loop: for every tick the driver publishes ``robot_state`` and then, by plain function calls,

1. asks the trajectory for the target of that state (published on ``target``), hands it to
   the virtual patient and to the controller,
2. asks the controller for the command (published on ``effort_command``) and applies it
   through the driver's own validation and limits,
3. lets the supervisor check state, target and command, as its subscriptions would.

A supervisor transition reaches the driver, the trajectory and the controller in the tick it
was decided in (a listener on the supervisor's publisher), so a limit violation is safe
torque on the next tick, and a lock-step run is deterministic. No DDS message sits inside
the loop, so seven processes no longer compete for two cores at 1 kHz
(docs/realtime.md has the measurements that chose this shape).

Failure model: one process, one fate. If it dies, driver, controller and supervisor go
together: a real drive's own watchdog (CiA-402 heartbeat / PDO timeout) takes the torque
off; nothing is left running without its supervisor. The separate-process graph stays
available (``rehab-session --shape nodes``) where a controller must run on another machine.

Parameters: the union of the four nodes'; a params file addresses them by node name
(``/**/sim``, ``/**/controller``, ...). Usage:

    ros2 run rehab_control station_node --ros-args --params-file station.yaml
"""

from __future__ import annotations

import sys

from rclpy.node import Node

from rehab_control.core.samples import SPACE_TASK, TargetSample, sample_of_state
from rehab_control.nodes.controller_node import ControllerNode
from rehab_control.nodes.supervisor_node import SupervisorNode
from rehab_control.nodes.trajectory_node import TrajectoryNode
from rehab_sim.core.sim import SimState
from rehab_sim.nodes.sim_node import SimNode
from rehab_sim.nodes.sim_node import main as sim_main


class StationLoop:
    """One tick of the station: state -> target -> command -> checks, by function calls."""

    def __init__(self, sim: SimNode, trajectory: TrajectoryNode, controller: ControllerNode,
                 supervisor: SupervisorNode) -> None:
        self.sim, self.trajectory = sim, trajectory
        self.controller, self.supervisor = controller, supervisor
        robot = sim.robot
        self.names = tuple(robot.joint_names)
        self.task_names = tuple(robot.task_names)
        self.target_names = trajectory.names
        self.space = trajectory.space
        self.task = trajectory.space == SPACE_TASK
        self.kind = trajectory.cfg.kind

    def step(self, state: SimState, stamp_ns: int) -> None:
        sample = sample_of_state(state, stamp_ns, self.names, self.task_names)
        t, key = sample.t, sample.key
        out = self.trajectory.answer_sample(sample)
        target = None
        if out is not None:
            target = TargetSample(t, key, self.space, self.target_names, out.position,
                                  out.velocity, out.acceleration, out.active, out.progress,
                                  out.segment, self.kind)
            self.sim.apply_target(stamp_ns, out.active, self.task,
                                  out.position, out.velocity, out.acceleration)
        effort = self.controller.answer_sample(sample, target)
        self.sim.apply_command(sample.tick, self.names, effort)
        runtime = self.controller.runtime
        if runtime.fault:
            self.supervisor.controller_fault(runtime.fault_reason)
        self.supervisor.observe(sample, target, sample.tick, effort)


def build() -> tuple[SimNode, list[Node]]:
    """The four nodes, wired into the driver's loop."""
    sim = SimNode(hosted_controller=True, hosted_target=True, local_supervisor=True)
    trajectory = TrajectoryNode(direct=True)
    controller = ControllerNode(direct=True, local_supervisor=True)
    supervisor = SupervisorNode(direct=True)
    for name, node_robot in (('trajectory', trajectory.spec.name),
                             ('controller', controller.spec.name),
                             ('supervisor', supervisor.spec.name)):
        if node_robot != sim.robot.name:
            raise ValueError(f'{name} robot {node_robot!r} differs from the sim robot '
                             f'{sim.robot.name!r}')
    # Every supervisor state reaches the hosted nodes at once (their DDS copy, later, is a
    # no-op: each handler acts on changes only).
    for node in (sim, trajectory, controller):
        supervisor.add_listener(node.on_supervisor)
    trajectory.add_notes_listener(controller.on_notes)
    sim.host_station(StationLoop(sim, trajectory, controller, supervisor).step)
    sim.drive_clocks([trajectory, controller, supervisor])
    return sim, [trajectory, controller, supervisor]


def main(args: list[str] | None = None) -> int:
    return sim_main(args, host=build)


if __name__ == '__main__':
    sys.exit(main())
