"""Message <-> core conversion for the rehab_control nodes: the only place both worlds meet.

Incoming messages are validated here (:class:`MessageError` names what is wrong); the node
shells count and reject malformed ones. Times are float seconds of the message stamps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from rehab_control.core.base import FloatArray
from rehab_control.core.samples import (
    RobotSample,
    SampleError,
    TargetSample,
    control_input,
)
from rehab_interfaces.msg import (
    ControllerStatus,
    EffortCommand,
    Note,
    NoteArray,
    RobotState,
    SessionState,
    Target,
)
from rehab_sim.fixed_cdr import FixedMessage

__all__ = [
    'MessageError',
    'RobotSample',
    'SampleError',
    'CommandMessages',
    'TargetMessages',
    'TargetSample',
    'key_to_stamp',
    'control_input',
    'controller_status',
    'diagnostic_status',
    'effort_command',
    'note_array',
    'robot_sample',
    'session_state',
    'stamp_key',
    'stamp_to_sec',
    'sec_to_stamp',
    'target_message',
    'target_sample',
]


class MessageError(SampleError):
    """A received message is malformed (wrong names or lengths, non-finite values)."""


def stamp_to_sec(stamp: Time) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def stamp_key(stamp: Time) -> tuple[int, int]:
    """Exact key of a stamp (for matching a Target to its RobotState)."""
    return (int(stamp.sec), int(stamp.nanosec))


def sec_to_stamp(t: float) -> Time:
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nsec)


def _arr(values: Sequence[float], n: int, label: str, allow_empty: bool = False) -> FloatArray:
    arr = np.asarray(values, dtype=float)
    if arr.size == 0 and allow_empty:
        return np.zeros(n)
    if arr.shape != (n,):
        raise MessageError(f'{label}: {arr.size} values for {n} names')
    if not np.all(np.isfinite(arr)):
        raise MessageError(f'{label}: non-finite value')
    return arr


def robot_sample(msg: RobotState, names: Sequence[str] | None = None) -> RobotSample:
    """Validate a RobotState (against the expected joint ``names`` if given)."""
    got = tuple(msg.name)
    if names is not None and got != tuple(names):
        raise MessageError(f'robot_state joint names {list(got)} != expected {list(names)}')
    n = len(got)
    if n == 0:
        raise MessageError('robot_state has no joints')
    tn = tuple(msg.task_name)
    return RobotSample(
        t=stamp_to_sec(msg.header.stamp),
        key=stamp_key(msg.header.stamp),
        tick=int(msg.tick),
        names=got,
        position=_arr(msg.position, n, 'robot_state.position'),
        velocity=_arr(msg.velocity, n, 'robot_state.velocity'),
        effort=_arr(msg.effort, n, 'robot_state.effort', allow_empty=True),
        interaction=_arr(msg.interaction, n, 'robot_state.interaction', allow_empty=True),
        task_names=tn,
        task_position=_arr(msg.task_position, len(tn), 'robot_state.task_position',
                           allow_empty=True),
        task_velocity=_arr(msg.task_velocity, len(tn), 'robot_state.task_velocity',
                           allow_empty=True),
        status=int(msg.status),
    )


def target_sample(msg: Target) -> TargetSample:
    names = tuple(msg.name)
    n = len(names)
    if n == 0:
        raise MessageError('target has no coordinates')
    if msg.space not in (Target.SPACE_JOINT, Target.SPACE_TASK):
        raise MessageError(f'target.space {msg.space} is neither SPACE_JOINT nor SPACE_TASK')
    return TargetSample(
        t=stamp_to_sec(msg.header.stamp),
        key=stamp_key(msg.header.stamp),
        space=int(msg.space),
        names=names,
        position=_arr(msg.position, n, 'target.position'),
        velocity=_arr(msg.velocity, n, 'target.velocity', allow_empty=True),
        acceleration=_arr(msg.acceleration, n, 'target.acceleration', allow_empty=True),
        active=bool(msg.active),
        progress=float(msg.progress),
        segment=int(msg.segment),
        kind=str(msg.kind),
    )


def effort_command(state_msg: RobotState, names: Sequence[str], effort: FloatArray,
                   controller: str, state: int, mode: int) -> EffortCommand:
    """The command answering ``state_msg`` (same header stamp and tick)."""
    cmd = EffortCommand()
    cmd.header.stamp = state_msg.header.stamp
    cmd.header.frame_id = state_msg.header.frame_id
    cmd.tick = state_msg.tick
    cmd.name = list(names)
    cmd.effort = [float(v) for v in effort]
    cmd.controller = controller
    cmd.state = int(state)
    cmd.mode = int(mode)
    return cmd


class CommandMessages:
    """The EffortCommand of one controller, written into a fixed CDR layout per tick
    (:mod:`rehab_sim.fixed_cdr`: the bytes rclpy would write, at a fraction of the cost).
    The layout is re-planned when the frame id changes."""

    def __init__(self, names: Sequence[str], controller: str) -> None:
        self.names = list(names)
        self.controller = controller
        self._fixed: FixedMessage | None = None
        self._frame_id = ''

    def data(self, key: tuple[int, int], frame_id: str, tick: int, effort: FloatArray,
             state: int, mode: int) -> bytes:
        """The command answering the state stamped ``key`` (sec, nanosec), tick ``tick``."""
        fixed = self._fixed
        if fixed is None or frame_id != self._frame_id:
            proto = EffortCommand()
            proto.header.frame_id = frame_id
            proto.name = self.names
            proto.effort = [0.0] * len(self.names)
            proto.controller = self.controller
            fixed = self._fixed = FixedMessage(proto)
            self._frame_id = frame_id
        fixed.set('header.stamp.sec', key[0])
        fixed.set('header.stamp.nanosec', key[1])
        fixed.set('tick', tick)
        fixed.set('effort', effort)
        fixed.set('state', state)
        fixed.set('mode', mode)
        return fixed.data()


class TargetMessages:
    """The Target of one trajectory, written into a fixed CDR layout per tick (the layout
    of its names, kind and trial; see :class:`CommandMessages`)."""

    def __init__(self, space: int, names: Sequence[str], trial: int, kind: str) -> None:
        proto = Target()
        proto.space = int(space)
        proto.name = list(names)
        zeros = [0.0] * len(proto.name)
        proto.position, proto.velocity, proto.acceleration = zeros, zeros, zeros
        proto.trial = int(trial)
        proto.kind = kind
        self._fixed = FixedMessage(proto)

    def data(self, key: tuple[int, int], pos: FloatArray, vel: FloatArray, acc: FloatArray,
             active: bool, progress: float, segment: int) -> bytes:
        fixed = self._fixed
        fixed.set('header.stamp.sec', key[0])
        fixed.set('header.stamp.nanosec', key[1])
        fixed.set('position', pos)
        fixed.set('velocity', vel)
        fixed.set('acceleration', acc)
        fixed.set('active', bool(active))
        fixed.set('progress', min(max(float(progress), 0.0), 1.0))
        fixed.set('segment', int(segment))
        return fixed.data()


def key_to_stamp(key: tuple[int, int]) -> Time:
    return Time(sec=int(key[0]), nanosec=int(key[1]))


def controller_status(stamp: Time, tick: int, controller: str, state: int, mode: int,
                      names: Sequence[str], error: FloatArray, reference: FloatArray,
                      assistance: FloatArray, parameters: Mapping[str, float],
                      saturated: bool, fault: bool, fault_reason: str,
                      compute_time: float) -> ControllerStatus:
    msg = ControllerStatus()
    msg.header.stamp = stamp
    msg.tick = int(tick)
    msg.controller = controller
    msg.state = int(state)
    msg.mode = int(mode)
    msg.name = list(names)
    msg.error = [float(v) for v in error]
    msg.reference = [float(v) for v in reference]
    msg.assistance_effort = [float(v) for v in assistance]
    msg.parameter_name = list(parameters.keys())
    msg.parameter_value = [float(v) for v in parameters.values()]
    msg.saturated = bool(saturated)
    msg.fault = bool(fault)
    msg.fault_reason = fault_reason
    msg.compute_time = float(compute_time)
    return msg


def target_message(stamp: Time, space: int, names: Sequence[str], pos: FloatArray,
                   vel: FloatArray, acc: FloatArray, active: bool, progress: float,
                   segment: int, trial: int, kind: str) -> Target:
    msg = Target()
    msg.header.stamp = stamp
    msg.space = int(space)
    msg.name = list(names)
    msg.position = [float(v) for v in pos]
    msg.velocity = [float(v) for v in vel]
    msg.acceleration = [float(v) for v in acc]
    msg.active = bool(active)
    msg.progress = float(min(max(progress, 0.0), 1.0))
    msg.segment = int(segment)
    msg.trial = int(trial)
    msg.kind = kind
    return msg


def note_array(stamp: Time, lookahead: float, notes: Sequence[object], t0: float
               ) -> NoteArray:
    """NoteArray of core notes; ``Note.time`` = ``t0`` + song time, i.e. on the robot clock
    (the same time base as every header stamp), so any node compares it with stamps."""
    msg = NoteArray()
    msg.header.stamp = stamp
    msg.lookahead = float(lookahead)
    for n in notes:
        m = Note()
        m.id = int(getattr(n, 'index'))  # noqa: B009
        m.time = float(t0 + float(getattr(n, 'time')))  # noqa: B009
        m.lane = int(getattr(n, 'lane'))  # noqa: B009
        m.target = float(getattr(n, 'target'))  # noqa: B009
        m.hold = float(getattr(n, 'hold'))  # noqa: B009
        m.blocked = bool(getattr(n, 'blocked'))  # noqa: B009
        msg.notes.append(m)
    return msg


def session_state(stamp: Time, state: int, mode: int, previous: int, reason: str,
                  session_id: str, protocol: str, subject_id: str, trial: int,
                  assistance_count: int, assistance_time: float, deviation: float,
                  blend: float) -> SessionState:
    msg = SessionState()
    msg.header.stamp = stamp
    msg.state = int(state)
    msg.mode = int(mode)
    msg.previous_state = int(previous)
    msg.reason = reason
    msg.session_id = session_id
    msg.protocol = protocol
    msg.subject_id = subject_id
    msg.trial = int(trial)
    msg.assistance_count = int(assistance_count)
    msg.assistance_time = float(assistance_time)
    msg.deviation = float(deviation)
    msg.blend = float(blend)
    return msg


def diagnostic_status(name: str, level: int | bytes, message: str, values: Mapping[str, object]
                      ) -> DiagnosticStatus:
    st = DiagnosticStatus()
    st.name = name
    st.level = level if isinstance(level, bytes) else bytes([level])
    st.message = message
    st.hardware_id = name
    st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    return st
