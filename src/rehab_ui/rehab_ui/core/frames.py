"""What the pages draw, as JSON-ready dicts (plain numbers in, plain dicts out).

* :func:`robot_view`: the static description of a robot a page needs to draw it (joints,
  limits, task coordinates, the view that draws it, segment lengths).
* :func:`frame`: one decimated update: the newest robot state and target with their robot
  time stamps, the supervisor's state; the page interpolates between frames.
* :func:`metrics_block`, :func:`alarms`, :func:`recorder_status`: the console's panels.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rehab_ui.core.decimate import round_value, round_values

__all__ = ['VIEWS', 'JointInfo', 'RobotSample', 'TargetSample', 'alarms', 'frame',
           'metrics_block', 'recorder_status', 'robot_view', 'view_of']

#: Robot id -> the patient view that draws it.
VIEWS: dict[str, str] = {'elbow': 'elbow', 'rehabroby': 'rehabroby', 'finger': 'finger',
                         'planar_arm': 'reach', 'parallel4': 'reach', 'lowerlimb': 'leg'}

#: Segment lengths the views draw with when the robot spec gives none, m (seed 004: thigh
#: and shank 365-465 mm, foot 75-95 mm; seed 000: l = 0.15 m so the link is 0.30 m;
#: seed 003 ch. 5: upper arm 0.33 m, forearm 0.35 m).
DEFAULT_LENGTHS: dict[str, dict[str, float]] = {
    'elbow': {'upper_arm': 0.30, 'forearm': 0.30},
    'rehabroby': {'upper_arm': 0.30, 'forearm': 0.25},
    'planar_arm': {'upper_arm': 0.33, 'forearm': 0.35},
    'lowerlimb': {'thigh': 0.415, 'shank': 0.415, 'foot': 0.085},
}


def view_of(robot: str) -> str:
    return VIEWS.get(robot, 'generic')


@dataclass(frozen=True)
class JointInfo:
    name: str
    kind: str            # revolute | prismatic
    lower: float         # rad | m
    upper: float
    effort_limit: float  # N*m | N
    velocity_limit: float
    flexion_sign: float = 1.0


def robot_view(robot: str, joints: Sequence[JointInfo], task_names: Sequence[str],
               control_rate: float, lengths: Mapping[str, float] | None = None
               ) -> dict[str, Any]:
    """The ``robot`` block of the hello message."""
    seg = dict(DEFAULT_LENGTHS.get(robot, {}))
    seg.update({k: float(v) for k, v in (lengths or {}).items()})
    return {
        'name': robot, 'view': view_of(robot), 'control_rate': float(control_rate),
        'joints': [{'name': j.name, 'kind': j.kind, 'lower': j.lower, 'upper': j.upper,
                    'effort_limit': j.effort_limit, 'velocity_limit': j.velocity_limit,
                    'flexion_sign': j.flexion_sign,
                    'unit': 'm' if j.kind == 'prismatic' else 'rad',
                    'effort_unit': 'N' if j.kind == 'prismatic' else 'N*m'} for j in joints],
        'task_names': list(task_names), 'lengths': seg,
    }


@dataclass(frozen=True)
class RobotSample:
    """One robot_state, as plain numbers (robot time ``t`` in s)."""

    t: float
    tick: int
    robot: str
    position: Sequence[float]
    velocity: Sequence[float]
    effort: Sequence[float]
    interaction: Sequence[float]
    task_position: Sequence[float] = ()
    sensor_value: Sequence[float] = ()
    status: int = 0


@dataclass(frozen=True)
class TargetSample:
    t: float
    space: int           # 0 joint, 1 task
    names: Sequence[str]
    position: Sequence[float]
    velocity: Sequence[float]
    active: bool
    progress: float
    segment: int
    kind: str


def frame(seq: int, wall: float, robot: RobotSample | None, target: TargetSample | None,
          supervisor: Mapping[str, Any] | None, at_rest: bool | None = None
          ) -> dict[str, Any]:
    """One update for the pages. ``wall`` is the server's monotonic time (s) at sending:
    the page maps it to its own clock to interpolate between frames."""
    out: dict[str, Any] = {'type': 'frame', 'seq': int(seq), 'wall': round(wall, 6)}
    if robot is not None:
        out['robot'] = {
            't': round(robot.t, 6), 'tick': int(robot.tick),
            'q': round_values(robot.position), 'qd': round_values(robot.velocity),
            'effort': round_values(robot.effort),
            'interaction': round_values(robot.interaction),
            'task': round_values(robot.task_position),
            'sensor': round_values(robot.sensor_value), 'status': int(robot.status),
        }
        if at_rest is not None:
            out['robot']['at_rest'] = bool(at_rest)
    if target is not None:
        out['target'] = {
            't': round(target.t, 6), 'space': int(target.space), 'names': list(target.names),
            'q': round_values(target.position), 'qd': round_values(target.velocity),
            'active': bool(target.active), 'progress': round_value(target.progress, 4),
            'segment': int(target.segment), 'kind': target.kind,
        }
    if supervisor is not None:
        out['supervisor'] = dict(supervisor)
    return out


#: Metric name prefixes shown first in the console (seed 000 P/ROM/S/W, seed 002 error and
#: assistances, seed 003 success rate).
KEY_METRICS = ('success_rate', 'position_error_rms', 'task_error_rms', 'assistance_count',
               'motor_function_index', 'rom_max', 'strength', 'work')


def metrics_block(names: Sequence[str], values: Sequence[float], units: Sequence[str],
                  scope: int, index: int) -> dict[str, Any]:
    """The newest metrics message, key metrics first."""
    rows = []
    for n, v, u in zip(names, values, list(units) + [''] * (len(names) - len(units)),
                       strict=False):
        rank = next((i for i, k in enumerate(KEY_METRICS) if n == k or n.startswith(k + '.')),
                    len(KEY_METRICS))
        rows.append((rank, n, round_value(float(v)), u))
    rows.sort(key=lambda r: (r[0], r[1]))
    return {'type': 'metrics', 'scope': int(scope), 'index': int(index),
            'values': [{'name': n, 'value': v, 'unit': u, 'key': r < len(KEY_METRICS)}
                       for r, n, v, u in rows]}


#: DiagnosticStatus levels.
LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


def alarms(statuses: Iterable[tuple[str, int, str]]) -> list[dict[str, Any]]:
    """``(name, level, message)`` of /diagnostics -> the alarms (level WARN or worse)."""
    out = []
    for name, level, message in statuses:
        if int(level) >= 1:
            out.append({'name': name, 'level': LEVELS.get(int(level), str(level)),
                        'message': message})
    return out


def recorder_status(message: str, level: int, values: Mapping[str, str],
                    bag_bytes: int | None) -> dict[str, Any]:
    """The recorder's /diagnostics status -> recording status (totals over its topics)."""
    received = written = dropped = 0
    for key, value in values.items():
        try:
            n = int(value)
        except ValueError:
            continue
        if key.endswith('/received'):
            received += n
        elif key.endswith('/written'):
            written += n
        elif key.endswith('/dropped'):
            dropped += n
    lost = dropped
    return {'state': message, 'level': LEVELS.get(int(level), str(level)),
            'file': values.get('file', ''), 'bytes': bag_bytes,
            'received': received, 'written': written, 'lost': lost,
            'recording': message == 'recording' or message == 'messages dropped'}


def finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None
