"""Parallel robot: IK o FK round trip, Jacobian vs finite differences; planar arm FK/J."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_sim.core import kinematics as kin


def _poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return kin.WORKSPACE_CENTRE + rng.uniform(-1, 1, (n, 4)) * kin.WORKSPACE_HALF


def test_parallel_ik_satisfies_the_loop_equations() -> None:
    g = kin.ParallelGeometry()
    for x in _poses(50):
        phi = kin.crank_angles(g, x)
        assert np.max(np.abs(kin._loop(g, x, phi))) < 1e-12


def test_parallel_fk_inverts_ik() -> None:
    for x in _poses(50, 1):
        q = kin.parallel_ik(x)
        assert np.all((q >= 0.0) & (q <= 0.309)), q   # inside the 309 mm stroke
        x_back = kin.parallel_fk(q)
        assert x_back == pytest.approx(x, abs=1e-10)


def test_parallel_jacobian_matches_finite_differences() -> None:
    h = 1e-6
    for x in _poses(20, 2):
        jac = kin.parallel_jacobian(x)
        q = kin.parallel_ik(x)
        num = np.empty((4, 4))
        for i in range(4):
            dq = np.zeros(4)
            dq[i] = h
            num[:, i] = (kin.parallel_fk(q + dq, x) - kin.parallel_fk(q - dq, x)) / (2 * h)
        assert jac == pytest.approx(num, rel=1e-5, abs=1e-6)


def test_parallel_unreachable_pose_raises() -> None:
    with pytest.raises(kin.KinematicsError, match='outside the workspace'):
        kin.parallel_ik(np.array([0.0, 0.0, -1.5, 0.0]))


def test_planar_fk_ik_and_jacobian() -> None:
    l1, l2 = 0.33, 0.35
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = np.array([rng.uniform(-1, 2.5), rng.uniform(0.1, 2.7)])
        x = kin.planar_fk(q, l1, l2)
        assert kin.planar_ik(x, l1, l2) == pytest.approx(q, abs=1e-10)
        h = 1e-7
        num = np.column_stack([(kin.planar_fk(q + h * e, l1, l2)
                                - kin.planar_fk(q - h * e, l1, l2)) / (2 * h)
                               for e in np.eye(2)])
        assert kin.planar_jacobian(q, l1, l2) == pytest.approx(num, abs=1e-7)
        qd = rng.standard_normal(2)
        jd = (kin.planar_jacobian(q + h * qd, l1, l2)
              - kin.planar_jacobian(q - h * qd, l1, l2)) / (2 * h)
        assert kin.planar_jacobian_dot(q, qd, l1, l2) == pytest.approx(jd, abs=1e-6)
    with pytest.raises(kin.KinematicsError):
        kin.planar_ik(np.array([1.0, 0.0]), l1, l2)


def test_planar_dynamics_match_mujoco() -> None:
    import mujoco

    from rehab_sim.core.sim import Simulator
    sim = Simulator('planar_arm')
    m, d = sim.model, sim.data
    rng = np.random.default_rng(4)
    for _ in range(5):
        d.qpos[:] = [rng.uniform(-0.5, 2.0), rng.uniform(0.2, 2.5)]
        d.qvel[:] = rng.standard_normal(2)
        mujoco.mj_forward(m, d)
        full = np.zeros((2, 2))
        mujoco.mj_fullM(m, d, full)
        # tolerance: the MJCF hand site body carries 1e-6 kg
        assert full == pytest.approx(kin.planar_mass_matrix(d.qpos), abs=1e-6)
        assert d.qfrc_bias == pytest.approx(kin.planar_coriolis(d.qpos, d.qvel, d.qvel),
                                            abs=1e-5)


def test_task_force_maps_to_joint_torques_by_the_transposed_jacobian() -> None:
    """A hand force on the planar arm at q = (0, 90 deg): J = [[-l2, -l2], [l1, 0]], so a
    1 N push along +x needs -l2 N*m at both joints; power balance tau.q' = F.x' holds for
    both task-space robots."""
    p = kin.PlanarArmParams()
    q = np.array([0.0, np.pi / 2])
    tau = kin.task_effort_to_joints('planar_arm', q, kin.planar_fk(q, p.l1, p.l2),
                                    np.array([1.0, 0.0]))
    assert np.allclose(tau, [-p.l2, -p.l2])
    rng = np.random.default_rng(3)
    qd = rng.normal(size=2)
    force = rng.normal(size=2)
    tau = kin.task_effort_to_joints('planar_arm', q, kin.planar_fk(q, p.l1, p.l2), force)
    assert np.dot(tau, qd) == pytest.approx(np.dot(force, kin.planar_jacobian(q, p.l1, p.l2)
                                                   @ qd))
    pose = kin.WORKSPACE_CENTRE + np.array([0.01, -0.02, 0.01, 0.1])
    wrench, strokes_rate = rng.normal(size=4), rng.normal(size=4)
    tau = kin.task_effort_to_joints('parallel4', kin.parallel_ik(pose), pose, wrench)
    assert np.dot(tau, strokes_rate) == pytest.approx(
        np.dot(wrench, kin.parallel_jacobian(pose) @ strokes_rate))
    with pytest.raises(ValueError, match='no task-space'):
        kin.task_effort_to_joints('elbow', np.zeros(1), np.zeros(0), np.zeros(1))


def test_solve2_equals_numpy_and_refuses_a_singular_matrix() -> None:
    from rehab_sim.core.kinematics import KinematicsError, solve2

    rng = np.random.default_rng(7)
    for _ in range(200):
        a = rng.normal(size=(2, 2))
        b = rng.normal(size=2)
        assert np.allclose(solve2(a, b), np.linalg.solve(a, b), rtol=1e-9, atol=1e-12)
    with pytest.raises(KinematicsError, match='singular'):
        solve2(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2))
