"""Message <-> simulator-core conversion: the only module where both worlds meet.

Time: in lock-step the stamp of tick k is exactly ``k * period`` in integer nanoseconds
(``period_ns = round(1e9 / control_rate)``), so stamps are reproducible bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from rehab_interfaces.msg import Disturbance, EffortCommand, RobotState, Target
from rehab_sim.core.robots import RobotSpec
from rehab_sim.core.sim import SimState
from rehab_sim.errors import MessageError
from rehab_sim.fixed_cdr import FixedMessage

__all__ = [
    'WRENCH_FIELDS',
    'StateMessages',
    'command_from_msg',
    'disturbance_from_msg',
    'ns_to_time',
    'state_to_joint_state',
    'state_to_msg',
    'state_to_wrench',
    'target_from_msg',
    'tick_stamp_ns',
    'time_to_ns',
]

#: Which raw sensor channel goes to which WrenchStamped field, per robot (the wrench is the
#: robot's primary force sensor in its own frame, ``<robot>_sensor``).
WRENCH_FIELDS: dict[str, tuple[str, ...]] = {
    'elbow': ('force.x',),                      # load cell f_e, N (tangential)
    'rehabroby': ('force.x', 'force.y'),        # elbow, shoulder press sensors, N
    'finger': ('force.x', 'force.y'),           # index, middle finger force, N
    'planar_arm': ('force.x', 'force.y'),       # hand force, N
    'parallel4': ('force.x', 'force.y', 'force.z', 'torque.z'),  # handle wrench
    'lowerlimb': ('torque.x', 'torque.y', 'torque.z'),  # hip, knee, ankle torque, N*m
}


def tick_stamp_ns(tick: int, period_ns: int) -> int:
    """Sim time of tick ``tick``, ns (exact integer arithmetic)."""
    return int(tick) * int(period_ns)


def ns_to_time(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def time_to_ns(t: Time) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def state_to_msg(state: SimState, robot: RobotSpec, stamp: Time,
                 frame_id: str = '') -> RobotState:
    """RobotState of one tick (names and units as in the message definition)."""
    msg = RobotState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.tick = int(state.tick)
    msg.robot = robot.name
    msg.name = list(robot.joint_names)
    msg.position = state.position.tolist()
    msg.velocity = state.velocity.tolist()
    msg.effort = state.effort.tolist()
    msg.interaction = state.interaction.tolist()
    msg.motor_current = state.motor_current.tolist()
    msg.sensor_name = list(robot.sensor_names)
    msg.sensor_value = state.sensor_value.tolist()
    msg.task_name = list(robot.task_names)
    msg.task_position = state.task_position.tolist()
    msg.task_velocity = state.task_velocity.tolist()
    msg.patient_effort = state.patient_effort.tolist()
    msg.disturbance = state.disturbance.tolist()
    msg.status = int(state.status)
    msg.commands_rejected = int(state.commands_rejected)
    msg.watchdog_trips = int(state.watchdog_trips)
    msg.deadline_misses = int(state.deadline_misses)
    return msg


def state_to_joint_state(state: SimState, robot: RobotSpec, stamp: Time) -> JointState:
    """sensor_msgs/JointState for tools (effort = the applied actuator effort)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(robot.joint_names)
    msg.position = state.position.tolist()
    msg.velocity = state.velocity.tolist()
    msg.effort = state.effort.tolist()
    return msg


def state_to_wrench(state: SimState, robot: RobotSpec, stamp: Time) -> WrenchStamped:
    """The raw force sensor channels as a WrenchStamped (mapping: :data:`WRENCH_FIELDS`)."""
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = f'{robot.name}_sensor'
    for path, value in zip(WRENCH_FIELDS.get(robot.name, ()), state.sensor_value.tolist(),
                           strict=False):
        group, axis = path.split('.')
        setattr(getattr(msg.wrench, group), axis, float(value))
    return msg


def command_from_msg(msg: EffortCommand) -> tuple[int, list[str], list[float]]:
    """(tick, joint names, effort) of a command; validation is the simulator's job."""
    return int(msg.tick), list(msg.name), list(msg.effort)


def target_from_msg(msg: Target, robot: RobotSpec
                    ) -> tuple[bool, list[float], list[float], list[float]]:
    """(task_space, position, velocity, acceleration) reordered to the robot's order.

    Raises:
        MessageError: unknown space, names that are not the robot's joints / task
            coordinates, or arrays of the wrong length.
    """
    if msg.space == Target.SPACE_JOINT:
        order, task = list(robot.joint_names), False
    elif msg.space == Target.SPACE_TASK:
        order, task = list(robot.task_names), True
        if not order:
            raise MessageError(f'target: robot {robot.name!r} has no task space')
    else:
        raise MessageError(f'target: unknown space {msg.space}')
    names = list(msg.name)
    if sorted(names) != sorted(order):
        raise MessageError(f'target: names {names} are not {order}')
    n = len(names)
    arrays: list[list[float]] = []
    for label in ('position', 'velocity', 'acceleration'):
        values = list(getattr(msg, label))
        if label != 'position' and not values:
            values = [0.0] * n
        if len(values) != n:
            raise MessageError(f'target: {label} has {len(values)} values for {n} names')
        if not all(math.isfinite(v) for v in values):
            raise MessageError(f'target: {label} is not finite')
        arrays.append([values[names.index(o)] for o in order])
    return task, arrays[0], arrays[1], arrays[2]


