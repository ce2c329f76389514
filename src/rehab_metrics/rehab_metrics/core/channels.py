"""Force and torque sensor channels: what each one pushes along, and in which unit.

Seed 000's work index W = sum f_e * d(theta) multiplies the load cell's force by the angle of
the joint that force turns. On a robot with several joints every channel has its own joint:
RehabRoby's forearm cuff force turns the elbow, its upper-arm force the shoulder flexion;
the lower-limb robot's knee torque sensor acts on the knee; a hand or end-effector force acts
along the task coordinate of the same axis. :data:`SENSOR_CHANNELS` writes that mapping down
for every robot of :mod:`rehab_sim.core.robots` (a test checks it covers their sensors);
:func:`resolve_channels` applies it, with the analyzer's ``force_coordinates`` overrides
first and, for a channel nobody listed, a rule on its name (``<joint>_force``,
``<joint>_torque``), or the robot's only joint when it has one.

Units follow the channel: a force is in N, a moment (torque) in N*m; a force along an angle
gives N*rad (the seed's "J" is J per metre of lever arm), along a length J, a moment along an
angle J.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rehab_metrics.errors import MetricInputError

__all__ = ['ANGULAR_TASK', 'ChannelSpec', 'SENSOR_CHANNELS', 'parse_overrides',
           'resolve_channels', 'work_unit']

#: Task coordinates that are angles (rad); the others are lengths (m).
ANGULAR_TASK = frozenset({'roll', 'pitch', 'yaw'})

_MOMENT_SUFFIXES = ('_torque', '_moment', '_tx', '_ty', '_tz', '_mx', '_my', '_mz')
_NAME_SUFFIXES = ('_force', '_torque', '_moment')


@dataclass(frozen=True)
class ChannelSpec:
    """One sensor channel: its name, the joint or task coordinate it does work along ('' =
    none known: no work index) and whether it measures a moment (N*m) or a force (N)."""

    name: str
    coordinate: str
    moment: bool

    @property
    def unit(self) -> str:
        return 'N*m' if self.moment else 'N'


#: robot -> channel -> (coordinate, moment). Sources: rehab_sim.core.sim's sensor models
#: (each value is the person's effort along that coordinate, positive in its positive
#: direction): seed 000's tip load cell f_e (elbow angle); seed 002 Fig. 3.8's two press
#: sensors, forearm (elbow, theta4) and upper arm (shoulder flexion, theta2); seed 003's
#: finger forces (curl coordinate), hand force of the planar arm (x, y), end-effector wrench
#: of the parallel robot (x, y, z, yaw); seed 004's joint torque sensors.
SENSOR_CHANNELS: dict[str, dict[str, tuple[str, bool]]] = {
    'elbow': {'load_cell': ('elbow', False)},
    'rehabroby': {'elbow_force': ('elbow', False),
                  'shoulder_force': ('shoulder_flexion', False)},
    'finger': {'index_force': ('index', False), 'middle_force': ('middle', False)},
    'planar_arm': {'hand_fx': ('x', False), 'hand_fy': ('y', False)},
    'parallel4': {'ee_fx': ('x', False), 'ee_fy': ('y', False), 'ee_fz': ('z', False),
                  'ee_tz': ('yaw', True)},
    'lowerlimb': {'hip_torque': ('hip', True), 'knee_torque': ('knee', True),
                  'ankle_torque': ('ankle', True)},
}


def parse_overrides(text: str) -> dict[str, tuple[str, bool | None]]:
    """``'chan:coord[:N|N*m], ...'`` -> channel -> (coordinate, moment or None = by rule)."""
    out: dict[str, tuple[str, bool | None]] = {}
    for item in (p.strip() for p in text.split(',')):
        if not item:
            continue
        parts = [p.strip() for p in item.split(':')]
        if len(parts) not in (2, 3) or not parts[0]:
            raise MetricInputError(f"force_coordinates entry {item!r} is not "
                                   "'channel:coordinate[:N|N*m]'")
        moment: bool | None = None
        if len(parts) == 3:
            if parts[2] not in ('N', 'N*m'):
                raise MetricInputError(f'force_coordinates entry {item!r}: unit must be N or '
                                       'N*m')
            moment = parts[2] == 'N*m'
        out[parts[0]] = (parts[1], moment)
    return out


def _by_name(channel: str, coordinates: Sequence[str]) -> tuple[str, bool]:
    moment = channel.endswith(_MOMENT_SUFFIXES)
    for suffix in _NAME_SUFFIXES:
        if channel.endswith(suffix) and channel[:-len(suffix)] in coordinates:
            return channel[:-len(suffix)], moment
    return '', moment


def resolve_channels(robot: str, channels: Sequence[str], joints: Sequence[str],
                     task: Sequence[str], overrides: str = '') -> tuple[ChannelSpec, ...]:
    """The spec of each channel: overrides, then :data:`SENSOR_CHANNELS`, then the name
    (or the only joint of a one-joint robot).

    A coordinate that is neither one of ``joints`` nor of ``task`` is dropped ('' : no work
    index for that channel).
    """
    given = parse_overrides(overrides)
    table = SENSOR_CHANNELS.get(robot, {})
    known = [*joints, *task]
    out = []
    for ch in channels:
        coord, moment = _by_name(ch, known)
        if not coord and len(joints) == 1:
            coord = joints[0]      # one joint: every channel pushes along it
        if ch in table:
            coord, moment = table[ch]
        if ch in given:
            coord, forced = given[ch]
            moment = forced if forced is not None else moment
        out.append(ChannelSpec(ch, coord if coord in known else '', moment))
    return tuple(out)


def work_unit(moment: bool, angular: bool) -> str:
    """Unit of a work index: force or moment times an angle or a length."""
    if moment:
        return 'J' if angular else 'N*m*m'
    return 'N*rad' if angular else 'J'
