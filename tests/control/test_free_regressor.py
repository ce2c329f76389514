"""Seed 000 free-regressor adaptive impedance control on a simulated 1-DOF elbow."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.base import build_config
from rehab_control.core.free_regressor import FreeRegressorConfig, FreeRegressorController
from rehab_control.core.trajectories import Hold, Sinusoid
from tests.control._sim import control_input, rk4

# "Unknown" plant (SPEC 1.1: G = 1.5 N for arm+robot; here heavier and with other I, B so
# the initial estimates are all wrong): I_R th'' + B_R th' + G l sin th = tau_m + tau_int.
I_R, B_R, G_TRUE, L = 0.12, 0.08, 2.4, 0.15
GAMMA = (10.0, 10.0, 2000.0)


def _simulate(gammas: tuple[float, float, float], duration: float, dt: float = 1e-3):
    cfg = build_config(FreeRegressorConfig, {
        'effort_limit': 100.0,  # no saturation, so eq. 23 applies exactly
        'inertia_init': 0.05, 'damping_init': 0.0, 'weight_init': 1.0,
        'gamma_inertia': gammas[0], 'gamma_damping': gammas[1], 'gamma_weight': gammas[2],
    })
    ctl = FreeRegressorController(cfg, 1)
    traj = Sinusoid(2.09, 5.0)  # seed 000 ROM 2.09 rad; T_c shortened to keep the test fast
    x = np.zeros(2)
    lyap, err, sat = [], [], False
    for k in range(int(duration / dt)):
        t = k * dt
        out = ctl.step(control_input(t, x[0], x[1], traj.sample(t)), dt)
        s = float(ctl.last_s[0])
        lyap.append(0.5 * I_R * s * s
                    + 0.5 * (I_R - ctl.i_hat[0]) ** 2 / gammas[0]
                    + 0.5 * (B_R - ctl.b_hat[0]) ** 2 / gammas[1]
                    + 0.5 * (G_TRUE - ctl.g_hat[0]) ** 2 / gammas[2])
        err.append(abs(x[0] - out.reference[0]))
        sat = sat or out.saturated
        tau = float(out.effort[0])

        def f(z: np.ndarray, tau: float = tau) -> np.ndarray:
            return np.array([z[1], (tau - B_R * z[1] - G_TRUE * L * math.sin(z[0])) / I_R])

        x = rk4(f, x, dt, 2)
    return np.array(lyap), np.array(err), sat, ctl


def test_error_converges_and_lyapunov_never_increases() -> None:
    lyap, err, saturated, ctl = _simulate(GAMMA, 12.0)
    assert not saturated
    # V' = -(B_R + K) s^2 <= 0 (seed 000 eq. 23). The controller runs at 1 kHz with a
    # zero-order hold and Euler-integrated estimates, which perturbs V by O(dt^2) per
    # step; 1e-6 of V(0) per step is three orders above what that perturbation reaches
    # here and two below a single step of the real decrease at the start.
    # (With the adaptation signs flipped the largest step increase is ~1e-3 V(0).)
    assert np.max(np.diff(lyap)) <= 1e-6 * lyap[0]
    assert lyap[-1] < 0.5 * lyap[0]
    # e -> 0: after the move (t > 5 s) the tracking error of th_i decays well below its peak.
    assert err[-200:].max() < 0.05 * err.max()
    assert err.max() < 1e-3  # K = 100 keeps th on th_i even before adaptation
    assert ctl.g_hat[0] == pytest.approx(G_TRUE, rel=0.05)


def test_impedance_trajectory_yields_to_the_patient() -> None:
    """eq. 6: a constant interaction torque deflects th_i by tau/Q at rest (E2)."""
    for q_imp in (1.0, 4.0):
        cfg = build_config(FreeRegressorConfig, {'imp_stiffness': q_imp})
        ctl = FreeRegressorController(cfg, 1)
        hold = Hold([0.5])
        for k in range(3000):
            out = ctl.step(control_input(k * 1e-2, 0.5, 0.0, hold.sample(0.0), 0.4), 1e-2)
        # slowest pole of J s^2 + O s + Q is -0.27 1/s for Q = 1: 30 s leaves < 0.1 %
        assert out.reference[0] - 0.5 == pytest.approx(0.4 / q_imp, rel=2e-3)


def test_state_round_trip_and_validation() -> None:
    ctl = FreeRegressorController(FreeRegressorConfig(), 1)
    ctl.i_hat[:] = 0.3
    state = ctl.get_state()
    other = FreeRegressorController(FreeRegressorConfig(), 1)
    other.set_state(state)
    assert other.i_hat[0] == 0.3
    from rehab_control.errors import ConfigError

    with pytest.raises(ConfigError, match='G_hat'):
        other.set_state({'I_hat': [0.1], 'B_hat': [0.0], 'G_hat': [1e9]})
    with pytest.raises(ConfigError, match='B_hat'):
        other.set_state({'I_hat': [0.1], 'G_hat': [1.0]})


def test_estimates_freeze_while_the_torque_saturates() -> None:
    ctl = FreeRegressorController(FreeRegressorConfig(), 1)  # 1.2 N*m limit
    before = ctl.get_state()
    out = ctl.step(control_input(0.0, 0.0, 0.0, ([1.0], [0.0], [0.0])), 1e-3)  # 1 rad off
    assert out.saturated and abs(out.effort[0]) == pytest.approx(1.2)
    assert ctl.get_state() == before
    out = ctl.step(control_input(0.0, 0.0, 0.0, ([1e-4], [0.0], [0.0])), 1e-3)
    assert not out.saturated and ctl.get_state() != before
