"""Every MJCF compiles and steps without MuJoCo warnings; physics sanity per model."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from rehab_sim.core.robots import get_robot, robot_names
from rehab_sim.core.sim import SimConfig, Simulator, build_model_xml, load_model


def _warnings(data: mujoco.MjData) -> int:
    return sum(int(w.number) for w in data.warning)


@pytest.mark.parametrize('name', robot_names())
def test_model_compiles_and_steps_without_warnings(name: str) -> None:
    robot = get_robot(name)
    model = load_model(robot)
    assert model.opt.timestep == pytest.approx(robot.physics_dt)
    data = mujoco.MjData(model)
    for _ in range(2000):
        mujoco.mj_step(model, data)
    assert _warnings(data) == 0
    assert np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize('name', robot_names())
def test_joints_actuators_sensors_found_by_name(name: str) -> None:
    robot = get_robot(name)
    model = load_model(robot)
    dofs = ('ee_x', 'ee_y', 'ee_z', 'ee_yaw') if name == 'parallel4' else robot.joint_names
    for j in dofs:
        model.joint(j)
        model.actuator(f'{j}_motor')
        model.sensor(f'{j}_pos')
        model.sensor(f'{j}_vel')
    if name != 'parallel4':
        for j, spec in zip(robot.joint_names, robot.joints, strict=True):
            jnt = model.joint(j)
            assert jnt.range[0] == pytest.approx(spec.lower, abs=1e-6)
            assert jnt.range[1] == pytest.approx(spec.upper, abs=1e-6)
            act = model.actuator(f'{j}_motor')
            assert act.ctrlrange[1] == pytest.approx(spec.effort_limit)
            assert act.forcerange[1] == pytest.approx(spec.effort_limit)
            model.sensor(f'{j}_frc')


def test_adjustable_lengths_change_the_model() -> None:
    short = Simulator('rehabroby', SimConfig(lengths=(('upper_arm', 0.26), ('forearm', 0.2))))
    long = Simulator('rehabroby', SimConfig(lengths=(('upper_arm', 0.40), ('forearm', 0.3))))
    assert short.model.body('forearm').pos[2] == pytest.approx(-0.26)
    assert long.model.body('forearm').pos[2] == pytest.approx(-0.40)
    ll = build_model_xml(get_robot('lowerlimb'), {'thigh': 0.465})
    assert 'fromto="0 0 0 0.465 0 0"' in ll
    with pytest.raises(ValueError, match='upper_arm = 0.5 m is outside'):
        Simulator('rehabroby', SimConfig(lengths=(('upper_arm', 0.5),)))
    with pytest.raises(ValueError, match='no adjustable length'):
        Simulator('elbow', SimConfig(lengths=(('thigh', 0.4),)))


def test_lowerlimb_segment_inertia_about_proximal_joint_matches_seed_range() -> None:
    for length, expected in ((0.365, 0.141), (0.465, 0.258)):
        sim = Simulator('lowerlimb', SimConfig(lengths=(('thigh', length),)))
        body = sim.model.body('thigh')
        com = body.ipos[0]
        i_prox = body.inertia[1] + body.mass[0] * com ** 2
        assert i_prox == pytest.approx(expected, rel=1e-6)
    assert Simulator('lowerlimb').model.body('counterbalance').mass[0] == pytest.approx(12.0)


def _free_swing(sim: Simulator, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Step MuJoCo directly (no driver rules), zero actuator effort."""
    m, d = sim.model, sim.data
    n = int(seconds / m.opt.timestep)
    q = np.empty((n, m.nq))
    t = np.arange(n) * m.opt.timestep
    for i in range(n):
        mujoco.mj_step(m, d)
        q[i] = d.qpos
    return t, q


