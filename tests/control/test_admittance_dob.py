"""Seed 002 robust position control with the LKF disturbance estimator (SPEC 2.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.admittance_dob import AdmittanceDobConfig, AdmittanceDobController
from rehab_control.core.base import build_config
from rehab_control.core.kalman import DisturbanceKalman
from rehab_control.core.trajectories import Hold, MinimumJerk
from tests.control._sim import control_input, rk4

M, B_V, K_TR = 2.0, 0.0139, 1.98  # theta4, seed 002 Table 4.1
TS = 1.0 / 500.0


def _plant_step(x: np.ndarray, u: float, t: float, disturbance, substeps: int = 4):
    """M q'' = K_tr u - B_v q' - d(t, q), integrated over one sample with u held."""
    h = TS / substeps
    for i in range(substeps):
        ti = t + i * h

        def f(z: np.ndarray, ti: float = ti) -> np.ndarray:
            return np.array([z[1], (K_TR * u - B_V * z[1] - disturbance(ti, z[0])) / M])

        x = rk4(f, x, h)
    return x


def test_lkf_tracks_an_injected_disturbance() -> None:
    """Plant held near 0 by a plain PD; d(t) = 1.5 N*m + 0.8 N*m sine is recovered."""
    for freq in (0.5, 1.0):
        kf = DisturbanceKalman.for_joints([M], [B_V], [K_TR], TS)

        def d(t: float, q: float, freq: float = freq) -> float:
            return 1.5 + 0.8 * math.sin(2.0 * math.pi * freq * t)

        x = np.zeros(2)
        u_prev = 0.0
        errs = []
        for k in range(2500):
            t = k * TS
            est = kf.update(np.array([u_prev]), np.array([x[0]]))
            if t > 1.0:
                errs.append(est[0, 2] - d(t, x[0]))
            u = -12.6 * x[0] - 5.0 * x[1] + 0.5 * math.sin(3.0 * t)  # PD + excitation
            x = _plant_step(x, u, t, d)
            u_prev = u
        err = np.array(errs)
        # No bias on the constant part; the seed's Q = diag(0.1, 0.1, 1e6) lets the velocity
        # state absorb part of a changing d, so d_hat lags the sine by ~37 ms: the error
        # amplitude is 0.8 * 2 pi f * lag. Require a lag below 50 ms.
        assert abs(err.mean()) < 0.01
        assert np.max(np.abs(err)) < 0.8 * 2.0 * math.pi * freq * 0.05


def _dob_run(use_estimator: bool, gravity_moment: float) -> float:
    """Seed 002 section 4.2: theta4 0 -> 90 deg in 10 s (min jerk), 0.75 A, 2 Hz on r."""
    cfg = build_config(AdmittanceDobConfig, {'use_estimator': use_estimator,
                                             'use_admittance': False})
    ctl = AdmittanceDobController(cfg, 1)
    traj = MinimumJerk(0.0, math.pi / 2.0, 10.0)
    x = np.zeros(2)
    worst = 0.0
    for k in range(int(11.0 / TS)):
        t = k * TS
        target = traj.sample(t)
        out = ctl.step(control_input(t, x[0], x[1], target), TS)
        u = out.parameters['i_r']

        def d(ti: float, q: float, u: float = u) -> float:
            # "added to the reference input": the current the plant receives is u + 0.75 sin,
            # i.e. an equivalent disturbance d = -K_tr 0.75 sin(4 pi t) unknown to the
            # controller, plus the passive forearm's gravity moment the seed lumps into d.
            return -K_TR * 0.75 * math.sin(4.0 * math.pi * ti) + gravity_moment * math.sin(q)

        x = _plant_step(x, u, t, d)
        worst = max(worst, abs(target[0][0] - x[0]))
    return math.degrees(worst)


def test_seed_002_experiment_error_14_deg_without_below_1_deg_with() -> None:
    # The seed's ~14 deg needs an unmodelled load of K_tr k_p * 0.24 rad ~ 6 N*m at 90 deg:
    # the passive forearm+hand (~1.6 kg at 0.17 m) plus the exoskeleton forearm link and
    # handle (~2.2 kg at 0.16 m). The 2 Hz current disturbance alone moves the linear
    # plant by only ~0.3 deg (|K_tr 0.75 / (M w^2 - ... )| at 4 pi rad/s).
    without = _dob_run(False, 6.0)
    with_est = _dob_run(True, 6.0)
    assert 12.0 < without < 16.0
    assert with_est < 1.0
    assert with_est < 0.1 * without


