"""Messages -> the plain values of rehab_ui.core; the only place both worlds meet."""

from __future__ import annotations

from typing import Any

from rehab_ui.core.frames import RobotSample, TargetSample

__all__ = ['robot_sample', 'stamp_seconds', 'supervisor_block', 'target_sample']

STATE_NAMES = ('IDLE', 'INITIALIZING', 'READY', 'RUNNING', 'ASSISTING', 'PAUSED', 'ESTOP',
               'DONE', 'FAULT')
MODE_NAMES = ('passive', 'active_assist', 'resistive')


def stamp_seconds(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def robot_sample(msg: Any) -> RobotSample:
    return RobotSample(
        t=stamp_seconds(msg.header.stamp), tick=int(msg.tick), robot=str(msg.robot),
        position=list(msg.position), velocity=list(msg.velocity), effort=list(msg.effort),
        interaction=list(msg.interaction), task_position=list(msg.task_position),
        sensor_value=list(msg.sensor_value), status=int(msg.status))


def target_sample(msg: Any) -> TargetSample:
    return TargetSample(
        t=stamp_seconds(msg.header.stamp), space=int(msg.space), names=list(msg.name),
        position=list(msg.position), velocity=list(msg.velocity), active=bool(msg.active),
        progress=float(msg.progress), segment=int(msg.segment), kind=str(msg.kind))


def _name(table: tuple[str, ...], value: int) -> str:
    return table[value] if 0 <= value < len(table) else str(value)


def supervisor_block(msg: Any) -> dict[str, Any]:
    state = int(msg.state)
    return {
        't': stamp_seconds(msg.header.stamp), 'state': state,
        'name': _name(STATE_NAMES, state), 'previous': _name(STATE_NAMES,
                                                             int(msg.previous_state)),
        'mode': int(msg.mode), 'mode_name': _name(MODE_NAMES, int(msg.mode)),
        'reason': str(msg.reason), 'session_id': str(msg.session_id),
        'protocol': str(msg.protocol), 'subject_id': str(msg.subject_id),
        'trial': int(msg.trial), 'assistance_count': int(msg.assistance_count),
        'assistance_time': float(msg.assistance_time), 'deviation': float(msg.deviation),
        'blend': float(msg.blend),
    }


def note_block(note: Any) -> dict[str, Any]:
    return {'id': int(note.id), 'time': float(note.time), 'lane': int(note.lane),
            'target': float(note.target), 'hold': float(note.hold),
            'blocked': bool(note.blocked)}


def parameter_value(value: Any) -> Any:
    """rcl_interfaces/ParameterValue -> a Python value (None when not set)."""
    t = int(value.type)
    return {1: lambda: bool(value.bool_value), 2: lambda: int(value.integer_value),
            3: lambda: float(value.double_value), 4: lambda: str(value.string_value),
            6: lambda: [bool(v) for v in value.bool_array_value],
            7: lambda: [int(v) for v in value.integer_array_value],
            8: lambda: [float(v) for v in value.double_array_value],
            9: lambda: [str(v) for v in value.string_array_value]}.get(t, lambda: None)()
