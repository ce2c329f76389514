"""The simulator core: a MuJoCo robot, the virtual patient in it, and the driver's own rules.

ROS-free (numpy in / out, no clock, no logging): time is the tick counter, seeds come in as
arguments, so the same seed and the same command sequence give bit-identical states.

One control tick (``Simulator.step``), period ``1 / control_rate``, ``substeps`` physics
steps of ``physics_dt``:

1. choose the effort source, in order of precedence:
   fault -> zero effort (torque off); e-stop -> the safe stop; last command rejected -> the
   safe stop; no accepted command, or the last one older than ``watchdog_timeout`` -> the
   safe stop (watchdog; reported also while a rejection holds the stop); otherwise hold
   the last accepted command.
   The safe stop (:class:`rehab_sim.core.driver_rules.StopHold`) brakes the limb to rest
   without letting it fall and then holds it where it came to rest: gravity and the
   model's other bias forces (MuJoCo ``qfrc_bias`` net of the model's own gravity
   compensation, mapped to joint space) plus a braking damping, then a PID on the rest
   posture; gains sized from the joint-space inertia at the stop's start and the control
   period, clipped at the effort limit. One stop runs while the source stays safe (an
   e-stop during a watchdog stop continues it); it restarts after any other source.
2. every physics step apply the driver's limits to that effort (:meth:`Simulator.limit`):

   * **effort**: clipped to +-``effort_limit`` (the MJCF actuators clip again);
   * **velocity**: above ``velocity_limit`` the effort component that accelerates further is
     dropped and a damping ``-velocity_damping_gain * effort_limit / velocity_limit *
     (q' - sat(q'))`` opposes the excess;
   * **position (soft limit)**: within ``soft_limit_margin * (upper - lower)`` of a limit
     the component pushing further into the limit is scaled down linearly to zero at the
     limit; beyond it none is applied. The **hard limit** is the MJCF joint range (a stiff
     end stop, ``solreflimit`` 4 ms) - the mechanical stop of a real robot.

   Any of these raises ``STATUS_LIMIT`` for the tick.
3. add the virtual patient's effort (computed once per control tick from the tick's state and
   held over its physics steps) and the disturbances as ``qfrc_applied`` and step MuJoCo.
   A non-finite state or a MuJoCo instability warning latches ``STATUS_FAULT``: the last
   finite configuration is restored at rest and the effort is zero until ``reset``.

Interaction measurement (the sim's answer to "what does the load cell read"): the person's
total joint effort (voluntary + passive + tremor/noise, what a sensor between the person and
the robot feels) is mapped to the robot's raw sensors, zero-mean Gaussian noise of standard
deviation ``force_noise`` (sensor units, N | N*m) is added, and ``interaction`` is mapped
back to joint space from the noisy sensors:

* elbow: load cell ``f_e = tau_h / (2 l)`` (seed 000: the tip force of link 2l),
  interaction ``2 l f_e``;
* rehabroby: ``elbow_force = tau_h4 / r_fa`` (cuff at mid forearm), ``shoulder_force =
  tau_h2 / l_ua`` (seed 002 Fig. 3.8, two press sensors on the forearm splint); the other
  axes are read as if they had joint torque sensing (tau_h + noise);
* finger: the force on each finger (N);
* planar_arm: the hand force ``F = J^-T tau_h``; interaction ``J^T F``;
* parallel4: the end-effector wrench (Fx, Fy, Fz, Mz) of the person; interaction in actuator
  space ``J^T W`` (seed 003 eq. 4.8 Jacobian);
* lowerlimb: a joint torque sensor per joint.

Time model of commands: the state of tick k is published at t_k = k / control_rate; the
command answering it carries ``tick = k`` and is applied from t_k to t_(k+1). A command is
*stale* if its tick is not newer than the last accepted one, newer than the current tick,
or older than ``watchdog_timeout``.
"""

from __future__ import annotations

import math
import string
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
import numpy.typing as npt

from rehab_sim.core import kinematics as kin
from rehab_sim.core.disturbances import Disturbance, DisturbanceSet, parse_disturbances
from rehab_sim.core.driver_rules import (
    CommandGate,
    DriverLimits,
    EffortSource,
    RejectReason,
    Status,
    StopHold,
)
from rehab_sim.core.patient import LimbModel, PatientProfile, VirtualPatient
from rehab_sim.core.robots import RobotSpec, get_robot

FloatArray = npt.NDArray[np.float64]

__all__ = [
    'RejectReason',
    'SimConfig',
    'SimConfigError',
    'SimError',
    'SimState',
    'Simulator',
    'Status',
    'build_model_xml',
    'default_limb_model',
    'home_position',
    'load_model',
]


class SimConfigError(ValueError):
    """A simulator configuration that cannot be used (says which field and why)."""


class SimError(RuntimeError):
    """The simulation cannot continue (e.g. a model that fails to compile)."""


# Status and RejectReason live in core.driver_rules (shared with the hardware drivers)
# and are re-exported here.