def test_estimator_also_removes_the_pure_sinusoidal_disturbance() -> None:
    without = _dob_run(False, 0.0)
    with_est = _dob_run(True, 0.0)
    # Analytic steady amplitude without the estimator: K_tr 0.75 / |2 (j w)^2 + 10 j w + 25|.
    w = 4.0 * math.pi
    analytic = math.degrees(K_TR * 0.75 / abs(complex(25.0 - 2.0 * w * w, 10.0 * w)))
    assert without > analytic  # the start-up transient adds to the steady response
    assert with_est < 0.35 * without


def test_admittance_filter_moves_the_reference_with_the_applied_torque() -> None:
    """eq. 3.1 with K_d = 0: a constant torque gives q_a' -> tau / B_d (elbow 4, 3)."""
    ctl = AdmittanceDobController(AdmittanceDobConfig(), 1)
    hold = Hold([0.0])
    for k in range(1500):  # 15 s = 11 time constants M_d / B_d
        out = ctl.step(control_input(k * 0.01, 0.0, 0.0, hold.sample(0.0), 0.6), 0.01)
    assert ctl.q_a_dot[0] == pytest.approx(0.6 / 3.0, rel=1e-3)
    assert out.reference[0] == pytest.approx(ctl.q_a[0])


def test_gains_come_from_pole_placement_and_output_is_k_tr_times_current() -> None:
    ctl = AdmittanceDobController(AdmittanceDobConfig(), 1)
    assert ctl.kp[0] == pytest.approx(12.6301, rel=1e-3)
    assert ctl.kd[0] == pytest.approx(5.0435, rel=1e-3)
    out = ctl.step(control_input(0.0, 0.0, 0.0, ([0.1], [0.0], [0.0])), TS)
    assert out.effort[0] == pytest.approx(K_TR * out.parameters['i_r'])


def _resistive_run(push: float, seconds: float) -> tuple[np.ndarray, list[float]]:
    """Closed loop in resistive mode: the subject pushes with ``push`` N*m on the plant (the
    force sensor measures it) while the target moves away; returns the state and the
    reference history."""
    ctl = AdmittanceDobController(AdmittanceDobConfig(), 1)
    ctl.set_resistive(True)
    traj = MinimumJerk(0.0, -math.pi / 2.0, seconds)   # the target goes the other way
    x = np.zeros(2)
    refs = []
    for k in range(int(seconds / TS)):
        t = k * TS
        out = ctl.step(control_input(t, x[0], x[1], traj.sample(t), push), TS)
        refs.append(float(out.reference[0]))
        x = _plant_step(x, out.parameters['i_r'], t, lambda ti, q: -push)
    return x, refs


def test_resistive_mode_moves_only_as_the_subject_pushes_against_the_admittance() -> None:
    """Seed 002 RAT: the robot follows the pure admittance response to the subject's torque,
    q_r' -> tau / B_d = 0.6 / 3 rad/s (elbow M_d 4, B_d 3), and ignores the target."""
    x, refs = _resistive_run(0.6, 15.0)
    assert refs[0] == pytest.approx(0.0, abs=1e-6)
    assert (refs[-1] - refs[-501]) / (500 * TS) == pytest.approx(0.2, rel=2e-3)
    assert x[1] == pytest.approx(0.2, rel=0.02)   # the inner loop tracks it
    # pure mass-damper response q_a(t) = tau/B (t - tau_m (1 - exp(-t / tau_m))), tau_m = M/B
    t_end, tau_m = 15.0, 4.0 / 3.0
    analytic = 0.6 / 3.0 * (t_end - tau_m * (1.0 - math.exp(-t_end / tau_m)))
    assert refs[-1] == pytest.approx(analytic, rel=2e-3)
    still, _ = _resistive_run(0.0, 3.0)
    assert abs(still[0]) < 1e-3   # without a push the robot holds, whatever the target does


def test_resistive_switch_keeps_the_reference_and_leaving_returns_to_the_target() -> None:
    ctl = AdmittanceDobController(AdmittanceDobConfig(), 1)
    out = ctl.step(control_input(0.0, 0.3, 0.0, ([0.3], [0.0], [0.0]), 0.5), TS)
    before = float(out.reference[0])
    ctl.set_resistive(True)
    out = ctl.step(control_input(TS, 0.3, 0.0, ([0.8], [0.0], [0.0]), 0.5), TS)
    assert float(out.reference[0]) == pytest.approx(before, abs=1e-5)  # no step, target ignored
    ctl.set_resistive(False)
    out = ctl.step(control_input(2 * TS, 0.3, 0.0, ([0.8], [0.0], [0.0]), 0.0), TS)
    assert float(out.reference[0]) == pytest.approx(0.8)   # position control on the target
