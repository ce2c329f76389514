"""The hardware description of a robot on CANopen (YAML), validated, and its unit scaling.

ROS-free and CAN-free. :func:`parse_hardware` checks a loaded YAML mapping against a robot
of ``rehab_sim.core.robots`` and either returns a :class:`Hardware` or raises
:class:`HardwareError` listing every bad or missing entry as ``key: reason``. The format is
documented in docs/hardware.md; the shipped files are ``rehab_sim/canopen/config/*.yaml``.

Units: joint side SI (rad, rad/s, N*m; m, m/s, N for prismatic joints), motor side encoder
counts, counts/s, and the CiA 402 torque unit: per mille of the motor rated torque 0x6076.

Scaling of one joint (``direction`` d = +-1, ``zero_offset`` c0 counts at the joint's zero):

* counts per joint unit ``k = encoder_counts * gear_ratio / (2 pi)`` (revolute) or
  ``encoder_counts / lead`` (prismatic, lead = m per motor revolution);
* position counts ``c = c0 + d k q``, velocity counts/s ``v = d k q'``;
* joint effort per motor torque ``g = gear_ratio`` (revolute) or ``2 pi / lead``
  (prismatic); torque set-point ``t = round(1000 d tau / (g T_rated))`` per mille;
* motor current ``i = tau / (g K_t)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rehab_sim.core.robots import JointSpec, RobotSpec

from .pdo import IO_TPDO1, RPDO1, TPDO1, TPDO2, bus_load

FloatArray = npt.NDArray[np.float64]

__all__ = [
    'BusConfig',
    'Hardware',
    'HardwareError',
    'JointHardware',
    'JointScaling',
    'SensorChannel',
    'parse_hardware',
]

VELOCITY_SOURCES = ('tpdo2', 'position')
SENSOR_SOURCES = ('io_node', 'topic', 'none')
WRENCH_FIELDS = tuple(f'{g}.{a}' for g in ('force', 'torque') for a in 'xyz')
#: The bus may carry at most this fraction of its capacity (worst-case bit stuffing; the
#: average is about ten points lower) in the control cycle, so SDO,
#: EMCY and heartbeats still get through (CiA recommends keeping the cyclic load well below
#: saturation).
MAX_BUS_LOAD = 0.9


class HardwareError(ValueError):
    """A hardware description that cannot be used; ``problems`` lists ``key: reason``."""

    def __init__(self, source: str, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        text = '\n  '.join(self.problems)
        super().__init__(f'{source}: {len(self.problems)} problem(s) in the hardware '
                         f'description:\n  {text}')


@dataclass(frozen=True)
class JointScaling:
    """Joint <-> drive unit conversions of one joint (module docstring)."""

    counts_per_unit: float
    effort_per_motor_torque: float
    rated_torque: float          # motor N*m (0x6076)
    torque_constant: float       # motor N*m/A
    direction: int
    zero_offset: int

    @property
    def rated_effort(self) -> float:
        """Joint effort of 1000 per mille, N*m | N."""
        return self.rated_torque * self.effort_per_motor_torque

    def counts(self, q: float) -> int:
        return int(round(self.zero_offset + self.direction * self.counts_per_unit * q))

    def position(self, counts: int) -> float:
        return self.direction * (counts - self.zero_offset) / self.counts_per_unit

    def velocity(self, counts_per_s: float) -> float:
        return self.direction * counts_per_s / self.counts_per_unit

    def velocity_counts(self, qd: float) -> int:
        return int(round(self.direction * self.counts_per_unit * qd))

    def torque_permille(self, effort: float) -> int:
        """The INT16 torque set-point of a joint effort (saturated at the INT16 range)."""
        p = round(1000.0 * self.direction * effort / self.rated_effort)
        return int(min(max(p, -32768), 32767))

    def effort(self, permille: int) -> float:
        return self.direction * permille * self.rated_effort / 1000.0

    def current(self, effort: float) -> float:
        return effort / (self.effort_per_motor_torque * self.torque_constant)


@dataclass(frozen=True)
class JointHardware:
    """One joint's drive."""

    name: str
    node_id: int
    eds: Path
    scaling: JointScaling
    lower: float
    upper: float
    effort_limit: float
    velocity_limit: float
    brake: bool
    hold_velocity: float          # profile velocity of the position-hold fallback

    def position_limit_counts(self) -> tuple[int, int]:
        """0x607D software position limits (min, max counts), ordered."""
        a, b = self.scaling.counts(self.lower), self.scaling.counts(self.upper)
        return (min(a, b), max(a, b))

    def max_torque_permille(self) -> int:
        """0x6072: the joint's effort limit in per mille of the rated torque (rounded up)."""
        return int(math.ceil(1000.0 * self.effort_limit / self.scaling.rated_effort - 1e-9))


