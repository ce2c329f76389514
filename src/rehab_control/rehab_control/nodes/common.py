"""Helpers shared by the rehab_control node shells (robot lookup, clocks, parameters)."""

from __future__ import annotations

from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from rehab_sim.ros_util import StartupError

__all__ = ['declare_value', 'load_robot', 'steady_clock']


def load_robot(name: str) -> Any:
    """RobotSpec of ``name`` from rehab_sim.core.robots; StartupError when unknown."""
    try:
        from rehab_sim.core import robots
    except ImportError as exc:  # the robot table is part of rehab_sim
        raise StartupError(f'cannot import rehab_sim.core.robots: {exc}') from exc
    try:
        return robots.get_robot(name)
    except robots.UnknownRobotError as exc:
        raise StartupError(f'unknown robot {name!r}; valid: {", ".join(robots.robot_names())}'
                           ) from exc


def steady_clock() -> Clock:
    """A monotonic clock for watchdog timers (never sim time, which stops in lock-step)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def declare_value(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare one plain parameter, read-only at run time (read once at start: a later
    ``ros2 param set`` is refused, not silently ignored), and return its value
    (StartupError on a bad override)."""
    from rcl_interfaces.msg import ParameterDescriptor

    try:
        return node.declare_parameter(
            name, default, ParameterDescriptor(description=description, read_only=True)).value
    except Exception as exc:  # rclpy raises several types for invalid overrides
        raise StartupError(f'parameter {name!r}: {exc}') from exc

