"""Exceptions of rehab_sim, in one place. Each says what was wrong and where.

The core modules define their own (ROS-free) exceptions; they are re-exported here so that
node shells and users import every rehab_sim error from one module.
"""

from __future__ import annotations

from rehab_sim.core.disturbances import DisturbanceError
from rehab_sim.core.kinematics import KinematicsError
from rehab_sim.core.patient import PatientError
from rehab_sim.core.robots import UnknownRobotError
from rehab_sim.core.sim import SimConfigError, SimError

__all__ = [
    'DisturbanceError',
    'KinematicsError',
    'MessageError',
    'PatientError',
    'SimConfigError',
    'SimError',
    'UnknownRobotError',
]


class MessageError(ValueError):
    """A ROS message that cannot be converted for the simulator (bad field, wrong size)."""
