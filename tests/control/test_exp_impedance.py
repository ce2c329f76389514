"""Seed 004 exponential impedance law, disturbance response and the cascaded torque loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.base import build_config
from rehab_control.core.design import exp_gains
from rehab_control.core.exp_impedance import (
    CascadedTorqueLoop,
    ExpImpedanceConfig,
    ExpImpedanceController,
)
from rehab_control.core.gravity import SinusoidalGravity
from tests.control._sim import control_input, rk4

ANKLE = {'A': (30.0, 0.07), 'B': (100.0, 0.05), 'C': (300.0, 0.03)}  # Table 6 (S0, e_max)
J_ANKLE = 0.0065 + 4.93e-3  # foot about the ankle + reflected motor inertia (SPEC 1.6)
B_ANKLE = 0.05  # N*m*s/rad, small joint friction


@pytest.mark.parametrize('name', sorted(ANKLE))
def test_torque_error_curve_passes_through_emax_taumax(name: str) -> None:
    slope, e_max = ANKLE[name]
    ctl = ExpImpedanceController(
        build_config(ExpImpedanceConfig, {'slope': slope, 'max_error': e_max, 'kd': 0.0}), 1)
    hold = ([0.0], [0.0], [0.0])
    at_emax = ctl.step(control_input(0.0, -e_max, 0.0, hold), 0.01)
    assert at_emax.effort[0] == pytest.approx(10.0, rel=1e-6)
    small = ctl.step(control_input(0.0, -1e-5, 0.0, hold), 0.01)
    assert small.effort[0] / 1e-5 == pytest.approx(slope, rel=2e-3)  # initial slope S0
    beyond = ctl.step(control_input(0.0, 2.0 * e_max, 0.0, hold), 0.01)
    assert beyond.effort[0] == -10.0 and beyond.saturated  # clipped at the ankle limit
    assert ctl.step(control_input(0.0, 0.5 * e_max, 0.0, hold), 0.01).effort[0] < 0.0


def _disturbance_run(name: str, peak: float, limit: float = 10.0) -> float:
    """Seed 004 section 4.4: theta_d = 0, disturbance ramped 0 -> peak in 1 s, held 1 s."""
    slope, e_max = ANKLE[name]
    ctl = ExpImpedanceController(build_config(ExpImpedanceConfig, {
        'slope': slope, 'max_error': e_max, 'max_torque': 10.0, 'effort_limit': limit}), 1)
    dt = 0.002
    x = np.zeros(2)
    hold = ([0.0], [0.0], [0.0])
    for k in range(int(2.0 / dt)):
        t = k * dt
        tau = ctl.step(control_input(t, x[0], x[1], hold), dt).effort[0]
        dist = peak * min(t, 1.0)

        def f(z: np.ndarray, u: float = tau + dist) -> np.ndarray:
            return np.array([z[1], (u - B_ANKLE * z[1]) / J_ANKLE])

        x = rk4(f, x, dt, 4)
    return abs(x[0])


def test_steady_error_at_10_nm_is_e_max_and_ordered_a_b_c() -> None:
    # With a 5 % torque margin above T_max the equilibrium under 10 N*m is exactly e_max.
    errors = {name: _disturbance_run(name, 10.0, limit=10.5) for name in ANKLE}
    for name, err in errors.items():
        assert err == pytest.approx(ANKLE[name][1], rel=0.01)
    assert errors['A'] > errors['B'] > errors['C']
    # As in the seed (limit = T_max = 10 N*m) every error >= e_max is a neutral equilibrium
    # (the robot is saturated at exactly the disturbance), so the joint coasts a little past
    # e_max: "the angle error almost reached" e_max (seed 004 Fig. 5d).
    for name, (_, e_max) in ANKLE.items():
        assert e_max * 0.99 < _disturbance_run(name, 10.0) < e_max * 1.25
    # Smaller disturbances: the error follows the inverse of the exponential law.
    k1, k2 = exp_gains(100.0, 0.05, 10.0)
    assert _disturbance_run('B', 4.0) == pytest.approx(math.log1p(4.0 / k1) / k2, rel=0.01)


def test_gravity_hook_and_hip_counterbalance() -> None:
    cfg = build_config(ExpImpedanceConfig, {'effort_limit': [50.0, 20.0, 10.0],
                                            'gravity_moment': [30.0, 8.0, 0.5],
                                            'counterbalance_moment': 12.0})
    ctl = ExpImpedanceController(cfg, 3)
    q = np.array([0.703, 0.097, 0.0])  # seed 004 section 4.5 posture
    out = ctl.step(control_input(0.0, q, np.zeros(3), (q, np.zeros(3), np.zeros(3))), 0.01)
    expected = np.array([30.0 - 12.0, 8.0, 0.5]) * np.sin(q)
    np.testing.assert_allclose(out.effort, expected)
    np.testing.assert_allclose(out.assistance, 0.0)
    hooked = ExpImpedanceController(cfg, 3, gravity=SinusoidalGravity(np.array([1.0, 1, 1])))
    out2 = hooked.step(control_input(0.0, q, np.zeros(3), (q, np.zeros(3), np.zeros(3))), 0.01)
    np.testing.assert_allclose(out2.effort, np.sin(q))


def test_cascaded_pi_loops_track_a_torque_step() -> None:
    """Motor inertia J_m behind a stiff transmission K: measured torque follows the step."""
    j_m, k_tr, n_ratio = 4.12e-5, 2000.0, 15.0  # 400 W motor, 15:1 (seed 004 Tables 3-4)
    loop = CascadedTorqueLoop(k_o=2.0, i_o=0.0, k_i=0.02, i_i=10.0, command_limit=4.8)
    dt = 1e-4
    z = np.zeros(2)  # motor angle, motor velocity (joint held fixed)
    torque = 0.0
    for _ in range(int(0.3 / dt)):
        torque = k_tr * z[0] / n_ratio  # joint torque through the spring
        u = float(loop.step(np.array([5.0]), np.array([torque]), np.array([z[1]]), dt)[0])

        def f(s: np.ndarray, u: float = u) -> np.ndarray:
            return np.array([s[1], (u - k_tr * s[0] / n_ratio**2) / j_m])

        z = rk4(f, z, dt)
    assert torque == pytest.approx(5.0, rel=1e-3)
