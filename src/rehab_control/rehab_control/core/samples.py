"""One tick's robot state and target as arrays: the types every control core consumes.

ROS-free. The node shells build them from messages (:mod:`rehab_control.convert`, which
validates what arrives); the station process builds them straight from the driver's state
(no message in between). Times are float seconds of the robot clock; ``key`` is the exact
stamp ``(sec, nanosec)`` that pairs a target with the state it answers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rehab_control.core.base import ControlInput, FloatArray

__all__ = ['SPACE_JOINT', 'SPACE_TASK', 'RobotSample', 'SampleError', 'TargetSample',
           'control_input', 'key_of_ns', 'sample_of_state']

#: Target spaces, equal to ``rehab_interfaces/Target.SPACE_*``.
SPACE_JOINT = 0
SPACE_TASK = 1


class SampleError(ValueError):
    """A state or target does not fit what it is used with (names, lengths, values)."""


def key_of_ns(stamp_ns: int) -> tuple[int, int]:
    """The ``(sec, nanosec)`` key of a stamp in integer nanoseconds."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return (sec, nsec)


@dataclass(frozen=True)
class RobotSample:
    """One RobotState as arrays (SI units)."""

    t: float
    key: tuple[int, int]
    tick: int
    names: tuple[str, ...]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    interaction: FloatArray
    task_names: tuple[str, ...]
    task_position: FloatArray
    task_velocity: FloatArray
    status: int


def sample_of_state(state: Any, stamp_ns: int, names: tuple[str, ...],
                    task_names: tuple[str, ...]) -> RobotSample:
    """The sample of a driver's state (``rehab_sim.core.sim.SimState`` or alike: tick,
    status and the joint and task arrays) stamped ``stamp_ns`` on the robot clock: what the
    station process and the in-process loop answer, with no message in between."""
    key = key_of_ns(stamp_ns)
    t = key[0] + 1e-9 * key[1]
    return RobotSample(t, key, int(state.tick), names, state.position, state.velocity,
                       state.effort, state.interaction, task_names, state.task_position,
                       state.task_velocity, int(state.status))


@dataclass(frozen=True)
class TargetSample:
    """One Target as arrays."""

    t: float
    key: tuple[int, int]
    space: int
    names: tuple[str, ...]
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    active: bool
    progress: float
    segment: int
    kind: str


def control_input(sample: RobotSample, target: TargetSample | None) -> ControlInput:
    """Controller input for one tick; no target yet = hold the current position.

    A task-space target is tracked in the robot's task coordinates (which must carry the
    same names); a joint-space target in the joints. Raises SampleError on a mismatch.
    """
    if target is not None and target.space == SPACE_TASK:
        if not sample.task_names:
            raise SampleError('a task-space target, but the robot has no task coordinates')
        if target.names != sample.task_names:
            raise SampleError(f'task-space target {list(target.names)} does not match the '
                              f'robot task coordinates {list(sample.task_names)}')
        pos, vel = sample.task_position, sample.task_velocity
        # The interaction is reported per joint; the task-space controllers of this
        # project take none (internal_model) or ignore a mismatch - pass zeros.
        inter = np.zeros(pos.size)
    else:
        pos, vel, inter = sample.position, sample.velocity, sample.interaction
        if target is not None and target.names != sample.names:
            raise SampleError(f'target joints {list(target.names)} do not match the robot '
                              f'joints {list(sample.names)}')
    if target is None:
        tp, tv, ta = pos.copy(), np.zeros(pos.size), np.zeros(pos.size)
    else:
        tp, tv, ta = target.position, target.velocity, target.acceleration
    return ControlInput(t=sample.t, position=pos, velocity=vel, interaction=inter,
                        target_position=tp, target_velocity=tv, target_acceleration=ta)
