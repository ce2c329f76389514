"""Launch the finger station: simulator with a virtual patient (or the robot's driver),
supervisor, trajectory, the robot's default controller, metrics and recorder.

    ros2 launch rehab_bringup finger.launch.py [namespace:=/station1]

The nodes and their parameters come from rehab_bringup.launch_description (config/robots.yaml
and the same graph description as rehab-session). On the real robot replace the sim node by
the driver (docs/driver_contract.md). A session is then started through the supervisor's
start_session service; rehab-session automates that.
"""

from rehab_bringup.launch_description import robot_launch_description

ROBOT = 'finger'


def generate_launch_description():  # noqa: ANN201 - launch's LaunchDescription
    return robot_launch_description(ROBOT)