def disturbance_from_msg(msg: Disturbance) -> tuple[list[str], list[float]]:
    """(joint names, efforts) of a held disturbance."""
    names: Sequence[str] = list(msg.name)
    effort = list(msg.effort)
    if len(names) != len(effort):
        raise MessageError(f'disturbance: {len(names)} names but {len(effort)} efforts')
    return list(names), effort


class StateMessages:
    """Re-usable RobotState / JointState / WrenchStamped of one robot (hot path).

    The constant fields (names, robot id, frames) are set once; :meth:`fill` writes the
    per-tick ones. Publishing serialises synchronously, so re-using the objects tick after
    tick is safe and saves the message constructors (~a third of a tick's cost at 1 kHz).
    """

    def __init__(self, robot: RobotSpec, frame_id: str = '') -> None:
        self.robot = robot
        self.state = RobotState()
        self.state.header.frame_id = frame_id
        self.state.robot = robot.name
        self.state.name = list(robot.joint_names)
        self.state.sensor_name = list(robot.sensor_names)
        self.state.task_name = list(robot.task_names)
        self.joints = JointState()
        self.joints.name = list(robot.joint_names)
        self.wrench = WrenchStamped()
        self.wrench.header.frame_id = f'{robot.name}_sensor'
        self._fields = [tuple(p.split('.')) for p in WRENCH_FIELDS.get(robot.name, ())]
        self._fixed: FixedMessage | None = None
        self._floats = np.zeros(0, dtype=np.intp)

    #: RobotState fields written from the SimState field of the same name each tick.
    ARRAYS = ('position', 'velocity', 'effort', 'interaction', 'motor_current',
              'sensor_value', 'task_position', 'task_velocity', 'patient_effort',
              'disturbance')
    COUNTS = ('status', 'commands_rejected', 'watchdog_trips', 'deadline_misses')

    def state_bytes(self, state: SimState, stamp_ns: int) -> bytes:
        """RobotState of tick ``state`` stamped ``stamp_ns`` (ns), serialized: the numbers
        are written into a fixed CDR layout (:mod:`rehab_sim.fixed_cdr`) instead of a
        message object. A shape the layout does not have (an array of another length)
        re-plans it from a filled message."""
        fixed = self._fixed
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        try:
            if fixed is None:
                raise ValueError('no layout yet')
            fixed.set('header.stamp.sec', sec)
            fixed.set('header.stamp.nanosec', nsec)
            fixed.set('tick', state.tick)
            fixed.set_floats(self._floats, np.concatenate(
                [getattr(state, name) for name in self.ARRAYS]))
            for name in self.COUNTS:
                fixed.set(name, getattr(state, name))
        except ValueError:
            self.fill(state, Time(sec=sec, nanosec=nsec))
            fixed = self._fixed = FixedMessage(self.state)
            self._floats = fixed.float_positions(self.ARRAYS)
        return fixed.data()

    def fill(self, state: SimState, stamp: Time) -> None:
        """Write tick ``state`` with ``stamp`` into the three messages."""
        msg = self.state
        msg.header.stamp = stamp
        msg.tick = int(state.tick)
        msg.position = state.position.tolist()
        msg.velocity = state.velocity.tolist()
        msg.effort = state.effort.tolist()
        msg.interaction = state.interaction.tolist()
        msg.motor_current = state.motor_current.tolist()
        msg.sensor_value = state.sensor_value.tolist()
        msg.task_position = state.task_position.tolist()
        msg.task_velocity = state.task_velocity.tolist()
        msg.patient_effort = state.patient_effort.tolist()
        msg.disturbance = state.disturbance.tolist()
        msg.status = int(state.status)
        msg.commands_rejected = int(state.commands_rejected)
        msg.watchdog_trips = int(state.watchdog_trips)
        msg.deadline_misses = int(state.deadline_misses)
        js = self.joints
        js.header.stamp = stamp
        js.position = msg.position
        js.velocity = msg.velocity
        js.effort = msg.effort
        w = self.wrench
        w.header.stamp = stamp
        for (group, axis), value in zip(self._fields, msg.sensor_value, strict=False):
            setattr(getattr(w.wrench, group), axis, value)
