"""Launch the graph of one trial of a protocol (what rehab-session starts for that trial).

    ros2 launch rehab_bringup session.launch.py protocol:=elbow-follow [trial:=0]
        [short:=false] [namespace:=/station1] [bag_dir:=bag]

Then start the exercise with the supervisor's ``start_session`` service (rehab-session does
this, waits for the end, collects the metrics and writes the session folder).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from rehab_bringup.launch_description import session_parameters


def _nodes(context, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003 - launch's signature
    protocol = LaunchConfiguration('protocol').perform(context)
    trial = int(LaunchConfiguration('trial').perform(context))
    short = LaunchConfiguration('short').perform(context).lower() in ('1', 'true', 'yes')
    bag_dir = LaunchConfiguration('bag_dir').perform(context)
    params = session_parameters(protocol, short=short, trial=trial, bag_dir=bag_dir)
    ns = LaunchConfiguration('namespace')
    return [
        Node(package='rehab_metrics', executable='recorder_node', name='recorder',
             namespace=ns, parameters=[params['recorder']], output='screen'),
        Node(package='rehab_sim', executable='sim_node', name='sim',
             namespace=ns, parameters=[params['sim']], output='screen'),
        Node(package='rehab_control', executable='supervisor_node', name='supervisor',
             namespace=ns, parameters=[params['supervisor']], output='screen'),
        Node(package='rehab_control', executable='trajectory_node', name='trajectory',
             namespace=ns, parameters=[params['trajectory']], output='screen'),
        Node(package='rehab_control', executable='controller_node', name='controller',
             namespace=ns, parameters=[params['controller']], output='screen'),
        Node(package='rehab_metrics', executable='metrics_node', name='metrics',
             namespace=ns, parameters=[params['metrics']], output='screen'),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('protocol', description='protocol id (rehab-session --list)'),
        DeclareLaunchArgument('trial', default_value='0', description='trial index'),
        DeclareLaunchArgument('short', default_value='false', description='short variant'),
        DeclareLaunchArgument('namespace', default_value='', description='station namespace'),
        DeclareLaunchArgument('bag_dir', default_value='bag', description='bag parent dir'),
        OpaqueFunction(function=_nodes),
    ])