@dataclass(frozen=True)
class SensorChannel:
    """One raw force/torque channel of the robot (RobotState.sensor_name order)."""

    name: str
    source: str                    # io_node | topic | none
    node_id: int = 0               # io_node
    eds: Path | None = None        # io_node
    channel: int = 0               # io_node: analogue input 0x6401:channel (1..4)
    scale: float = 1.0             # io_node: N | N*m per count
    offset: int = 0                # io_node: counts at zero
    topic: str = ''                # topic: a geometry_msgs/WrenchStamped topic
    field: str = ''                # topic: force.x ... torque.z
    joint: str = ''                # interaction: the joint this channel acts on ('' none)
    lever_arm: float = 0.0         # interaction (joint units) = lever_arm * value

    def value(self, counts: int) -> float:
        return (counts - self.offset) * self.scale

    def counts(self, value: float) -> int:
        return int(min(max(round(value / self.scale + self.offset), -32768), 32767))


@dataclass(frozen=True)
class BusConfig:
    interface: str
    channel: str
    bitrate: int


@dataclass(frozen=True)
class Hardware:
    """A validated hardware description."""

    robot: RobotSpec               # the robot with the (narrower) limits of this hardware
    source: str
    bus: BusConfig
    joints: tuple[JointHardware, ...]
    sensors: tuple[SensorChannel, ...]
    velocity_source: str
    pdo_timeout: float             # fraction of the SYNC period the TPDOs may take
    late_pdo_limit: int            # consecutive late cycles of one node -> fault
    heartbeat_producer_ms: int
    heartbeat_consumer_ms: int
    drive_rpdo_timeout_ms: int     # the drives' own set-point watchdog
    boot_timeout: float            # s for every node to answer at start-up
    bus_load: float                # worst-case cyclic load at the control rate

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(j.node_id for j in self.joints)

    @property
    def io_nodes(self) -> tuple[int, ...]:
        return tuple(sorted({s.node_id for s in self.sensors if s.source == 'io_node'}))

    def interaction(self, sensor_values: FloatArray) -> FloatArray:
        """Joint-space interaction from the raw channels (joints without one read 0)."""
        out = np.zeros(self.robot.n_joints)
        names = self.robot.joint_names
        for ch, v in zip(self.sensors, sensor_values, strict=True):
            if ch.joint:
                out[names.index(ch.joint)] += ch.lever_arm * float(v)
        return out