def test_elbow_pendulum_period() -> None:
    # I_R theta'' + B_R theta' + G l sin(theta) = tau (seed 000), G = 1.5 N, l = 0.15 m,
    # I_R = 0.2 kg m^2. theta = 0 is the lower stop, so hold the link about theta0 = 1 rad
    # with a constant torque G l sin(theta0) and let it swing (damping B_R switched off for
    # the period): the linearised stiffness is G l cos(theta0).
    i_r, gl, theta0 = 0.2, 1.5 * 0.15, 1.0
    sim = Simulator('elbow')
    assert sim.model.dof_damping[0] == pytest.approx(0.02)      # B_R
    sim.model.dof_damping[0] = 0.0
    sim.data.qfrc_applied[0] = gl * math.sin(theta0)
    sim.data.qpos[0] = theta0 + 0.02
    t, q = _free_swing(sim, 20.0)   # period ~8 s
    expected = 2 * math.pi / math.sqrt(gl * math.cos(theta0) / i_r)
    x = q[:, 0] - theta0
    up = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
    assert len(up) >= 2
    assert float(np.mean(np.diff(t[up]))) == pytest.approx(expected, rel=0.01)
    assert np.max(np.abs(x)) == pytest.approx(0.02, rel=0.05)  # no energy gained or lost


def test_lowerlimb_conserves_energy_without_damping() -> None:
    sim = Simulator('lowerlimb')
    m, d = sim.model, sim.data
    m.dof_damping[:] = 0.0
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d.qpos[:] = [0.4, 1.0, 0.2]
    mujoco.mj_forward(m, d)
    e0 = float(d.energy.sum())
    lo, hi = sim.robot.lower + 0.02, sim.robot.upper - 0.02
    steps = 0
    while steps < 1000 and np.all(d.qpos > lo) and np.all(d.qpos < hi):
        mujoco.mj_step(m, d)
        steps += 1
        assert float(d.energy.sum()) == pytest.approx(e0, abs=2e-3 * abs(e0) + 1e-3)
    assert steps > 50  # it did swing (gravity moved it towards a stop)


def test_planar_arm_has_no_gravity_drift() -> None:
    sim = Simulator('planar_arm')
    q0 = sim.data.qpos.copy()
    _free_swing(sim, 2.0)
    assert np.allclose(sim.data.qpos, q0, atol=1e-12)
    assert np.allclose(sim.data.qvel, 0.0, atol=1e-12)


def test_parallel_end_effector_is_counterbalanced_and_has_reflected_inertia() -> None:
    sim = Simulator('parallel4')
    q0 = sim.data.qpos.copy()
    _free_swing(sim, 1.0)
    assert np.allclose(sim.data.qpos, q0, atol=1e-5)
    arm = sim.model.dof_armature
    assert np.all(arm[:3] > 0.0)
    # a constant force along x accelerates the effective mass 0.6 kg + armature
    sim = Simulator('parallel4')
    sim.model.dof_damping[:] = 0.0
    sim.data.qfrc_applied[0] = 1.0
    mujoco.mj_step(sim.model, sim.data)
    assert sim.data.qacc[0] == pytest.approx(1.0 / (0.6 + arm[0]), rel=1e-5)


def test_rehabroby_joint_gravity_and_inertia() -> None:
    sim = Simulator('rehabroby')
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    # armature = M-bar of seed 002 Table 4.1
    arm = [m.dof_armature[m.joint(j).dofadr[0]] for j in sim.robot.joint_names]
    assert arm == pytest.approx([17, 10, 48, 2, 30, 1])


def test_rehabroby_conserves_energy_without_damping() -> None:
    sim = Simulator('rehabroby')
    m, d = sim.model, sim.data
    m.dof_damping[:] = 0.0
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d.qpos[[m.joint(j).qposadr[0] for j in ('shoulder_flexion', 'elbow', 'wrist')]] = [
        0.5, -0.8, 0.5]
    mujoco.mj_forward(m, d)
    e0 = float(d.energy.sum())
    for _ in range(500):
        mujoco.mj_step(m, d)
    assert float(d.energy.sum()) == pytest.approx(e0, rel=1e-4)
    assert np.any(np.abs(d.qvel) > 1e-3)   # it moved under gravity


def test_finger_accelerates_its_moving_mass_and_friction_holds_small_forces() -> None:
    sim = Simulator('finger')
    m, d = sim.model, sim.data
    d.qpos[:] = [0.05, 0.05]
    d.qfrc_applied[:] = [1.0, 0.005]   # 0.005 N < Coulomb friction 0.0137 N
    mujoco.mj_step(m, d)
    moving = 0.05 + 0.15               # slider mass + armature, kg
    assert d.qacc[0] == pytest.approx((1.0 - 0.0137) / moving, rel=0.02)
    assert abs(d.qacc[1]) < 0.2 * 0.005 / moving   # friction takes (nearly) all of it
