"""Launch the elbow station: simulator with a virtual patient (or the
robot's driver), supervisor, trajectory, the robot's default controller, metrics, recorder.

    ros2 launch rehab_bringup elbow.launch.py [namespace:=/station1] [use_sim_time:=true]

Parameters come from rehab_bringup.launch_description (config/robots.yaml and the same
graph description as rehab-session). On the real robot replace the sim node by the
driver (docs/driver_contract.md). A session is then started through the supervisor's
start_session service; rehab-session automates that.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from rehab_bringup.launch_description import robot_parameters

ROBOT = 'elbow'


def generate_launch_description() -> LaunchDescription:
    params = robot_parameters(ROBOT)
    ns = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='', description='station namespace'),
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
    ])