class _Reader:
    """Reads typed entries of a mapping and collects every problem as ``key: reason``."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def bad(self, key: str, reason: str) -> None:
        self.problems.append(f'{key}: {reason}')

    def mapping(self, data: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(data, Mapping):
            self.bad(key, f'must be a mapping, got {type(data).__name__}')
            return {}
        return data

    def get(self, data: Mapping[str, Any], name: str, key: str, kind: type, *,
            default: Any = None, check: Any = None, what: str = '') -> Any:
        full = f'{key}.{name}' if key else name
        if name not in data:
            if default is None:
                self.bad(full, 'missing')
            return default
        value = data[name]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind is int and isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            self.bad(full, f'must be {kind.__name__}, got {value!r}')
            return default
        if isinstance(value, float) and not math.isfinite(value):
            self.bad(full, f'must be finite, got {value!r}')
            return default
        if check is not None and not check(value):
            self.bad(full, f'{what}, got {value!r}')
            return default
        return value

    def unknown(self, data: Mapping[str, Any], key: str, known: Sequence[str]) -> None:
        for name in data:
            if name not in known:
                self.bad(f'{key}.{name}' if key else str(name),
                         f'unknown entry (valid: {", ".join(known)})')


def _eds_path(r: _Reader, name: Any, key: str, base_dir: Path, eds_dirs: Sequence[Path]
              ) -> Path | None:
    if not isinstance(name, str) or not name:
        r.bad(key, 'missing (an EDS file name)')
        return None
    for d in (base_dir, *eds_dirs):
        p = (d / name).resolve()
        if p.is_file():
            return p
    r.bad(key, f'EDS file {name!r} not found next to the description or in '
               f'{", ".join(str(d) for d in eds_dirs) or "the package"}')
    return None


def _joint(r: _Reader, data: Any, key: str, spec: JointSpec, base_dir: Path,
           eds_dirs: Sequence[Path]) -> JointHardware | None:
    d = r.mapping(data, key)
    if not d:
        return None
    r.unknown(d, key, ('name', 'node_id', 'eds', 'gear_ratio', 'lead', 'torque_constant',
                       'rated_torque', 'encoder_counts', 'direction', 'zero_offset',
                       'limits', 'brake', 'hold_velocity'))
    n0 = len(r.problems)
    name = r.get(d, 'name', key, str)
    if name is not None and name != spec.name:
        r.bad(f'{key}.name', f"must be {spec.name!r} (the robot's joint order), got {name!r}")
    node_id = r.get(d, 'node_id', key, int, check=lambda v: 1 <= v <= 127,
                    what='a CANopen node id is 1..127')
    eds = _eds_path(r, d.get('eds'), f'{key}.eds', base_dir, eds_dirs)
    positive: dict[str, Any] = {'check': lambda v: v > 0.0, 'what': 'must be > 0'}
    if spec.kind == 'revolute':
        if 'lead' in d:
            r.bad(f'{key}.lead', 'applies to prismatic joints; a revolute joint has gear_ratio')
        gear = r.get(d, 'gear_ratio', key, float, **positive)
        ratio = gear
        counts_scale = None if gear is None else gear / (2.0 * math.pi)
    else:
        if 'gear_ratio' in d:
            r.bad(f'{key}.gear_ratio', 'applies to revolute joints; a prismatic joint has lead')
        lead = r.get(d, 'lead', key, float, **positive)
        ratio = None if lead is None else 2.0 * math.pi / lead
        counts_scale = None if lead is None else 1.0 / lead
    kt = r.get(d, 'torque_constant', key, float, **positive)
    rated = r.get(d, 'rated_torque', key, float, **positive)
    cpr = r.get(d, 'encoder_counts', key, int, check=lambda v: v > 0, what='must be > 0')
    direction = r.get(d, 'direction', key, int, check=lambda v: v in (1, -1),
                      what='must be 1 or -1')
    zero = r.get(d, 'zero_offset', key, int, default=0,
                 check=lambda v: -2 ** 31 <= v < 2 ** 31, what='must fit INT32')
    lim = r.mapping(d.get('limits', {}), f'{key}.limits')
    r.unknown(lim, f'{key}.limits', ('lower', 'upper', 'effort', 'velocity'))
    lk = f'{key}.limits'
    lower = r.get(lim, 'lower', lk, float, default=spec.lower)
    upper = r.get(lim, 'upper', lk, float, default=spec.upper)
    effort = r.get(lim, 'effort', lk, float, default=spec.effort_limit, **positive)
    velocity = r.get(lim, 'velocity', lk, float, default=spec.velocity_limit, **positive)
    if lower is not None and lower < spec.lower - 1e-12:
        r.bad(f'{lk}.lower', f"{lower} is below the robot's limit {spec.lower:.6g}")
    if upper is not None and upper > spec.upper + 1e-12:
        r.bad(f'{lk}.upper', f"{upper} is above the robot's limit {spec.upper:.6g}")
    if lower is not None and upper is not None and not lower < upper:
        r.bad(lk, f'lower {lower} must be below upper {upper}')
    if effort is not None and effort > spec.effort_limit + 1e-12:
        r.bad(f'{lk}.effort', f"{effort} is above the robot's limit {spec.effort_limit:.6g}")
    if velocity is not None and velocity > spec.velocity_limit + 1e-12:
        r.bad(f'{lk}.velocity', f"{velocity} is above the robot's limit "
                                f'{spec.velocity_limit:.6g}')
    brake = r.get(d, 'brake', key, bool)
    hold_v = r.get(d, 'hold_velocity', key, float, default=0.25 * float(velocity or 1.0),
                   **positive)
    if len(r.problems) > n0 or None in (node_id, eds, ratio, kt, rated, cpr, direction, brake,
                                        effort, velocity, counts_scale, lower, upper):
        return None
    assert counts_scale is not None and ratio is not None and eds is not None
    scaling = JointScaling(counts_per_unit=cpr * counts_scale, effort_per_motor_torque=ratio,
                           rated_torque=rated, torque_constant=kt, direction=direction,
                           zero_offset=zero)
    for label, q in (('lower', lower), ('upper', upper)):
        if not -2 ** 31 <= scaling.counts(q) < 2 ** 31:
            r.bad(f'{lk}.{label}', f'{q} is {scaling.counts(q)} counts, outside INT32')
    if effort > 32.767 * scaling.rated_effort:
        r.bad(f'{key}.rated_torque', f'the effort limit {effort:.6g} is above 32767 per mille '
                                     f'of the rated joint torque {scaling.rated_effort:.6g}')
    if scaling.rated_effort / 1000.0 > 0.01 * effort:
        r.bad(f'{key}.rated_torque', f'1 per mille of the rated joint torque '
                                     f'({scaling.rated_effort / 1000:.3g}) is coarser than 1 % '
                                     f'of the effort limit {effort:.6g}')
    if math.isfinite(spec.torque_constant):
        joint_kt = kt * ratio
        if abs(joint_kt - spec.torque_constant) > 0.01 * spec.torque_constant:
            r.bad(f'{key}.torque_constant', f'{kt} x transmission {ratio:.6g} = {joint_kt:.6g} '
                                            f'per A at the joint, the robot table says '
                                            f'{spec.torque_constant:.6g} (RobotState.'
                                            'motor_current would be wrong)')
    return JointHardware(name=spec.name, node_id=node_id, eds=eds, scaling=scaling,
                         lower=lower, upper=upper, effort_limit=effort, velocity_limit=velocity,
                         brake=brake, hold_velocity=hold_v)


def _sensor(r: _Reader, data: Any, key: str, robot: RobotSpec, base_dir: Path,
            eds_dirs: Sequence[Path]) -> SensorChannel | None:
    d = r.mapping(data, key)
    if not d:
        return None
    n0 = len(r.problems)
    name = r.get(d, 'name', key, str)
    source = r.get(d, 'source', key, str, check=lambda v: v in SENSOR_SOURCES,
                   what=f'must be one of {", ".join(SENSOR_SOURCES)}')
    common = ('name', 'source', 'joint', 'lever_arm')
    joint = r.get(d, 'joint', key, str, default='')
    if joint and joint not in robot.joint_names:
        r.bad(f'{key}.joint', f'{joint!r} is not a joint of {robot.name} '
                              f'({", ".join(robot.joint_names)})')
    lever = r.get(d, 'lever_arm', key, float, default=0.0)
    if joint and 'lever_arm' not in d:
        r.bad(f'{key}.lever_arm', f'missing (joint {joint!r} needs the lever arm)')
    if source == 'io_node':
        r.unknown(d, key, (*common, 'node_id', 'eds', 'channel', 'scale', 'offset'))
        node_id = r.get(d, 'node_id', key, int, check=lambda v: 1 <= v <= 127,
                        what='a CANopen node id is 1..127')
        eds = _eds_path(r, d.get('eds'), f'{key}.eds', base_dir, eds_dirs)
        channel = r.get(d, 'channel', key, int, check=lambda v: 1 <= v <= len(IO_TPDO1.objects),
                        what=f'analogue inputs are 1..{len(IO_TPDO1.objects)}')
        scale = r.get(d, 'scale', key, float, check=lambda v: v != 0.0, what='must not be 0')
        offset = r.get(d, 'offset', key, int, default=0)
        if len(r.problems) > n0 or None in (name, node_id, eds, channel, scale):
            return None
        return SensorChannel(name=name, source=source, node_id=node_id, eds=eds,
                             channel=channel, scale=scale, offset=offset, joint=joint,
                             lever_arm=lever)
    if source == 'topic':
        r.unknown(d, key, (*common, 'topic', 'field', 'scale'))
        topic = r.get(d, 'topic', key, str, check=bool, what='must not be empty')
        field = r.get(d, 'field', key, str, check=lambda v: v in WRENCH_FIELDS,
                      what=f'must be one of {", ".join(WRENCH_FIELDS)}')
        scale = r.get(d, 'scale', key, float, default=1.0)
        if len(r.problems) > n0 or None in (name, topic, field):
            return None
        return SensorChannel(name=name, source=source, topic=topic, field=field, scale=scale,
                             joint=joint, lever_arm=lever)
    r.unknown(d, key, common)
    if len(r.problems) > n0 or name is None or source is None:
        return None
    return SensorChannel(name=name, source='none', joint=joint, lever_arm=lever)


def parse_hardware(data: Any, robot: RobotSpec, *, source: str = '<hardware>',
                   base_dir: Path | None = None, eds_dirs: Sequence[Path] = (),
                   control_rate: float | None = None) -> Hardware:
    """Validate a loaded hardware description against ``robot``.

    Args:
        data: the YAML document (a mapping).
        robot: the robot it describes (joint order, limits, sensors, torque constants).
        source: name for messages (the file path).
        base_dir: directory EDS names are relative to (default: the working directory).
        eds_dirs: further directories searched for EDS files (the package's).
        control_rate: the SYNC rate, Hz (default: the robot's control rate); checks the
            bus load.

    Raises:
        HardwareError: every bad or missing entry, as ``key: reason``.
    """
    r = _Reader()
    base = base_dir or Path.cwd()
    top = r.mapping(data, '<top>')
    r.unknown(top, '', ('robot', 'bus', 'joints', 'sensors', 'velocity_source', 'sync',
                        'heartbeat', 'drive_rpdo_timeout_ms', 'boot_timeout'))
    name = r.get(top, 'robot', '', str)
    if name is not None and name != robot.name:
        r.bad('robot', f'the description is for {name!r}, the driver runs {robot.name!r}')
    bus_d = r.mapping(top.get('bus', {}), 'bus')
    if 'bus' not in top:
        r.bad('bus', 'missing')
    r.unknown(bus_d, 'bus', ('interface', 'channel', 'bitrate'))
    interface = r.get(bus_d, 'interface', 'bus', str, check=bool, what='must not be empty')
    channel = r.get(bus_d, 'channel', 'bus', str, check=bool, what='must not be empty')
    bitrate = r.get(bus_d, 'bitrate', 'bus', int, check=lambda v: 10_000 <= v <= 1_000_000,
                    what='classic CAN runs at 10 kbit/s .. 1 Mbit/s')
    vsrc = r.get(top, 'velocity_source', '', str, default='tpdo2',
                 check=lambda v: v in VELOCITY_SOURCES,
                 what=f'must be one of {", ".join(VELOCITY_SOURCES)}')
    sync = r.mapping(top.get('sync', {}), 'sync')
    r.unknown(sync, 'sync', ('pdo_timeout', 'late_pdo_limit'))
    pdo_timeout = r.get(sync, 'pdo_timeout', 'sync', float, default=0.6,
                        check=lambda v: 0.05 <= v <= 0.9, what='a fraction 0.05 .. 0.9 of the '
                                                                'SYNC period')
    late_limit = r.get(sync, 'late_pdo_limit', 'sync', int, default=3,
                       check=lambda v: 1 <= v <= 10000, what='must be 1 .. 10000 cycles')
    hb = r.mapping(top.get('heartbeat', {}), 'heartbeat')
    r.unknown(hb, 'heartbeat', ('producer_ms', 'consumer_ms'))
    producer = r.get(hb, 'producer_ms', 'heartbeat', int, default=10,
                     check=lambda v: 1 <= v <= 65535, what='must be 1 .. 65535 ms')
    consumer = r.get(hb, 'consumer_ms', 'heartbeat', int, default=40,
                     check=lambda v: 1 <= v <= 65535, what='must be 1 .. 65535 ms')
    if producer is not None and consumer is not None and consumer < 2 * producer:
        r.bad('heartbeat.consumer_ms', f'{consumer} ms must be at least twice the producer '
                                       f'time {producer} ms (one lost heartbeat is no fault)')
    rpdo_to = r.get(top, 'drive_rpdo_timeout_ms', '', int, default=50,
                    check=lambda v: 1 <= v <= 65535, what='must be 1 .. 65535 ms')
    boot = r.get(top, 'boot_timeout', '', float, default=5.0, check=lambda v: v > 0.0,
                 what='must be > 0 s')

    joints_d = top.get('joints')
    joints: list[JointHardware] = []
    if not isinstance(joints_d, list):
        r.bad('joints', f'missing (a list of {robot.n_joints} drives in the order '
                        f'{", ".join(robot.joint_names)})')
    elif len(joints_d) != robot.n_joints:
        r.bad('joints', f'{len(joints_d)} entries, {robot.name} has {robot.n_joints} joints '
                        f'({", ".join(robot.joint_names)})')
    else:
        for i, (jd, spec) in enumerate(zip(joints_d, robot.joints, strict=True)):
            j = _joint(r, jd, f'joints[{i}]', spec, base, eds_dirs)
            if j is not None:
                joints.append(j)
    sensors: list[SensorChannel] = []
    sens_d = top.get('sensors')
    if not isinstance(sens_d, list):
        r.bad('sensors', f'missing (one entry per raw channel: '
                         f'{", ".join(robot.sensor_names)}; source none where there is none)')
    else:
        for i, sd in enumerate(sens_d):
            s = _sensor(r, sd, f'sensors[{i}]', robot, base, eds_dirs)
            if s is not None:
                sensors.append(s)
        names = [s.get('name') if isinstance(s, Mapping) else None for s in sens_d]
        if names != list(robot.sensor_names):
            r.bad('sensors', f'names {names} must be {list(robot.sensor_names)} in this order')
    ids = [j.node_id for j in joints]
    io_ids = sorted({s.node_id for s in sensors if s.source == 'io_node'})
    for nid in sorted(set(ids)):
        if ids.count(nid) > 1:
            r.bad('joints', f'node id {nid} is used by {ids.count(nid)} drives')
    for nid in io_ids:
        if nid in ids:
            r.bad('sensors', f'node id {nid} is a drive and an I/O node')
    channels = [(s.node_id, s.channel) for s in sensors if s.source == 'io_node']
    if len(set(channels)) != len(channels):
        r.bad('sensors', 'two channels read the same analogue input')
    load = 0.0
    if not r.problems and bitrate is not None:
        rate = control_rate or robot.control_rate
        frames = [0] + [RPDO1.size, TPDO1.size] * len(joints)
        if vsrc == 'tpdo2':
            frames += [TPDO2.size] * len(joints)
        frames += [IO_TPDO1.size] * len(io_ids)
        load = bus_load(frames, rate, bitrate)
        if load > MAX_BUS_LOAD:
            r.bad('bus.bitrate', f'the cycle at {rate:g} Hz takes {100 * load:.0f} % of '
                                 f'{bitrate} bit/s worst case (limit {100 * MAX_BUS_LOAD:.0f} '
                                 '%): raise the bitrate, use velocity_source: position, '
                                 'or split the drives over two buses')
    if r.problems:
        raise HardwareError(source, r.problems)
    limited = replace(robot, joints=tuple(
        replace(spec, lower=j.lower, upper=j.upper, effort_limit=j.effort_limit,
                velocity_limit=j.velocity_limit) for spec, j in zip(robot.joints, joints,
                                                                     strict=True)))
    return Hardware(robot=limited, source=source,
                    bus=BusConfig(interface, channel, int(bitrate)), joints=tuple(joints),
                    sensors=tuple(sensors), velocity_source=vsrc, pdo_timeout=pdo_timeout,
                    late_pdo_limit=late_limit, heartbeat_producer_ms=producer,
                    heartbeat_consumer_ms=consumer, drive_rpdo_timeout_ms=rpdo_to,
                    boot_timeout=boot, bus_load=load)
