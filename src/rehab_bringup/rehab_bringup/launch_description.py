"""The launch files' nodes, from the same graph description the session runner uses.

``launch/<robot>.launch.py`` and ``launch/session.launch.py`` (for labs with ROS 2 and
``ros2 launch``) build their node actions here (:func:`robot_launch_description`,
:func:`launch_nodes`), so a launch file and ``rehab-session`` start the same graph, node for
node, parameter for parameter. ``launch`` and ``launch_ros`` are imported only when a launch
file runs (they are not installable from the Python wheels; the tests stand in for them).
"""

from __future__ import annotations

from typing import Any

from rehab_bringup.core.graph import NodeSpec, robot_graph, trial_graph
from rehab_bringup.core.protocol import load_protocol, load_robots

__all__ = ['launch_nodes', 'protocol_nodes', 'robot_launch_description', 'robot_nodes',
           'robot_parameters', 'session_parameters']


def robot_nodes(robot: str, lockstep: bool = True, patient: str = 'moderate'
                ) -> list[NodeSpec]:
    return robot_graph(robot, load_robots(), lockstep=lockstep, patient=patient)


def robot_parameters(robot: str, lockstep: bool = True, patient: str = 'moderate'
                     ) -> dict[str, dict[str, Any]]:
    """node name -> parameters of the default graph of ``robot``."""
    return {n.name: dict(n.parameters) for n in robot_nodes(robot, lockstep, patient)}


def protocol_nodes(protocol: str, short: bool = False, trial: int = 0, lockstep: bool = True,
                   bag_dir: str = 'bag') -> list[NodeSpec]:
    p = load_protocol(protocol, short=short)
    if not 0 <= trial < len(p.trials):
        raise ValueError(f'protocol {protocol} has trials 0..{len(p.trials) - 1}, not {trial}')
    t = p.trials[trial]
    # The launch files start one process per node (a lab's launch file lists its nodes);
    # rehab-session's default is the station process (docs/realtime.md).
    return trial_graph(t, lockstep=lockstep, bag_dir=f'{bag_dir}/{t.label}',
                       session_id=f'launch-{protocol}', protocol_id=p.id, robot_config=p.robot,
                       shape='nodes')


def session_parameters(protocol: str, short: bool = False, trial: int = 0,
                       lockstep: bool = True, bag_dir: str = 'bag') -> dict[str, dict[str, Any]]:
    """node name -> parameters of one trial of ``protocol``."""
    return {n.name: dict(n.parameters)
            for n in protocol_nodes(protocol, short, trial, lockstep, bag_dir)}


def launch_nodes(specs: list[NodeSpec], namespace: Any) -> list[Any]:
    """One ``launch_ros.actions.Node`` per node of a graph description, in its order, under
    ``namespace`` (a string or a launch substitution), its log on the screen."""
    from launch_ros.actions import Node

    return [Node(package=n.package, executable=n.executable, name=n.name,
                 namespace=namespace, parameters=[dict(n.parameters)], output='screen')
            for n in specs]


def robot_launch_description(robot: str) -> Any:
    """The launch description of ``robot``'s default station: the simulator with a virtual
    patient (or the robot's driver), supervisor, trajectory, the robot's default controller,
    metrics and recorder; a ``namespace`` launch argument selects the station."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration

    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='', description='station namespace'),
        *launch_nodes(robot_nodes(robot), LaunchConfiguration('namespace')),
    ])
