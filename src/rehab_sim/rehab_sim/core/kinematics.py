"""Kinematics of the planar 2-link arm and of the 4-DOF parallel arm robot.

ROS-free, numpy in / numpy out. Controllers import these (one home for the math).

Planar arm (seed 003 ch. 5, SPEC 1.5): shoulder at the origin, joint angles q = (q1, q2)
in rad, q1 measured from the +x axis, q2 relative to the upper arm; hand position
``x = l1 cos q1 + l2 cos(q1 + q2)``, ``y = l1 sin q1 + l2 sin(q1 + q2)`` in m.

Parallel robot (seed 003 ch. 4, SPEC 1.4): four R-U-U-R chains. Task pose
``x = (x, y, z, theta)`` (m, m, m, rad; z up, theta about the fixed z axis), crank angles
``phi_i`` (rad) and actuator thrust-rod lengths ``q_i`` (m):

* loop closure per chain (eq. 4.4, first line)::

      f_i = (a_i - A sin(alpha_i) cos(phi_i))^2 + (b_i + A cos(alpha_i) cos(phi_i))^2
            + (z + A sin(phi_i))^2 - L^2 = 0

  with a_i, b_i from eq. 4.5;
* slider-crank (eq. 4.4, second line)::

      q_i^2 = a^2 + b^2 + C^2 + 2 C sqrt(a^2 + b^2) cos(phi_i + atan(b / a))

* inverse kinematics in closed form: f_i is ``P cos(phi) + Q sin(phi) = R``;
* forward kinematics by Newton's method on F(x, phi(q)) = 0 (eq. 4.6);
* Jacobian ``q' -> x'``: ``J = -(dF/dx)^-1 (dF/dphi) (dG/dphi)^-1`` (eq. 4.8).

The chain's Link-1 axes point diagonally outwards (alpha_i = -45, 45, 135, -135 deg for
chains 1..4), the arrangement behind the workspace bounds of seed 003 eq. 4.40-4.42. The
dimensions are the optimised values of seed 003 Table 4.4. The IK branch is the one with
the elbow (Link-1 tip) outside the chain (the larger root), as in the seed's Fig. 4.6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

__all__ = [
    'KinematicsError',
    'solve2',
    'ParallelGeometry',
    'PlanarArmParams',
    'WORKSPACE_CENTRE',
    'WORKSPACE_HALF',
    'crank_angles',
    'parallel_fk',
    'parallel_ik',
    'parallel_ik_jacobian',
    'parallel_jacobian',
    'planar_fk',
    'planar_ik',
    'planar_jacobian',
    'planar_coriolis',
    'planar_jacobian_dot',
    'planar_mass_matrix',
    'task_effort_to_joints',
]


class KinematicsError(ValueError):
    """A pose outside the workspace or a forward kinematics that does not converge."""


# ----------------------------------------------------------------------------- planar arm

def planar_fk(q: FloatArray, l1: float, l2: float) -> FloatArray:
    """Hand position (x, y), m, of the 2-link planar arm at joint angles q (rad)."""
    q1, q2 = float(q[0]), float(q[1])
    return np.array([l1 * math.cos(q1) + l2 * math.cos(q1 + q2),
                     l1 * math.sin(q1) + l2 * math.sin(q1 + q2)])


def planar_jacobian(q: FloatArray, l1: float, l2: float) -> FloatArray:
    """dx/dq (2 x 2, m/rad): x' = J q'; the hand force F maps to joint torques J^T F."""
    q1, q2 = float(q[0]), float(q[1])
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12],
                     [l1 * c1 + l2 * c12, l2 * c12]])


def solve2(a: FloatArray, b: FloatArray) -> FloatArray:
    """x with a x = b for a 2 x 2 ``a`` by Cramer's rule (a tenth of np.linalg.solve's cost on
    this size: the planar arm solves three a tick at 1 kHz).

    Raises:
        KinematicsError: ``a`` is singular (the arm stretched straight or folded).
    """
    a00, a01 = float(a[0, 0]), float(a[0, 1])
    a10, a11 = float(a[1, 0]), float(a[1, 1])
    det = a00 * a11 - a01 * a10
    if abs(det) < 1e-12 or not math.isfinite(det):
        raise KinematicsError(f'singular 2 x 2 matrix (det {det:.3g})')
    b0, b1 = float(b[0]), float(b[1])
    return np.array([(a11 * b0 - a01 * b1) / det, (a00 * b1 - a10 * b0) / det])


def planar_jacobian_dot(q: FloatArray, qd: FloatArray, l1: float, l2: float) -> FloatArray:
    """Time derivative of :func:`planar_jacobian`, 1/s * m/rad (x'' = J q'' + J' q')."""
    q1, q2 = float(q[0]), float(q[1])
    w1, w12 = float(qd[0]), float(qd[0] + qd[1])
    c1, s1 = math.cos(q1), math.sin(q1)
    c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
    return np.array([[-l1 * c1 * w1 - l2 * c12 * w12, -l2 * c12 * w12],
                     [-l1 * s1 * w1 - l2 * s12 * w12, -l2 * s12 * w12]])


def planar_ik(x: FloatArray, l1: float, l2: float, elbow_positive: bool = True) -> FloatArray:
    """Joint angles (rad) placing the hand at x (m); ``elbow_positive`` picks q2 >= 0.

    Raises:
        KinematicsError: x is out of reach.
    """
    px, py = float(x[0]), float(x[1])
    c2 = (px * px + py * py - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        raise KinematicsError(f'planar arm: hand position ({px:.4f}, {py:.4f}) m is out of '
                              f'reach (l1 = {l1}, l2 = {l2} m)')
    q2 = math.acos(c2) * (1.0 if elbow_positive else -1.0)
    q1 = math.atan2(py, px) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return np.array([q1, q2])


# ------------------------------------------------------------------------- parallel robot

@dataclass(frozen=True)
class ParallelGeometry:
    """Dimensions of the parallel robot, m (seed 003 Table 4.4, optimised column).

    Attributes:
        L: Link 2 length. D: end-effector width between the Link-3 joints.
        D1, D2, Dx: base and end-effector offsets of eq. 4.5 (Dy = D1 in our layout).
        A: Link 1 length. C: Link 1 extension (crank) of the slider-crank.
        a, b: actuator pivot position relative to the Link-1 pivot (slider-crank).
        Dy: base offset along y (not in Table 4.4; taken equal to Dx).
        alpha: Link-1 axis angles of chains 1..4, rad.
        stroke_origin: thrust-rod length at zero actuator stroke, m (joint position =
            q - stroke_origin, so the stroke 0..0.309 m of Table 4.1 is the joint range).
    """

    L: float = 0.5899
    D: float = 0.1090
    D1: float = 0.1414
    D2: float = 0.2959
    Dx: float = 0.4049
    Dy: float = 0.4049
    A: float = 0.5672
    C: float = 0.1869
    a: float = 0.0371
    b: float = 0.3620
    alpha: tuple[float, float, float, float] = (
        -math.pi / 4, math.pi / 4, 3 * math.pi / 4, -3 * math.pi / 4)
    stroke_origin: float = 0.14


def _ab(g: ParallelGeometry, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """a_i, b_i of seed 003 eq. 4.5 and their dependence on the pose (values only)."""
    px, py, th = float(x[0]), float(x[1]), float(x[3])
    hc, hs = 0.5 * g.D * math.cos(th), 0.5 * g.D * math.sin(th)
    ox = 0.5 * g.Dx - g.D2
    oy = 0.5 * g.Dy - 0.5 * g.D1
    a = np.array([px + ox - hc, px - ox + hc, px - ox + hc, px + ox - hc])
    b = np.array([py + oy - hs, py + oy + hs, py - oy + hs, py - oy - hs])
    return a, b


def _dab_dtheta(g: ParallelGeometry, theta: float) -> tuple[FloatArray, FloatArray]:
    hs, hc = 0.5 * g.D * math.sin(theta), 0.5 * g.D * math.cos(theta)
    da = np.array([hs, -hs, -hs, hs])
    db = np.array([-hc, hc, hc, -hc])
    return da, db


def _loop(g: ParallelGeometry, x: FloatArray, phi: FloatArray) -> FloatArray:
    """F(x, phi) of eq. 4.4 (first line), m^2."""
    a, b = _ab(g, x)
    sa, ca = np.sin(g.alpha), np.cos(g.alpha)
    cphi, sphi = np.cos(phi), np.sin(phi)
    z = float(x[2])
    return ((a - g.A * sa * cphi) ** 2 + (b + g.A * ca * cphi) ** 2
            + (z + g.A * sphi) ** 2 - g.L ** 2)


def _crank_to_rod(g: ParallelGeometry, phi: FloatArray) -> FloatArray:
    """Thrust-rod length q_i(phi_i), m (eq. 4.4 second line)."""
    r = math.hypot(g.a, g.b)
    q2 = g.a ** 2 + g.b ** 2 + g.C ** 2 + 2.0 * g.C * r * np.cos(phi + math.atan2(g.b, g.a))
    return np.asarray(np.sqrt(q2), dtype=np.float64)


def _rod_to_crank(g: ParallelGeometry, q: FloatArray) -> FloatArray:
    """Inverse of :func:`_crank_to_rod` on the branch phi + atan(b/a) in [0, pi]."""
    r = math.hypot(g.a, g.b)
    c = (q ** 2 - g.a ** 2 - g.b ** 2 - g.C ** 2) / (2.0 * g.C * r)
    if np.any(np.abs(c) > 1.0):
        raise KinematicsError(f'parallel robot: actuator length(s) {q} m impossible for the '
                              'slider-crank')
    return np.asarray(np.arccos(c) - math.atan2(g.b, g.a), dtype=np.float64)


def _dq_dphi(g: ParallelGeometry, phi: FloatArray) -> FloatArray:
    r = math.hypot(g.a, g.b)
    q = _crank_to_rod(g, phi)
    return np.asarray(-g.C * r * np.sin(phi + math.atan2(g.b, g.a)) / q, dtype=np.float64)


def crank_angles(g: ParallelGeometry, x: FloatArray) -> FloatArray:
    """Closed-form crank angles phi_i (rad) of pose x: solve P cos + Q sin = R per chain.

    Raises:
        KinematicsError: the pose is outside the reachable workspace.
    """
    a, b = _ab(g, x)
    sa, ca = np.sin(g.alpha), np.cos(g.alpha)
    z = float(x[2])
    p = -2.0 * g.A * (a * sa - b * ca)
    qq = np.full(4, 2.0 * g.A * z)
    rr = g.L ** 2 - a ** 2 - b ** 2 - z ** 2 - g.A ** 2
    rho = np.hypot(p, qq)
    ratio = rr / rho
    if np.any(np.abs(ratio) > 1.0) or not np.all(np.isfinite(ratio)):
        raise KinematicsError(f'parallel robot: pose {np.asarray(x).tolist()} is outside the '
                              'workspace (a chain cannot close)')
    base = np.arctan2(qq, p)
    return np.asarray(base + np.arccos(ratio), dtype=np.float64)


def parallel_ik(x: FloatArray, g: ParallelGeometry | None = None) -> FloatArray:
    """Actuator strokes (m, joint positions) for pose x = (x, y, z, theta) (eq. 4.4-4.5)."""
    g = g or ParallelGeometry()
    return _crank_to_rod(g, crank_angles(g, x)) - g.stroke_origin


def _dF_dx(g: ParallelGeometry, x: FloatArray, phi: FloatArray) -> FloatArray:
    a, b = _ab(g, x)
    sa, ca = np.sin(g.alpha), np.cos(g.alpha)
    cphi, sphi = np.cos(phi), np.sin(phi)
    ea = 2.0 * (a - g.A * sa * cphi)
    eb = 2.0 * (b + g.A * ca * cphi)
    ez = 2.0 * (float(x[2]) + g.A * sphi)
    da, db = _dab_dtheta(g, float(x[3]))
    return np.column_stack([ea, eb, ez, ea * da + eb * db])


def _dF_dphi(g: ParallelGeometry, x: FloatArray, phi: FloatArray) -> FloatArray:
    a, b = _ab(g, x)
    sa, ca = np.sin(g.alpha), np.cos(g.alpha)
    cphi, sphi = np.cos(phi), np.sin(phi)
    z = float(x[2])
    d = (2.0 * (a - g.A * sa * cphi) * (g.A * sa * sphi)
         + 2.0 * (b + g.A * ca * cphi) * (-g.A * ca * sphi)
         + 2.0 * (z + g.A * sphi) * (g.A * cphi))
    return np.diag(d)


def parallel_jacobian(x: FloatArray, g: ParallelGeometry | None = None) -> FloatArray:
    """J (4 x 4) with x' = J q' at pose x (seed 003 eq. 4.8).

    Actuator forces tau (N) and the task wrench W = (Fx, Fy, Fz, Mz) they produce are related
    by ``tau = J^T W`` (power balance tau . q' = W . x').
    """
    return parallel_ik_jacobian(x, g)[1]


def parallel_ik_jacobian(x: FloatArray, g: ParallelGeometry | None = None,
                         ) -> tuple[FloatArray, FloatArray]:
    """Actuator strokes (m) and Jacobian J (x' = J q') at pose x, sharing the crank angles."""
    g = g or ParallelGeometry()
    phi = crank_angles(g, x)
    jx = _dF_dx(g, x, phi)
    jphi = _dF_dphi(g, x, phi)
    # (dG/dphi)^-1 is diagonal: divide the columns instead of inverting.
    jac = -np.linalg.solve(jx, jphi / _dq_dphi(g, phi)[np.newaxis, :])
    return _crank_to_rod(g, phi) - g.stroke_origin, np.asarray(jac, dtype=np.float64)


def parallel_fk(q: FloatArray, x0: FloatArray | None = None,
                g: ParallelGeometry | None = None, tol: float = 1e-12,
                max_iter: int = 50) -> FloatArray:
    """Pose (x, y, z, theta) for actuator strokes q (m) by Newton's method (eq. 4.6).

    ``x0`` is the initial guess (the previous pose in a control loop); default the
    workspace centre. Raises KinematicsError if it does not converge.
    """
    g = g or ParallelGeometry()
    phi = _rod_to_crank(g, np.asarray(q, dtype=np.float64) + g.stroke_origin)
    x = np.array(x0 if x0 is not None else WORKSPACE_CENTRE, dtype=np.float64)
    for _ in range(max_iter):
        f = _loop(g, x, phi)
        step = np.linalg.solve(_dF_dx(g, x, phi), f)
        x = x - step
        if float(np.max(np.abs(step))) < tol:
            if not np.all(np.isfinite(x)):
                break
            return x
    raise KinematicsError(f'parallel robot: forward kinematics did not converge for q = '
                          f'{np.asarray(q).tolist()} m')


#: Centre of the designated workspace (seed 003 Table 4.4: z_c = -0.7566 m), theta = 0.
WORKSPACE_CENTRE = np.array([0.0, 0.0, -0.7566, 0.0])
#: Half-widths of a box inside the workspace where every chain closes, m, m, m, rad (smaller
#: than W_x, W_y, W_z of Table 4.4: our alpha_i layout is an assumption).
WORKSPACE_HALF = np.array([0.15, 0.12, 0.15, 0.3])


# --------------------------------------------------------------------- planar arm dynamics

@dataclass(frozen=True)
class PlanarArmParams:
    """Inertial parameters of the 2-link planar arm (seed 003 ch. 5, SPEC 1.5).

    Masses kg, lengths m, inertias about the segment's COM kg*m^2; COM mid-segment.
    """

    m1: float = 2.0
    m2: float = 1.5
    l1: float = 0.33
    l2: float = 0.35
    i1: float = 0.015
    i2: float = 0.018

    @property
    def lc1(self) -> float:
        return 0.5 * self.l1

    @property
    def lc2(self) -> float:
        return 0.5 * self.l2


def planar_mass_matrix(q: FloatArray, p: PlanarArmParams | None = None) -> FloatArray:
    """Joint-space mass matrix M(q) (2 x 2, kg*m^2) of the planar arm (no gravity)."""
    p = p or PlanarArmParams()
    c2 = math.cos(float(q[1]))
    m22 = p.i2 + p.m2 * p.lc2 ** 2
    m12 = m22 + p.m2 * p.l1 * p.lc2 * c2
    m11 = p.i1 + p.m1 * p.lc1 ** 2 + p.i2 + p.m2 * (p.l1 ** 2 + p.lc2 ** 2
                                                     + 2.0 * p.l1 * p.lc2 * c2)
    return np.array([[m11, m12], [m12, m22]])


def planar_coriolis(q: FloatArray, qd: FloatArray, v: FloatArray,
                    p: PlanarArmParams | None = None) -> FloatArray:
    """C(q, q') v, N*m, with C from the Christoffel symbols of :func:`planar_mass_matrix`.

    With v = q' it is the Coriolis/centrifugal torque; seed 003 eq. 5.3 uses v = q'_d.
    """
    p = p or PlanarArmParams()
    h = p.m2 * p.l1 * p.lc2 * math.sin(float(q[1]))
    w1, w2 = float(qd[0]), float(qd[1])
    v1, v2 = float(v[0]), float(v[1])
    return np.array([-h * w2 * v1 - h * (w1 + w2) * v2, h * w1 * v1])


def task_effort_to_joints(robot: str, q: FloatArray, task_position: FloatArray,
                          force: FloatArray) -> FloatArray:
    """Joint efforts that produce the task-space force ``force`` at the robot's task point.

    ``tau = J^T F`` (power balance ``tau . q' = F . x'`` with ``x' = J q'``): for
    ``planar_arm`` the hand force (N) becomes shoulder / elbow torques (N*m) with J(q) of
    the two links; for ``parallel4`` the end-effector wrench (N, N*m) becomes actuator
    forces (N) with the eq. 4.8 Jacobian at the pose ``task_position``. A task-space
    controller's output is a force at the hand (seed 003 eq. 5.1: f_r acts at the hand);
    the robot's joints are what the driver applies. Raises ValueError for a robot without
    task coordinates.
    """
    q = np.asarray(q, dtype=np.float64)
    f = np.asarray(force, dtype=np.float64)
    if robot == 'planar_arm':
        p = PlanarArmParams()
        jac = planar_jacobian(q, p.l1, p.l2)
    elif robot == 'parallel4':
        jac = parallel_jacobian(np.asarray(task_position, dtype=np.float64))
    else:
        raise ValueError(f'robot {robot!r} has no task-space coordinates')
    if f.shape != (jac.shape[0],):
        raise ValueError(f'task force of {f.size} values for a {jac.shape[0]}-D task space')
    return np.asarray(jac.T @ f, dtype=np.float64)

