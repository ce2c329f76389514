"""Seed 003 ch. 5 internal-model adaptive control on a 2-DOF task-space (x, y) plant."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_control.core.base import build_config
from rehab_control.core.internal_model import (
    InternalModelConfig,
    InternalModelController,
    UnstructuredModel,
)
from rehab_control.core.rbf import RbfGrid
from rehab_control.core.trajectories import center_out
from tests.control._sim import control_input, rk4

HOME = np.array([0.0, 0.35])  # m, 0.35 m in front of the shoulder (seed 003 section 5.2.3)
M0 = np.diag([2.0, 1.6])  # kg: the part of the hand+robot inertia the patient handles
KP_H, KD_H = 3.0, 1.0  # patient's own stabilising PD (N/m, N*s/m)


def _controller(**params: object) -> InternalModelController:
    base: dict[str, object] = {'effort_limit': 1e6}  # no clipping, so the proof applies
    base.update(params)
    return InternalModelController(build_config(InternalModelConfig, base), 2)


def _deficiency(model: UnstructuredModel) -> np.ndarray:
    """True deficiency parameters theta_D: an x/y-dependent extra mass of up to ~0.5 kg."""
    rng = np.random.default_rng(7)
    theta = np.zeros(model.n_params)
    r = model.r
    theta[0:r] = 0.3 + 0.2 * rng.random(r)  # M_xx
    theta[r:2 * r] = 0.1 * (rng.random(r) - 0.5)  # M_xy
    theta[2 * r:3 * r] = 0.2 + 0.3 * rng.random(r)  # M_yy
    return theta


def _plant_accel(model, theta_d, x, xd, f_r, v_dot):
    """(M0 + M_D(x)) x'' + C_D(x, x') x' = f_h + f_r, patient f_h = M0 v' - PD."""
    m = M0 + model.mass_matrix(theta_d, x)
    c = model.coriolis(theta_d, x, xd)
    return np.linalg.solve(m, f_r + M0 @ v_dot - c @ xd), m


def test_christoffel_coriolis_makes_mdot_minus_2c_skew_symmetric() -> None:
    rbf = RbfGrid.from_variance(np.array([-0.2, 0.15]), np.array([0.2, 0.55]), 4, 0.003)
    model = UnstructuredModel(rbf, inertial=True, gravity=True)
    rng = np.random.default_rng(1)
    for _ in range(20):
        theta = rng.normal(size=model.n_params)
        x = HOME + rng.uniform(-0.15, 0.15, 2)
        xd = rng.normal(size=2)
        dm = model.mass_gradient(theta, x)
        # analytic dM/dx against central differences
        for axis in range(2):
            h = np.zeros(2)
            h[axis] = 1e-6
            fd = (model.mass_matrix(theta, x + h) - model.mass_matrix(theta, x - h)) / 2e-6
            np.testing.assert_allclose(dm[:, :, axis], fd, rtol=1e-6, atol=1e-6)
        m_dot = dm @ xd
        n = m_dot - 2.0 * model.coriolis(theta, x, xd)
        np.testing.assert_allclose(n + n.T, 0.0, atol=1e-10)
        # The regressor reproduces M v' + C v + G (seed 003 eq. 5.18).
        v, v_dot = rng.normal(size=2), rng.normal(size=2)
        direct = (model.mass_matrix(theta, x) @ v_dot + model.coriolis(theta, x, xd) @ v
                  + model.force(theta, x))
        np.testing.assert_allclose(model.regressor(x, xd, v, v_dot) @ theta, direct,
                                   rtol=1e-10, atol=1e-10)


def test_lyapunov_derivative_is_negative_along_reaches() -> None:
    """V = 1/2 s'Ms + 1/2 x~'N x~ + 1/2 Gamma |theta_hat - theta_D|^2 has V' = -s'K_D s <= 0."""
    ctl = _controller()
    model = ctl.model
    theta_d = _deficiency(model)
    gamma = ctl.config.gamma
    lam = ctl.lam
    k_p = ctl.kp + KP_H
    k_d = ctl.kd + KD_H
    n_mat = np.diag(k_p - k_d * lam)  # = 0 here: K_P = K_D Lambda for robot and patient
    traj = center_out(HOME, 0.15, 8, 1.0, rng=np.random.default_rng(5))
    dt = 1e-3
    x, xd = HOME.copy(), np.zeros(2)
    v_dots, lyap = [], []
    for k in range(int(6.0 / dt)):
        t = k * dt
        pos, vel, acc = traj.sample(t)
        out = ctl.step(control_input(t, x, xd, (pos, vel, acc)), dt)
        theta_pre = ctl.theta - dt * ctl.last_rate  # the estimate used for this force
        x_t, x_t_dot = x - pos, xd - vel
        s = x_t_dot + lam * x_t
        v_dot_ref = acc - lam * x_t_dot
        f_r = out.effort - KP_H * x_t - KD_H * x_t_dot  # robot + patient feedback
        xdd, m = _plant_accel(model, theta_d, x, xd, f_r, v_dot_ref)
        s_dot = (xdd - acc) + lam * x_t_dot
        m_dot = model.mass_gradient(theta_d, x) @ xd + 0.0  # M0 is constant
        v_dot = (s @ m @ s_dot + 0.5 * s @ m_dot @ s + x_t @ n_mat @ x_t_dot
                 + gamma * (theta_pre - theta_d) @ ctl.last_rate)
        # V' equals -s^T K_D s identically (not only its sign): the adaptation sign of
        # erratum E6 cancels the parameter-error cross term exactly.
        assert v_dot == pytest.approx(-s @ (k_d * s), rel=1e-6, abs=1e-12)
        v_dots.append(v_dot)
        lyap.append(0.5 * s @ m @ s + 0.5 * gamma * np.sum((theta_pre - theta_d) ** 2))

        def f(z: np.ndarray, pos=pos, vel=vel, acc=acc, force=out.effort) -> np.ndarray:
            xt, xtd = z[:2] - pos, z[2:] - vel
            fr = force - KP_H * xt - KD_H * xtd
            a, _ = _plant_accel(model, theta_d, z[:2], z[2:], fr, acc - lam * xtd)
            return np.concatenate([z[2:], a])

        z = rk4(f, np.concatenate([x, xd]), dt)
        x, xd = z[:2], z[2:]
    assert max(v_dots) <= 0.0
    lyap_arr = np.array(lyap)
    # Sampled V along the discrete-time run: it may only rise by the O(dt^2) effect of the
    # zero-order hold between samples; 1e-7 of V(0) per step bounds that here.
    assert np.max(np.diff(lyap_arr)) <= 1e-7 * lyap_arr[0]
    assert lyap_arr[-1] < lyap_arr[0]


def test_non_inertial_comparison_model_learns_position_forces_only() -> None:
    ctl = _controller(model='non_inertial')
    assert ctl.model.pairs == [] and ctl.model.gravity
    x = HOME.copy()
    out = ctl.step(control_input(0.0, x, np.zeros(2), (HOME + [0.01, 0.0], [0.0, 0.0],
                                                           [0.0, 0.0])), 1e-3)
    assert out.effort[0] > 0.0  # pulls towards the target
    assert np.any(ctl.theta != 0.0)


def _reach_rms(model: str, gamma: float) -> float:
    """RMS hand error (m) of the second round of 8 centre-out reaches (1 s each, 0.15 m).

    The patient's internal model misses 1.2 kg of the hand+robot inertia (the inertial
    deficiency the seed's controller is built to learn); robot gains are the seed's low
    comparison gains K_rp = 1.8, K_rd = 0.3.
    """
    ctl = InternalModelController(build_config(InternalModelConfig, {
        'model': model, 'gamma': gamma, 'kp': 1.8, 'kd': 0.3, 'effort_limit': 1e3}), 2)
    rng = np.random.default_rng(5)
    m_plant = M0 + 1.2 * np.eye(2)
    dt = 2e-3
    x, xd = HOME.copy(), np.zeros(2)
    rms = 0.0
    for _round in range(2):
        traj = center_out(HOME, 0.15, 8, 1.0, rng=rng)
        sq = []
        for k in range(int(traj.duration / dt)):
            t = k * dt
            pos, vel, acc = traj.sample(t)
            out = ctl.step(control_input(t, x, xd, (pos, vel, acc)), dt)
            f_h = M0 @ acc - KP_H * (x - pos) - KD_H * (xd - vel)
            xd = xd + dt * np.linalg.solve(m_plant, out.effort + f_h)
            x = x + dt * xd
            sq.append(float(np.sum((x - pos) ** 2)))
        rms = float(np.sqrt(np.mean(sq)))
    return rms


def test_inertial_model_assists_fast_reaches_better_than_non_inertial_aan() -> None:
    # Gamma = 0.1 s (faster learning than the seed's 10 s) so two rounds suffice.
    inertial = _reach_rms('inertial', 0.1)
    non_inertial = _reach_rms('non_inertial', 0.1)
    no_learning = _reach_rms('inertial', 1e12)
    assert inertial < 0.75 * non_inertial
    assert inertial < no_learning


def _one_pass_forces(gamma: float) -> tuple[float, float]:
    """RMS learned feed-forward ``Y theta_hat`` and RMS PD force (N) over one pass of the 8
    centre-out reaches of the seed (1 s, 0.15 m), seed comparison gains K_rp 1.8, K_rd 0.3,
    the plant of ``_reach_rms`` (1.2 kg of inertia the patient does not produce)."""
    ctl = InternalModelController(build_config(InternalModelConfig, {
        'model': 'inertial', 'gamma': gamma, 'kp': 1.8, 'kd': 0.3, 'effort_limit': 1e3}), 2)
    m_plant = M0 + 1.2 * np.eye(2)
    dt = 2e-3
    x, xd = HOME.copy(), np.zeros(2)
    traj = center_out(HOME, 0.15, 8, 1.0, rng=np.random.default_rng(5))
    ff, pd = [], []
    for k in range(int(traj.duration / dt)):
        t = k * dt
        pos, vel, acc = traj.sample(t)
        out = ctl.step(control_input(t, x, xd, (pos, vel, acc)), dt)
        feedback = -ctl.kp * (x - pos) - ctl.kd * (xd - vel)
        ff.append(float(np.sum((out.effort - feedback) ** 2)))
        pd.append(float(np.sum(feedback ** 2)))
        f_h = M0 @ acc - KP_H * (x - pos) - KD_H * (xd - vel)
        xd = xd + dt * np.linalg.solve(m_plant, out.effort + f_h)
        x = x + dt * xd
    return float(np.sqrt(np.mean(ff))), float(np.sqrt(np.mean(pd)))


def test_learned_feedforward_is_used_and_its_time_scale_is_set_by_gamma() -> None:
    """The adapted M_hat / C_hat feed-forward carries the robot force once it has learned
    (Gamma = 0.1 s: about twice the PD force within one pass), but with the seed's comparison
    value read as eq. 5.10's Gamma^-1 (Gamma = 10) one pass of 8 reaches learns almost
    nothing: the feed-forward stays below 5 % of the PD force, and the inertial and
    non-inertial controllers are then the same PD controller (arm-reaching protocol)."""
    ff_fast, pd_fast = _one_pass_forces(0.1)
    assert ff_fast > 1.5 * pd_fast
    ff_seed, pd_seed = _one_pass_forces(10.0)
    assert ff_seed < 0.05 * pd_seed
