"""Launch the graph of one trial of a protocol (what rehab-session starts for that trial).

    ros2 launch rehab_bringup session.launch.py protocol:=elbow-follow [trial:=0]
        [short:=false] [namespace:=/station1] [bag_dir:=bag]

Then start the exercise with the supervisor's ``start_session`` service (rehab-session does
this, waits for the end, collects the metrics and writes the session folder).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from rehab_bringup.launch_description import launch_nodes, protocol_nodes


def _nodes(context, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003 - launch's signature
    protocol = LaunchConfiguration('protocol').perform(context)
    trial = int(LaunchConfiguration('trial').perform(context))
    short = LaunchConfiguration('short').perform(context).lower() in ('1', 'true', 'yes')
    bag_dir = LaunchConfiguration('bag_dir').perform(context)
    return launch_nodes(protocol_nodes(protocol, short=short, trial=trial, bag_dir=bag_dir),
                        LaunchConfiguration('namespace'))


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('protocol', description='protocol id (rehab-session --list)'),
        DeclareLaunchArgument('trial', default_value='0', description='trial index'),
        DeclareLaunchArgument('short', default_value='false', description='short variant'),
        DeclareLaunchArgument('namespace', default_value='', description='station namespace'),
        DeclareLaunchArgument('bag_dir', default_value='bag', description='bag parent dir'),
        OpaqueFunction(function=_nodes),
    ])
