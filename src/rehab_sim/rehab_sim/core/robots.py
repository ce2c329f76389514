"""Robot specifications: joints, safety limits, rates and model files of every seed robot.

ROS-free and numpy-only. These numbers are the *safety limits* that the driver/simulator
and the supervisor both enforce (SPEC section 1); the MuJoCo models in ``models/`` carry the
same ROM as joint ranges and the same effort limits as actuator force ranges.

Units: revolute joints rad, rad/s, N*m; prismatic joints m, m/s, N. Where the seeds do not
give a number (velocity limits of the elbow, FINGER, planar arm, parallel robot and lower
limb; the planar arm's ROM and torques) the value chosen is stated in the joint's comment
and in ``RobotSpec.description``.

Sign conventions (``flexion_sign``: +1 if flexion is the positive joint direction):

* elbow: theta = 0 forearm hanging/extended, positive = flexion (seed 000 Fig. 3).
* rehabroby: the ROM table of seed 002 (SPEC 1.2) puts the elbow theta4 in -90..30 deg, so
  elbow flexion is the *negative* direction (flexion_sign -1): 90 deg of flexion is
  q4 = -pi/2. The other axes keep the seed's positive direction as flexion/abduction (+1).
* finger: x = 0 extended, positive = curl (flexion).
* lowerlimb: hip and knee positive = flexion; ankle positive = plantarflexion, so the ROM
  "20 deg dorsiflexion .. 45 deg plantarflexion" (SPEC 1.6) is -20..45 deg; flexion_sign of
  the ankle is +1 with "flexion" meaning plantarflexion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
JointKind = Literal['revolute', 'prismatic']

__all__ = [
    'JointSpec',
    'RobotSpec',
    'UnknownRobotError',
    'get_robot',
    'models_dir',
    'robot_names',
]


class UnknownRobotError(ValueError):
    """A robot name that is not one of :func:`robot_names`."""


def models_dir() -> Path:
    """Directory holding the MJCF models (``<robot>.xml``)."""
    return Path(__file__).resolve().parent.parent / 'models'


@dataclass(frozen=True)
class JointSpec:
    """One actuated joint of a robot with its safety limits.

    Attributes:
        name: joint name, identical to the MJCF joint and the RobotState ``name`` entry.
        kind: 'revolute' (rad, N*m) or 'prismatic' (m, N).
        lower: lower position limit, rad | m.
        upper: upper position limit, rad | m.
        effort_limit: maximum |effort| the driver applies, N*m | N (continuous rating).
        velocity_limit: maximum |velocity| before the driver damps, rad/s | m/s.
        flexion_sign: +1 if flexion is the positive direction, -1 otherwise.
        peak_effort: short-time peak rating of the actuator, N*m | N (information only;
            the driver clips at ``effort_limit``). NaN when not given.
        torque_constant: effort per motor current, N*m/A | N/A (RobotState.motor_current =
            effort / torque_constant); NaN where the robot reports no current.
    """

    name: str
    kind: JointKind
    lower: float
    upper: float
    effort_limit: float
    velocity_limit: float
    flexion_sign: float = 1.0
    peak_effort: float = math.nan
    torque_constant: float = math.nan

    def __post_init__(self) -> None:
        if self.kind not in ('revolute', 'prismatic'):
            raise ValueError(f'joint {self.name!r}: kind must be revolute|prismatic, '
                             f'got {self.kind!r}')
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            raise ValueError(f'joint {self.name!r}: need finite lower < upper, got '
                             f'{self.lower}..{self.upper}')
        if not (self.effort_limit > 0 and self.velocity_limit > 0):
            raise ValueError(f'joint {self.name!r}: effort and velocity limits must be > 0')
        if self.flexion_sign not in (1.0, -1.0):
            raise ValueError(f'joint {self.name!r}: flexion_sign must be +1 or -1')


@dataclass(frozen=True)
class RobotSpec:
    """A robot: its joints (fixed order), rates, model file and the names it publishes.

    Attributes:
        name: robot id (RobotState.robot).
        joints: actuated joints in RobotState order.
        control_rate: control / publishing rate, Hz.
        physics_dt: MuJoCo time step, s; ``1 / control_rate`` is an integer multiple of it.
        model_file: MJCF file (a template with ``{{param}}`` fields where lengths adjust).
        task_names: task-space coordinates published in RobotState.task_* (may be empty).
        sensor_names: raw force/torque channels published in RobotState.sensor_*.
        default_controller: controller registry name the seed pairs with this robot.
        description: what is modelled and which numbers were chosen.
        length_params: adjustable segment lengths, name -> (default, min, max) in m.
    """

    name: str
    joints: tuple[JointSpec, ...]
    control_rate: float
    physics_dt: float
    model_file: Path
    task_names: tuple[str, ...]
    sensor_names: tuple[str, ...]
    default_controller: str
    description: str
    length_params: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.joints:
            raise ValueError(f'robot {self.name!r} has no joints')
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ValueError(f'robot {self.name!r} has duplicate joint names {names}')
        ratio = 1.0 / (self.control_rate * self.physics_dt)
        if not (self.control_rate > 0 and self.physics_dt > 0 and abs(ratio - round(ratio)) < 1e-9
                and round(ratio) >= 1):
            raise ValueError(f'robot {self.name!r}: 1/control_rate must be an integer multiple '
                             f'of physics_dt ({self.control_rate} Hz, {self.physics_dt} s)')

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return int(round(1.0 / (self.control_rate * self.physics_dt)))

    @property
    def control_dt(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_rate

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def joint_kinds(self) -> tuple[str, ...]:
        return tuple(j.kind for j in self.joints)

    @property
    def lower(self) -> FloatArray:
        return np.array([j.lower for j in self.joints], dtype=np.float64)

    @property
    def upper(self) -> FloatArray:
        return np.array([j.upper for j in self.joints], dtype=np.float64)

    @property
    def effort_limit(self) -> FloatArray:
        return np.array([j.effort_limit for j in self.joints], dtype=np.float64)

    @property
    def velocity_limit(self) -> FloatArray:
        return np.array([j.velocity_limit for j in self.joints], dtype=np.float64)

    @property
    def flexion_sign(self) -> FloatArray:
        return np.array([j.flexion_sign for j in self.joints], dtype=np.float64)


def _deg(x: float) -> float:
    return math.radians(x)


def _rehabroby_joint(name: str, lo: float, hi: float, tau: float, vel_deg: float,
                     k_tr: float, sign: float = 1.0) -> JointSpec:
    return JointSpec(name, 'revolute', _deg(lo), _deg(hi), tau, _deg(vel_deg), sign,
                     torque_constant=k_tr)


def _build() -> dict[str, RobotSpec]:
    m = models_dir()
    specs = [
        RobotSpec(
            name='elbow',
            joints=(
                # Velocity limit not given by seed 000: 4 rad/s (~230 deg/s) is far above the
                # therapy speeds (2.09 rad in 14-20 s) and bounds a runaway.
                JointSpec('elbow', 'revolute', 0.0, 2.09, 1.2, 4.0, 1.0),
            ),
            control_rate=1000.0,
            physics_dt=0.001,
            model_file=m / 'elbow.xml',
            task_names=(),
            sensor_names=('load_cell',),
            default_controller='free_regressor',
            description=(
                'Seed 000 1-DOF rotary impedance actuator: link 2l = 0.30 m (l = 0.15 m), '
                'arm + robot weight G = 1.5 N at l, I_R = 0.2 kg*m^2 (armature; '
                "K dt / I_R = 0.5 at 1 kHz for the seed's K = 100), "
                'B_R = 0.02 N*m*s/rad; tip load cell f_e = tau_int / (2 l).'),
        ),
        RobotSpec(
            name='rehabroby',
            joints=(
                _rehabroby_joint('shoulder_abduction', -135, 45, 34.9, 332.28, 3.96),
                _rehabroby_joint('shoulder_flexion', -135, 45, 23.35, 447.6, 2.77),
                _rehabroby_joint('shoulder_rotation', -90, 90, 90.44, 78.16, 16.0664),
                _rehabroby_joint('elbow', -90, 30, 34.9, 332.28, 1.98, -1.0),
                _rehabroby_joint('forearm', -90, 90, 53.4, 72.44, 16.7120),
                _rehabroby_joint('wrist', -50, 79, 8.5, 483.0, 2.59),
            ),
            control_rate=500.0,
            physics_dt=0.001,
            model_file=m / 'rehabroby.xml',
            task_names=(),
            sensor_names=('elbow_force', 'shoulder_force'),
            default_controller='admittance_dob',
            description=(
                'Seed 002 RehabRoby 6-DOF exoskeleton (SPEC 1.2): M-bar per axis as reflected '
                'inertia (armature), B_v as damping; two forearm press force sensors '
                '(elbow flexion and shoulder flexion directions). Adjustable upper arm '
                '0.26-0.40 m and forearm 0.20-0.30 m. Elbow flexion is negative.'),
            length_params={'upper_arm': (0.30, 0.26, 0.40), 'forearm': (0.25, 0.20, 0.30)},
        ),
        RobotSpec(
            name='finger',
            joints=(
                # Velocity limit not given: 1.5 m/s (a full 0.114 m curl in < 0.1 s).
                JointSpec('index', 'prismatic', 0.0, 0.114, 26.75, 1.5, 1.0, 91.9),
                JointSpec('middle', 'prismatic', 0.0, 0.114, 26.75, 1.5, 1.0, 91.9),
            ),
            control_rate=1000.0,
            physics_dt=0.001,
            model_file=m / 'finger.xml',
            task_names=(),
            sensor_names=('index_force', 'middle_force'),
            default_controller='rbf_aan',
            description=(
                'Seed 003 FINGER: two independent 1-DOF curl coordinates x in 0..0.114 m, '
                'backdrivable linear motors 26.75 N continuous (91.9 N peak), Coulomb '
                'friction 0.0137 N; a force sensor per finger.'),
        ),
        RobotSpec(
            name='planar_arm',
            joints=(
                # Not given by seed 003 ch. 5 (a simulation): ROM of a seated reaching arm,
                # torques ~2x what 0.15 m reaches in 1 s need, 6 rad/s.
                JointSpec('shoulder', 'revolute', _deg(-60.0), _deg(150.0), 30.0, 6.0, 1.0),
                JointSpec('elbow', 'revolute', 0.0, _deg(160.0), 20.0, 6.0, 1.0),
            ),
            control_rate=1000.0,
            physics_dt=0.001,
            model_file=m / 'planar_arm.xml',
            task_names=('x', 'y'),
            sensor_names=('hand_fx', 'hand_fy'),
            default_controller='internal_model',
            description=(
                'Seed 003 ch. 5 2-link planar arm (SPEC 1.5), no gravity: upper arm 2 kg, '
                '0.015 kg*m^2, 0.33 m; forearm 1.5 kg, 0.018 kg*m^2, 0.35 m; joint '
                'stiffness [[15,6],[6,15]] N*m/rad and viscosity [[2.5,1],[1,2.5]] N*m*s/rad '
                'as passive limb forces; end-effector robot at the hand, wrench at the '
                'hand sensor. Chosen: shoulder -60..150 deg 30 N*m, elbow 0..160 deg '
                '20 N*m, 6 rad/s.'),
        ),
        RobotSpec(
            name='parallel4',
            joints=tuple(
                # Stroke 309 mm; velocity limit not given: 0.5 m/s. Physics at 1 ms (one
                # step per tick: the end-effector model is soft, kinematics run per step).
                JointSpec(f'actuator{i}', 'prismatic', 0.0, 0.309, 51.2, 0.5, 1.0, 156.0, 11.0)
                for i in range(1, 5)
            ),
            control_rate=1000.0,
            physics_dt=0.001,
            model_file=m / 'parallel4.xml',
            task_names=('x', 'y', 'z', 'yaw'),
            sensor_names=('ee_fx', 'ee_fy', 'ee_fz', 'ee_tz'),
            default_controller='pid',
            description=(
                'Seed 003 ch. 4 4-DOF parallel arm robot (four R-U-U-R chains, slider-crank '
                'linear actuators 51.2 N continuous / 156 N peak, stroke 0.309 m). '
                'Simulated as the end-effector (x, y, z, yaw) with the reflected actuator '
                'inertia; joints are the actuator strokes, related to the pose by the '
                'closed-form IK / Newton FK / Jacobian of core.kinematics.'),
        ),
        RobotSpec(
            name='lowerlimb',
            joints=(
                # Velocity limits not given by seed 004: hip 3, knee 4, ankle 5 rad/s.
                JointSpec('hip', 'revolute', 0.0, _deg(45.0), 50.0, 3.0, 1.0),
                JointSpec('knee', 'revolute', 0.0, _deg(110.0), 20.0, 4.0, 1.0),
                JointSpec('ankle', 'revolute', _deg(-20.0), _deg(45.0), 10.0, 5.0, 1.0),
            ),
            control_rate=500.0,
            physics_dt=0.001,
            model_file=m / 'lowerlimb.xml',
            task_names=(),
            sensor_names=('hip_torque', 'knee_torque', 'ankle_torque'),
            default_controller='exp_impedance',
            description=(
                'Seed 004 seated lower-limb exoskeleton (SPEC 1.6): hip/knee/ankle sagittal, '
                'reflected motor inertia as armature (0.137, 9.27e-3, 4.93e-3 kg*m^2), hip '
                'counterbalance 12 kg, thigh/shank 0.365-0.465 m, foot 0.075-0.095 m. '
                'Control at 500 Hz (the seed records at 100 Hz; its torque loops run '
                'faster). Ankle positive = plantarflexion (-20 deg = 20 deg dorsiflexion); '
                'joint torque sensors per joint.'),
            length_params={'thigh': (0.415, 0.365, 0.465), 'shank': (0.415, 0.365, 0.465),
                           'foot': (0.085, 0.075, 0.095)},
        ),
    ]
    return {s.name: s for s in specs}


_ROBOTS: dict[str, RobotSpec] = _build()


def robot_names() -> tuple[str, ...]:
    """Names of every known robot, sorted."""
    return tuple(sorted(_ROBOTS))


def get_robot(name: str) -> RobotSpec:
    """The specification of robot ``name``.

    Raises:
        UnknownRobotError: ``name`` is not a known robot; the message lists the valid ones.
    """
    try:
        return _ROBOTS[name]
    except (KeyError, TypeError):
        raise UnknownRobotError(
            f'unknown robot {name!r}; valid robots: {", ".join(robot_names())}') from None
