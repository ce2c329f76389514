"""Parameters for the launch files, from the same graph description the session runner uses.

``launch/<robot>.launch.py`` and ``launch/session.launch.py`` (for labs with ROS 2 and
``ros2 launch``) list their nodes explicitly and take each node's parameters from here, so a
launch file and ``rehab-session`` start the same graph. This module does not import
``launch``; a test parses the launch files and compares their node lists with
:func:`rehab_bringup.core.graph.robot_graph` / :func:`~rehab_bringup.core.graph.trial_graph`.
"""

from __future__ import annotations

from typing import Any

from rehab_bringup.core.graph import NodeSpec, robot_graph, trial_graph
from rehab_bringup.core.protocol import load_protocol, load_robots

__all__ = ['protocol_nodes', 'robot_nodes', 'robot_parameters', 'session_parameters']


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
    return trial_graph(t, lockstep=lockstep, bag_dir=f'{bag_dir}/{t.label}',
                       session_id=f'launch-{protocol}', protocol_id=p.id, robot_config=p.robot)


def session_parameters(protocol: str, short: bool = False, trial: int = 0,
                       lockstep: bool = True, bag_dir: str = 'bag') -> dict[str, dict[str, Any]]:
    """node name -> parameters of one trial of ``protocol``."""
    return {n.name: dict(n.parameters)
            for n in protocol_nodes(protocol, short, trial, lockstep, bag_dir)}