@dataclass(frozen=True)
class SimConfig:
    """Driver rules and measurement settings of the simulator (see the module docstring).

    Attributes:
        watchdog_timeout: s without a fresh command before the safe stop.
        safe_damping_gain: b = gain * effort_limit / velocity_limit (1: full effort at the
            velocity limit) of :meth:`Simulator.safe_effort`, the pure damping ``-b q'``
            (the CANopen driver's stop damps with it before its hold); the simulator's own
            stop holds the limb (:class:`rehab_sim.core.driver_rules.StopHold`).
        velocity_damping_gain: damping of the excess above the velocity limit, same scale.
        soft_limit_margin: soft position zone as a fraction of each joint's range.
        force_noise: standard deviation of the raw sensor noise, N | N*m.
        noise_seed: seed of the sensor-noise generator.
        lengths: adjustable segment lengths, m, ((name, value), ...) (RobotSpec.length_params).
        initial_position: joint positions at reset (empty: the robot's home posture).
        patient_noise_from_start: the person's motor noise is off from a reset until
            :meth:`Simulator.restart_patient_noise` names the exercise start, and runs from
            there as one seeded stream: every condition of a comparison sees the same
            noise, and the idle time before the start (which varies from run to run) no
            longer lets the noise move the limb off its starting posture.
    """

    watchdog_timeout: float = 0.05
    safe_damping_gain: float = 0.5
    velocity_damping_gain: float = 1.0
    soft_limit_margin: float = 0.02
    force_noise: float = 0.0
    noise_seed: int = 0
    lengths: tuple[tuple[str, float], ...] = ()
    initial_position: tuple[float, ...] = ()
    patient_noise_from_start: bool = False

    def __post_init__(self) -> None:
        checks = {
            'watchdog_timeout': self.watchdog_timeout > 0.0,
            'safe_damping_gain': self.safe_damping_gain >= 0.0,
            'velocity_damping_gain': self.velocity_damping_gain >= 0.0,
            'soft_limit_margin': 0.0 <= self.soft_limit_margin < 0.5,
            'force_noise': self.force_noise >= 0.0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not ok or not math.isfinite(float(value)):
                raise SimConfigError(f'SimConfig.{name} = {value!r} is out of range')


@dataclass
class SimState:
    """One consistent snapshot after a tick (joint units: rad | m, rad/s | m/s, N*m | N)."""

    tick: int
    time: float
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    interaction: FloatArray
    motor_current: FloatArray
    sensor_value: FloatArray
    task_position: FloatArray
    task_velocity: FloatArray
    patient_effort: FloatArray
    disturbance: FloatArray
    status: int
    commands_rejected: int
    watchdog_trips: int
    deadline_misses: int


# ----------------------------------------------------------------------------- model files

def _lengths(robot: RobotSpec, lengths: Mapping[str, float] | None) -> dict[str, float]:
    out = {k: v[0] for k, v in robot.length_params.items()}
    for name, value in (lengths or {}).items():
        if name not in robot.length_params:
            valid = ', '.join(robot.length_params) or 'none'
            raise SimConfigError(f'robot {robot.name!r} has no adjustable length {name!r}; '
                                 f'valid: {valid}')
        _, lo, hi = robot.length_params[name]
        if not (math.isfinite(value) and lo <= value <= hi):
            raise SimConfigError(f'{robot.name} length {name} = {value} m is outside '
                                 f'{lo} .. {hi} m')
        out[name] = float(value)
    return out


def _interp(x: float, x0: float, x1: float, y0: float, y1: float) -> float:
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


def _lowerlimb_segments(lengths: Mapping[str, float]) -> dict[str, float]:
    """Masses, COM and inertias of the lower-limb segments (see models/lowerlimb.xml)."""
    out: dict[str, float] = {}
    table = {'thigh': (0.365, 0.465, 0.141, 0.258), 'shank': (0.365, 0.465, 0.140, 0.259),
             'foot': (0.075, 0.095, 0.006, 0.007)}
    for seg, (l0, l1, i0, i1) in table.items():
        length = lengths[seg]
        i_prox = _interp(length, l0, l1, i0, i1)
        mass = 3.0 * i_prox / length ** 2      # uniform rod: I_proximal = m L^2 / 3
        out[f'{seg}_mass'] = mass
        out[f'{seg}_com'] = 0.5 * length
        out[f'{seg}_icom'] = i_prox / 4.0       # = m L^2 / 12 about the COM
    return out


#: Thrust-rod moving mass of one parallel-robot actuator, kg (rod density 3.5 kg/m x
#: ~0.43 m rod of seed 003 Table 4.1, rounded).
PARALLEL_ROD_MASS = 1.5


def _parallel_armature() -> dict[str, float]:
    """Reflected actuator inertia in task space at the workspace centre, J^-T M_a J^-1."""
    jac = kin.parallel_jacobian(kin.WORKSPACE_CENTRE)
    jinv = np.linalg.inv(jac)
    m_task = PARALLEL_ROD_MASS * jinv.T @ jinv
    d = np.diag(m_task)
    return {'arm_x': float(d[0]), 'arm_y': float(d[1]), 'arm_z': float(d[2]),
            'arm_yaw': float(d[3])}


def build_model_xml(robot: RobotSpec, lengths: Mapping[str, float] | None = None) -> str:
    """The robot's MJCF with the time step and the adjustable lengths filled in."""
    values: dict[str, object] = {'timestep': repr(robot.physics_dt)}
    ln = _lengths(robot, lengths)
    values.update(ln)
    if robot.name == 'rehabroby':
        values.update(upper_arm_com=-0.5 * ln['upper_arm'], upper_arm_end=-ln['upper_arm'],
                      forearm_com=-0.5 * ln['forearm'], forearm_end=-ln['forearm'])
    elif robot.name == 'lowerlimb':
        seg = _lowerlimb_segments(ln)
        values.update(seg)
        values.update(thigh_ixx=0.002, shank_ixx=0.002,
                      foot_izz=max(seg['foot_icom'] * 0.5, 1e-4))
    elif robot.name == 'parallel4':
        values.update(_parallel_armature())
        values.update(half_x=kin.WORKSPACE_HALF[0], half_y=kin.WORKSPACE_HALF[1],
                      half_z=kin.WORKSPACE_HALF[2], half_yaw=kin.WORKSPACE_HALF[3],
                      rod_mass=PARALLEL_ROD_MASS)
    try:
        text = robot.model_file.read_text()
    except OSError as exc:
        raise SimError(f'cannot read the model of {robot.name!r}: {exc}') from exc
    try:
        return string.Template(text).substitute({k: f'{v:.9g}' if isinstance(v, float)
                                                 else str(v) for k, v in values.items()})
    except (KeyError, ValueError) as exc:
        raise SimError(f'{robot.model_file}: template field {exc} not provided') from exc


def load_model(robot: RobotSpec | str,
               lengths: Mapping[str, float] | None = None) -> mujoco.MjModel:
    """Compile the robot's MJCF (lengths filled in). Raises SimError if it does not compile."""
    spec = get_robot(robot) if isinstance(robot, str) else robot
    xml = build_model_xml(spec, lengths)
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise SimError(f'{spec.model_file}: MJCF does not compile: {exc}') from exc


def home_position(robot: RobotSpec) -> FloatArray:
    """Default reset posture per robot, joint units.

    elbow, finger, rehabroby: zero. planar_arm: hand 0.35 m in front of the shoulder (seed
    003 sec. 5.2.3 home). parallel4: the workspace centre. lowerlimb: the fixed posture of
    seed 004 sec. 4.5 (0.703, 0.097, 0.0) rad.
    """
    if robot.name == 'planar_arm':
        p = kin.PlanarArmParams()
        return kin.planar_ik(np.array([0.0, 0.35]), p.l1, p.l2)
    if robot.name == 'parallel4':
        return kin.parallel_ik(kin.WORKSPACE_CENTRE)
    if robot.name == 'lowerlimb':
        return np.array([0.703, 0.097, 0.0])
    return np.zeros(robot.n_joints)


def _lowerlimb_gravity_fn(lengths: Mapping[str, float]) -> Callable[[FloatArray], FloatArray]:
    """Gravity torque of the leg (with the hip counterbalance) the person knows, N*m."""
    seg = _lowerlimb_segments(lengths)
    lt, ls = lengths['thigh'], lengths['shank']
    mt, ms, mf = seg['thigh_mass'], seg['shank_mass'], seg['foot_mass']
    g = 9.81

    def gravity(q: FloatArray) -> FloatArray:
        # Sagittal plane: thigh at angle a1 = hip above horizontal, shank a2 = a1 - knee,
        # foot along the shank normal a3 = a2 + pi/2 - ankle. Torque to hold = dV/dq.
        a1 = float(q[0])
        a2 = a1 - float(q[1])
        a3 = a2 + 0.5 * math.pi - float(q[2])
        # heights' derivatives (z = sum l sin a)
        fc = seg['foot_com']
        dz_da1 = (mt * seg['thigh_com'] + (ms + mf) * lt - 12.0 * 0.2) * math.cos(a1)
        dz_da2 = (ms * seg['shank_com'] + mf * ls) * math.cos(a2)
        dz_da3 = mf * fc * math.cos(a3)
        # a1 = hip; a2 = hip - knee; a3 = hip - knee - ankle (+ const)
        t_hip = g * (dz_da1 + dz_da2 + dz_da3)
        t_knee = -g * (dz_da2 + dz_da3)
        t_ankle = -g * dz_da3
        return np.array([t_hip, t_knee, t_ankle])

    return gravity


def default_limb_model(robot: RobotSpec,
                       lengths: Mapping[str, float] | None = None) -> LimbModel:
    """The limb the virtual patient's internal model knows, per robot (joint/DOF units).

    Joint ranges are the robot's ROM (the patient's default ROM is the elbow's); prismatic
    lever arms and effort scales convert the profile's elbow-referenced numbers.
    """
    ln = _lengths(robot, lengths)
    rng = tuple((j.lower, j.upper) for j in robot.joints)
    if robot.name == 'elbow':
        return LimbModel(inertia=(0.01,), viscosity=(0.02,), gravity=(1.5 * 0.15,),
                         joint_range=rng)
    if robot.name == 'rehabroby':
        # The person's own arm segments (not the robot's M-bar), strength relative to the
        # elbow: shoulder axes stronger, forearm and wrist weaker.
        return LimbModel(inertia=(0.15, 0.15, 0.02, 0.05, 0.005, 0.003),
                         effort_scale=(2.0, 2.0, 0.8, 1.0, 0.3, 0.3),
                         isometric_max=(80.0, 80.0, 35.0, 45.0, 12.0, 12.0),
                         joint_range=rng)
    if robot.name == 'finger':
        return LimbModel(inertia=(0.2,), lever_arm=(0.06,), effort_scale=(0.1,),
                         joint_range=rng)
    if robot.name == 'planar_arm':
        p = kin.PlanarArmParams()
        return LimbModel(
            inertia=tuple(float(v) for v in np.diag(kin.planar_mass_matrix(
                home_position(robot), p))),
            isometric_max=(60.0, 45.0), effort_scale=(1.5, 1.0), joint_range=rng,
            rest_position=tuple(float(v) for v in home_position(robot)),
            mass_matrix_fn=lambda q: kin.planar_mass_matrix(q, p),
            coriolis_fn=lambda q, qd, v: kin.planar_coriolis(q, qd, v, p))
    if robot.name == 'parallel4':
        # DOFs are offsets from the workspace centre (the MJCF slides), so are ROM and rest.
        arm = _parallel_armature()
        m = 0.6
        h = kin.WORKSPACE_HALF
        return LimbModel(
            inertia=(m + arm['arm_x'], m + arm['arm_y'], m + arm['arm_z'],
                     0.002 + arm['arm_yaw']),
            lever_arm=(0.3, 0.3, 0.3, 1.0), effort_scale=(1.0, 1.0, 1.0, 0.2),
            isometric_max=(60.0, 60.0, 60.0, 3.0),
            joint_range=tuple((-float(h[i]), float(h[i])) for i in range(4)),
            rest_position=(0.0, 0.0, 0.0, 0.0))
    if robot.name == 'lowerlimb':
        return LimbModel(inertia=(0.3, 0.12, 0.01), effort_scale=(3.0, 2.0, 1.0),
                         isometric_max=(120.0, 80.0, 40.0), joint_range=rng,
                         rest_position=tuple(float(v) for v in home_position(robot)),
                         gravity_fn=_lowerlimb_gravity_fn(ln))
    return LimbModel(joint_range=rng)


# --------------------------------------------------------------------------------- plants

class _Plant:
    """Identity mapping: the robot's joints are the MuJoCo joints of the same names.

    Subclasses map between the robot's joint space (what RobotState reports and commands
    act on) and the MuJoCo DOFs (where the person and the physics live).
    """

    def __init__(self, robot: RobotSpec, model: mujoco.MjModel,
                 lengths: Mapping[str, float]) -> None:
        self.robot = robot
        self.lengths = dict(lengths)
        self.dof_names: tuple[str, ...] = robot.joint_names
        self.dof_kinds: tuple[str, ...] = robot.joint_kinds
        self.dof_flexion: FloatArray = robot.flexion_sign
        self.qadr = np.array([model.joint(n).qposadr[0] for n in self.dof_names])
        self.dadr = np.array([model.joint(n).dofadr[0] for n in self.dof_names])
        self.act = np.array([model.actuator(f'{n}_motor').id for n in self.dof_names])

    # joint state and effort mapping; `x`/`xd` are the DOF position/velocity
    def update(self, x: FloatArray, xd: FloatArray) -> None:
        """Prepare the per-tick Jacobians for the DOF state (x, x')."""

    def joint_state(self, x: FloatArray, xd: FloatArray) -> tuple[FloatArray, FloatArray]:
        return x.copy(), xd.copy()

    def dof_position(self, q: FloatArray) -> FloatArray:
        return np.asarray(q, dtype=np.float64).copy()

    def dof_target(self, q: FloatArray, qd: FloatArray,
                   qdd: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return q, qd, qdd

    def effort_to_dof(self, tau: FloatArray) -> FloatArray:
        return tau

    def dof_to_joint(self, f: FloatArray) -> FloatArray:
        return f

    def task(self, x: FloatArray, xd: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.zeros(0), np.zeros(0)

    def task_target(self, x: FloatArray, xd: FloatArray, xdd: FloatArray,
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        raise SimConfigError(f'robot {self.robot.name!r} has no task space')

    def task_map(self) -> Callable[[FloatArray], FloatArray] | None:
        return None

    def sensors(self, tau_h: FloatArray, noise: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(raw sensor values, interaction in joint space) for the person's DOF effort."""
        s = tau_h + noise
        return s, s.copy()

    @property
    def n_noise(self) -> int:
        """Number of independent noise channels (raw sensors, plus joint torque sensing)."""
        return len(self.robot.sensor_names)


class _ElbowPlant(_Plant):
    LEVER = 2.0 * 0.15  # 2 l, m (seed 000: f_e at the tip of link 2l)

    def sensors(self, tau_h: FloatArray, noise: FloatArray) -> tuple[FloatArray, FloatArray]:
        f_e = tau_h / self.LEVER + noise
        return f_e, f_e * self.LEVER


class _RehabRobyPlant(_Plant):
    def sensors(self, tau_h: FloatArray, noise: FloatArray) -> tuple[FloatArray, FloatArray]:
        r_fa = 0.5 * self.lengths['forearm']
        r_ua = self.lengths['upper_arm']
        # noise: [elbow_force, shoulder_force, then one per joint without a press sensor]
        elbow_f = tau_h[3] / r_fa + noise[0]
        shoulder_f = tau_h[1] / r_ua + noise[1]
        inter = tau_h + noise[2:]
        inter[3] = elbow_f * r_fa
        inter[1] = shoulder_f * r_ua
        return np.array([elbow_f, shoulder_f]), inter

    @property
    def n_noise(self) -> int:
        return 2 + self.robot.n_joints


class _PlanarArmPlant(_Plant):
    def __init__(self, robot: RobotSpec, model: mujoco.MjModel,
                 lengths: Mapping[str, float]) -> None:
        super().__init__(robot, model, lengths)
        self.p = kin.PlanarArmParams()
        self._jac = kin.planar_jacobian(np.zeros(2), self.p.l1, self.p.l2)

    def update(self, x: FloatArray, xd: FloatArray) -> None:
        self._jac = kin.planar_jacobian(x, self.p.l1, self.p.l2)

    def task(self, x: FloatArray, xd: FloatArray) -> tuple[FloatArray, FloatArray]:
        return kin.planar_fk(x, self.p.l1, self.p.l2), self._jac @ xd

    def task_target(self, x: FloatArray, xd: FloatArray, xdd: FloatArray,
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        q = kin.planar_ik(x, self.p.l1, self.p.l2)
        jac = kin.planar_jacobian(q, self.p.l1, self.p.l2)
        qd = kin.solve2(jac, xd)
        jdot = kin.planar_jacobian_dot(q, qd, self.p.l1, self.p.l2)
        qdd = kin.solve2(jac, xdd - jdot @ qd)
        return q, qd, qdd

    def task_map(self) -> Callable[[FloatArray], FloatArray] | None:
        p = self.p
        return lambda q: kin.planar_fk(q, p.l1, p.l2)

    def sensors(self, tau_h: FloatArray, noise: FloatArray) -> tuple[FloatArray, FloatArray]:
        try:
            f = kin.solve2(self._jac.T, tau_h)   # hand force, N
        except kin.KinematicsError:
            # The arm stretched straight or folded: the force along it does not show in the
            # joint torques; the sensor reads the smallest force that gives them.
            jt = self._jac.T
            f = (np.linalg.pinv(jt) @ tau_h if np.isfinite(jt).all() and
                 np.isfinite(tau_h).all() else np.zeros(2))
        f = f + noise
        return f, self._jac.T @ f


class _ParallelPlant(_Plant):
    """Joints = the four actuator strokes; DOFs = end-effector (x, y, z, yaw) offsets."""

    def __init__(self, robot: RobotSpec, model: mujoco.MjModel,
                 lengths: Mapping[str, float]) -> None:
        self.robot = robot
        self.lengths = dict(lengths)
        self.dof_names = ('ee_x', 'ee_y', 'ee_z', 'ee_yaw')
        self.dof_kinds = ('prismatic', 'prismatic', 'prismatic', 'revolute')
        self.dof_flexion = np.ones(4)
        self.qadr = np.array([model.joint(n).qposadr[0] for n in self.dof_names])
        self.dadr = np.array([model.joint(n).dofadr[0] for n in self.dof_names])
        self.act = np.array([model.actuator(f'{n}_motor').id for n in self.dof_names])
        self.centre = kin.WORKSPACE_CENTRE.copy()
        self.geometry = kin.ParallelGeometry()
        self._pose = self.centre.copy()
        self._x = np.zeros(4)
        self._q, self._jac = kin.parallel_ik_jacobian(self.centre, self.geometry)
        self._jinv = np.linalg.inv(self._jac)

    def update(self, x: FloatArray, xd: FloatArray) -> None:
        if np.array_equal(x, self._x):
            return  # the pose of the last snapshot (start of the next tick): cached
        self._x = x.copy()
        self._pose = self.centre + x
        self._q, self._jac = kin.parallel_ik_jacobian(self._pose, self.geometry)
        self._jinv = np.linalg.inv(self._jac)

    def joint_state(self, x: FloatArray, xd: FloatArray) -> tuple[FloatArray, FloatArray]:
        # valid right after update(x, xd), which the simulator always calls first
        return self._q.copy(), self._jinv @ xd

    def dof_position(self, q: FloatArray) -> FloatArray:
        pose = kin.parallel_fk(np.asarray(q, dtype=np.float64), self.centre, self.geometry)
        return np.asarray(pose - self.centre, dtype=np.float64)

    def dof_target(self, q: FloatArray, qd: FloatArray,
                   qdd: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        pose = kin.parallel_fk(q, self._pose, self.geometry)
        jac = kin.parallel_jacobian(pose, self.geometry)
        return pose - self.centre, jac @ qd, jac @ qdd

    def effort_to_dof(self, tau: FloatArray) -> FloatArray:
        # tau = J^T W  ->  W = J^-T tau  (power balance, eq. 4.8 Jacobian)
        return np.asarray(self._jinv.T @ tau, dtype=np.float64)

    def dof_to_joint(self, f: FloatArray) -> FloatArray:
        return np.asarray(self._jac.T @ f, dtype=np.float64)

    def task(self, x: FloatArray, xd: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.centre + x, xd.copy()

    def task_target(self, x: FloatArray, xd: FloatArray, xdd: FloatArray,
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        return x - self.centre, xd, xdd

    def task_map(self) -> Callable[[FloatArray], FloatArray] | None:
        c = self.centre
        return lambda x: c + x

    def sensors(self, tau_h: FloatArray, noise: FloatArray) -> tuple[FloatArray, FloatArray]:
        w = tau_h + noise                     # the person's wrench on the handle
        return w, self._jac.T @ w


_PLANTS: dict[str, type[_Plant]] = {
    'elbow': _ElbowPlant, 'rehabroby': _RehabRobyPlant, 'planar_arm': _PlanarArmPlant,
    'parallel4': _ParallelPlant,
}


# ------------------------------------------------------------------------------ simulator

@dataclass
class _Target:
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


class Simulator:
    """MuJoCo robot + virtual patient + driver rules, stepped one control tick at a time.

    Args:
        robot: spec or name (:func:`rehab_sim.core.robots.get_robot`).
        config: driver rules and measurement settings.
        patient: the person in the robot (None: nobody, interaction = sensor noise); build
            one with :meth:`make_patient` so its units and ROM fit the robot.
        disturbances: scheduled disturbances (a spec string/list or parsed ones).

    Raises:
        SimConfigError / UnknownRobotError / DisturbanceError on bad arguments.
    """

    def __init__(self, robot: RobotSpec | str, config: SimConfig | None = None,
                 patient: VirtualPatient | None = None,
                 disturbances: str | Sequence[Mapping[str, object]] | Sequence[Disturbance]
                 | None = None) -> None:
        self.robot = get_robot(robot) if isinstance(robot, str) else robot
        self.config = config or SimConfig()
        self.lengths = _lengths(self.robot, dict(self.config.lengths))
        self.model = load_model(self.robot, self.lengths)
        if abs(self.model.opt.timestep - self.robot.physics_dt) > 1e-15:
            raise SimError(f'{self.robot.name}: model timestep {self.model.opt.timestep} '
                           f'!= physics_dt {self.robot.physics_dt}')
        self.data = mujoco.MjData(self.model)
        self._badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self.plant = _PLANTS.get(self.robot.name, _Plant)(self.robot, self.model,
                                                          self.lengths)
        n = self.robot.n_joints
        self.n = n
        self._names = list(self.robot.joint_names)
        self._lower, self._upper = self.robot.lower, self.robot.upper
        self._rules = DriverLimits(self.robot, self.config.safe_damping_gain,
                                   self.config.velocity_damping_gain,
                                   self.config.soft_limit_margin)
        self._dt = self.robot.control_dt
        self._gate = CommandGate(self._names, self._dt, self.config.watchdog_timeout)
        self._stop = StopHold(self.robot, self._dt)
        self._stop_t0 = 0.0
        self._eye = np.eye(n)
        self._kt = np.array([j.torque_constant for j in self.robot.joints])
        self._has_current = bool(np.all(np.isfinite(self._kt)))
        if self.config.initial_position:
            init = np.asarray(self.config.initial_position, dtype=np.float64)
            if init.shape != (n,) or not np.all(np.isfinite(init)):
                raise SimConfigError(f'initial_position must be {n} finite values for '
                                     f'{self.robot.name}, got {list(init)}')
            if np.any(init < self._lower) or np.any(init > self._upper):
                raise SimConfigError(f'initial_position {list(init)} is outside the joint '
                                     f'limits {list(self._lower)} .. {list(self._upper)}')
            self._initial = init
        else:
            self._initial = home_position(self.robot)
        if isinstance(disturbances, (str, type(None))) or (
                len(disturbances) > 0 and not isinstance(disturbances[0], Disturbance)):
            scheduled = parse_disturbances(disturbances,  # type: ignore[arg-type]
                                           self._names, self.robot.flexion_sign.tolist())
        else:
            scheduled = tuple(disturbances)  # type: ignore[arg-type]
        self.disturbances = DisturbanceSet(n, scheduled)
        self.patient = patient
        self._check_patient(patient)
        self._estop = False
        self.reset()

    # -- construction helpers --------------------------------------------------------------
    def make_patient(self, profile: PatientProfile, seed: int) -> VirtualPatient:
        """A virtual patient sized for this robot's DOFs, stepped at physics rate."""
        limb = default_limb_model(self.robot, self.lengths)
        return VirtualPatient(profile, len(self.plant.dof_names), self._dt, seed,
                              self.plant.dof_kinds, self.plant.dof_flexion.tolist(), limb,
                              task_map=self.plant.task_map())

    def _check_patient(self, patient: VirtualPatient | None) -> None:
        if patient is None:
            return
        if patient.n_joints != len(self.plant.dof_names):
            raise SimConfigError(f'patient has {patient.n_joints} joints, robot '
                                 f'{self.robot.name!r} needs {len(self.plant.dof_names)}')
        if abs(patient.dt - self._dt) > 1e-15:
            raise SimConfigError(f'patient dt {patient.dt} s != the control period '
                                 f'{self._dt} s')

    def set_patient(self, patient: VirtualPatient | None) -> None:
        """Replace the person (takes effect on the next physics step; patient is reset)."""
        self._check_patient(patient)
        self.patient = patient
        if patient is not None:
            patient.reset()
            if self.config.patient_noise_from_start:
                patient.hold_noise()

    # -- inputs ----------------------------------------------------------------------------
    def reset(self, position: Sequence[float] | None = None) -> SimState:
        """Back to tick 0 at rest at ``position`` (default: the initial posture)."""
        mujoco.mj_resetData(self.model, self.data)
        q0 = self._initial if position is None else np.asarray(position, dtype=np.float64)
        if q0.shape != (self.n,) or not np.all(np.isfinite(q0)):
            raise SimConfigError(f'reset position must be {self.n} finite values')
        x0 = self.plant.dof_position(q0)
        self.data.qpos[self.plant.qadr] = x0
        mujoco.mj_forward(self.model, self.data)
        self._good_qpos = self.data.qpos.copy()
        self.tick = 0
        self._gate.reset()
        self._stop.reset()
        self._fault = False
        self._fault_reason = ''
        self.deadline_misses = 0
        self._rng = np.random.default_rng(self.config.noise_seed)
        self.disturbances.clear()
        x = self.data.qpos[self.plant.qadr].copy()
        self._target = _Target(x.copy(), np.zeros_like(x), np.zeros_like(x))
        self._applied = np.zeros(self.n)
        self._tau_h = np.zeros(len(self.plant.dof_names))
        self._voluntary = np.zeros(len(self.plant.dof_names))
        self._dist = np.zeros(self.n)
        self._warn0 = int(self.data.warning[self._badqacc].number)
        if self.patient is not None:
            self.patient.reset()
            if self.config.patient_noise_from_start:
                self.patient.hold_noise()
        self.state = self._snapshot(int(Status.WATCHDOG))
        return self.state

    def submit_command(self, tick: int, names: Sequence[str],
                       effort: Sequence[float]) -> RejectReason | None:
        """Validate a command for the tick ``tick``; None if accepted, else the reason.

        A rejected command is counted, never reaches the physics, and puts the driver in
        the safe stop (``STATUS_REJECTED_COMMAND``) until the next accepted command.
        """
        return self._gate.submit(tick, names, effort, self.tick)

    @property
    def commands_rejected(self) -> int:
        return self._gate.commands_rejected

    @property
    def watchdog_trips(self) -> int:
        return self._gate.watchdog_trips

    def set_target(self, position: Sequence[float], velocity: Sequence[float] = (),
                   acceleration: Sequence[float] = (), task_space: bool = False) -> None:
        """The target the person sees (joint space in robot-joint order, or task space).

        Empty velocity/acceleration mean zero. Raises SimConfigError on a wrong size,
        non-finite values or an unreachable task-space target.
        """
        size = len(self.robot.task_names) if task_space else self.n
        arrays = []
        for label, v in (('position', position), ('velocity', velocity),
                         ('acceleration', acceleration)):
            a = np.asarray(v, dtype=np.float64) if len(v) else np.zeros(size)
            if a.shape != (size,) or not np.isfinite(a).all():
                raise SimConfigError(f'target {label} must be {size} finite values, got '
                                     f'{list(a)}')
            arrays.append(a)
        try:
            if task_space:
                x, xd, xdd = self.plant.task_target(*arrays)
            else:
                x, xd, xdd = self.plant.dof_target(*arrays)
        except kin.KinematicsError as exc:
            raise SimConfigError(f'target unreachable: {exc}') from exc
        self._target = _Target(np.asarray(x, dtype=np.float64), np.asarray(xd, dtype=np.float64),
                               np.asarray(xdd, dtype=np.float64))

    def hold_disturbance(self, names: Sequence[str], effort: Sequence[float]) -> None:
        """Replace the held additive disturbance (topic input): named joints, others 0."""
        e = np.zeros(self.n)
        if len(names) != len(effort):
            raise SimConfigError(f'disturbance has {len(names)} names and {len(effort)} '
                                 'efforts')
        for name, value in zip(names, effort, strict=True):
            if name not in self._names:
                raise SimConfigError(f'disturbance joint {name!r} unknown; valid: '
                                     f'{", ".join(self._names)}')
            if not math.isfinite(value):
                raise SimConfigError(f'disturbance effort for {name} is not finite')
            e[self._names.index(name)] = value
        self.disturbances.hold(e)

    def restart_patient_noise(self, origin: float) -> None:
        """Restart the person's motor noise at sim time ``origin`` (s, <= now), e.g. the
        exercise start: see :meth:`VirtualPatient.restart_noise`. No patient: no-op."""
        if self.patient is None:
            return
        elapsed = float(self.state.time) - float(origin)
        if not math.isfinite(elapsed) or elapsed < -1e-9:
            raise SimConfigError(f'noise origin {origin} s is after the current sim time '
                                 f'{self.state.time} s')
        self.patient.restart_noise(int(round(max(elapsed, 0.0) / self._dt)))

    def set_estop(self, active: bool) -> None:
        """E-stop from the supervisor: the safe stop while active (safety in depth)."""
        self._estop = bool(active)

    @property
    def estop(self) -> bool:
        return self._estop

    @property
    def fault_reason(self) -> str:
        return self._fault_reason

    def count_overrun(self) -> None:
        """A real-time deadline overrun (counted in deadline_misses, no status bit)."""
        self.deadline_misses += 1

    # -- physics ---------------------------------------------------------------------------
    def safe_effort(self, qd: FloatArray) -> FloatArray:
        """Pure safe damping -b q', clipped at the effort limit (not the simulator's stop,
        which holds the limb: :meth:`stop_effort`)."""
        return self._rules.safe_effort(qd)

    def stop_bias(self) -> FloatArray:
        """The joint effort that holds the robot still against the model's bias forces
        (gravity, Coriolis; MuJoCo ``qfrc_bias`` of the last physics step, net of the
        model's own gravity compensation), what the driver knows of its load."""
        d, dadr = self.data, self.plant.dadr
        return np.asarray(self.plant.dof_to_joint(d.qfrc_bias[dadr] - d.qfrc_gravcomp[dadr]),
                          dtype=np.float64)

    def joint_inertia(self) -> FloatArray:
        """Per joint, the inertia an effort on that joint alone meets with the other joints
        free, ``1 / (E^T M^-1 E)_ii`` (M the MuJoCo mass matrix of the robot's DOFs, E the
        joint effort -> DOF force map) at the last physics step: the smallest inertia the
        joint can show, which sizes the stop's gains conservatively."""
        m, d, dadr = self.model, self.data, self.plant.dadr
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        minv = np.linalg.inv(full[np.ix_(dadr, dadr)])
        e = np.column_stack([self.plant.effort_to_dof(col) for col in self._eye])
        return np.asarray(1.0 / np.diag(e.T @ minv @ e), dtype=np.float64)

    def stop_effort(self, q: FloatArray, qd: FloatArray, t: float) -> FloatArray:
        """The safe stop's effort at sim time ``t`` (starts a stop if none runs)."""
        bias = self.stop_bias()
        if not self._stop.active:
            self._stop_t0 = t
            self._stop.start(q, qd, self.joint_inertia(), bias)
        return self._stop.effort(q, qd, t - self._stop_t0, bias)

    def limit(self, tau: FloatArray, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, bool]:
        """Apply the driver's effort / velocity / soft-position limits (module docstring)."""
        return self._rules.limit(tau, q, qd)

    def step(self, missed: bool = False, command_age: float | None = None) -> SimState:
        """Advance one control tick (``substeps`` physics steps) and return the new state.

        Args:
            missed: lock-step - the answer to the previous state did not arrive in time
                (counted in deadline_misses, STATUS_LOCKSTEP_MISS on this state).
            command_age: s since the last accepted command as measured by the caller (a
                real-time driver measures it on its wall clock, where ticks may overrun);
                None: ``(tick - command tick) / control_rate`` (sim time, lock-step).
        """
        status = 0
        if missed:
            self.deadline_misses += 1
            status |= Status.LOCKSTEP_MISS
        source, bits = self._gate.select(self.tick, command_age, self._estop, self._fault)
        status |= bits
        mode = source.value
        if source is not EffortSource.SAFE and self._stop.active:
            self._stop.reset()   # the next stop holds where it begins

        m, d, plant = self.model, self.data, self.plant
        limited = False
        t0 = self.tick * self._dt
        sub_dt = self.robot.physics_dt
        tgt = self._target
        tau_h: FloatArray | None = None
        for s in range(self.robot.substeps):
            t = t0 + s * sub_dt
            x = d.qpos[plant.qadr]
            xd = d.qvel[plant.dadr]
            plant.update(x, xd)
            q, qd = plant.joint_state(x, xd)
            if mode == 'cmd':
                tau, lim = self.limit(self._gate.command, q, qd)
                limited |= lim
            elif mode == 'safe':
                tau = self.stop_effort(q, qd, t)
            else:
                tau = np.zeros(self.n)
            dist = self.disturbances.effort(t, qd)
            f_robot = plant.effort_to_dof(tau)
            if tau_h is None:
                # The person acts once per control tick, from the tick's state, and the
                # effort holds over its physics steps: human motor output is band-limited
                # far below the control rate, the robot's limits above stay per step.
                if self.patient is not None:
                    try:
                        tau_h = self.patient.step(t, x.copy(), xd.copy(), tgt.position,
                                                  tgt.velocity, tgt.acceleration, f_robot)
                    except ValueError as exc:
                        self._set_fault(f'virtual patient: {exc}')
                        mode = 'off'   # torque off for the rest of the tick too
                        tau_h = np.zeros(len(plant.dof_names))
                        tau = np.zeros(self.n)
                        f_robot = plant.effort_to_dof(tau)
                    self._voluntary = self.patient.voluntary_effort
                else:
                    tau_h = np.zeros(len(plant.dof_names))
            d.ctrl[plant.act] = f_robot
            d.qfrc_applied[plant.dadr] = tau_h + plant.effort_to_dof(dist)
            mujoco.mj_step(m, d)
            self._applied = tau
            self._tau_h = tau_h
            self._dist = dist
            if not self._physics_ok():
                break
        self.tick += 1
        if limited:
            status |= Status.LIMIT
        if self._fault:
            status = (status & ~(Status.WATCHDOG | Status.REJECTED_COMMAND)) | Status.FAULT
        self.state = self._snapshot(int(status))
        return self.state

    def _set_fault(self, reason: str) -> None:
        if not self._fault:
            self._fault = True
            self._fault_reason = reason

    def _physics_ok(self) -> bool:
        d = self.data
        finite = math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum()))
        # MuJoCo resets the data itself after a bad acceleration: watch its warning counter.
        warnings = int(d.warning[self._badqacc].number)
        if finite and warnings == self._warn0:
            self._good_qpos[:] = d.qpos
            return True
        self._set_fault('non-finite physics state' if not finite
                        else 'MuJoCo instability warning')
        self._warn0 = warnings
        # Torque off, back to the last finite configuration at rest.
        d.qpos[:] = self._good_qpos
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        d.qfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, d)
        self._applied = np.zeros(self.n)
        return False

    def _snapshot(self, status: int) -> SimState:
        d, plant = self.data, self.plant
        x = d.qpos[plant.qadr].copy()
        xd = d.qvel[plant.dadr].copy()
        plant.update(x, xd)
        q, qd = plant.joint_state(x, xd)
        noise = (self._rng.normal(0.0, self.config.force_noise, plant.n_noise)
                 if self.config.force_noise > 0.0 else np.zeros(plant.n_noise))
        sensor, inter = plant.sensors(self._tau_h, noise)
        tp, tv = plant.task(x, xd)
        current = self._applied / self._kt if self._has_current else np.zeros(0)
        vol = plant.dof_to_joint(self._voluntary) if self.patient is not None \
            else np.zeros(0)
        return SimState(
            tick=self.tick, time=self.tick * self._dt, position=q, velocity=qd,
            effort=np.asarray(self._applied, dtype=np.float64).copy(), interaction=inter,
            motor_current=current, sensor_value=sensor, task_position=tp, task_velocity=tv,
            patient_effort=vol, disturbance=np.asarray(self._dist, dtype=np.float64).copy(),
            status=status, commands_rejected=self.commands_rejected,
            watchdog_trips=self.watchdog_trips, deadline_misses=self.deadline_misses)


def with_lengths(config: SimConfig, **lengths: float) -> SimConfig:
    """Copy of ``config`` with adjustable lengths set (m)."""
    merged = dict(config.lengths)
    merged.update(lengths)
    return replace(config, lengths=tuple(sorted(merged.items())))

