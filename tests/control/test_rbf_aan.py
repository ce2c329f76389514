"""Seed 003 ch. 3: the direction-specific model learns a flexion-only viscous field."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_control.core.base import build_config
from rehab_control.core.rbf_aan import RbfAanConfig, RbfAanController
from rehab_control.core.trajectories import random_targets
from tests.control._sim import control_input

FIELD_C = 1.0  # N*s/m, opposing flexion only (seed 003 experiment 2)
M_FINGER = 0.05  # kg, finger + mechanism


def _run(model: str, duration: float, decay_tau: float = float('inf'), gamma: float = 0.002
         ) -> RbfAanController:
    # Gamma = 0.002 (10x the paper's adaptation rate) so the estimates settle within a fast
    # test; the paper's value gives the same picture over a few minutes.
    cfg = build_config(RbfAanConfig, {'model': model, 'gamma': gamma, 'decay_tau': decay_tau})
    ctl = RbfAanController(cfg, 1)
    traj = random_targets(np.random.default_rng(3), 0.005, 0.109, 1.5,
                          int(duration * 1.5) + 2, min_distance=0.02)
    dt = 1e-3
    x, xd = float(traj.sample(0.0)[0][0]), 0.0
    for k in range(int(duration / dt)):
        t = k * dt
        pos, vel, acc = traj.sample(t)
        out = ctl.step(control_input(t, x, xd, (pos, vel, acc)), dt)
        # Person: feed-forward of their own finger's inertia plus a PD pull to the target.
        f_h = M_FINGER * acc[0] + 10.0 * (pos[0] - x) + 1.0 * (vel[0] - xd)
        f_field = -FIELD_C * xd if xd > 0.0 else 0.0
        xdd = (out.effort[0] + f_h + f_field) / M_FINGER
        xd += dt * xdd  # semi-implicit Euler at 1 kHz
        x += dt * xd
    return ctl


@pytest.fixture(scope='module')
def learned() -> dict[str, dict[str, np.ndarray]]:
    return {m: _run(m, 30.0).damping_stiffness() for m in ('direction', 'single')}


def test_direction_specific_model_learns_flexion_damping_only(learned) -> None:
    est = learned['direction']
    assert est['b_alpha'][0] > 0.7 * FIELD_C  # flexion damping rises towards C
    assert abs(est['b_beta'][0]) < 0.1 * FIELD_C  # extension damping stays near zero
    assert abs(est['k_alpha'][0]) < 0.25 and abs(est['k_beta'][0]) < 0.25  # N/m


def test_single_mass_model_wrongly_raises_stiffness(learned) -> None:
    single = learned['single']
    direction = learned['direction']
    assert single['k_gamma'][0] > 0.35
    worst_dir = max(abs(direction['k_alpha'][0]), abs(direction['k_beta'][0]))
    assert single['k_gamma'][0] > 2.0 * worst_dir
    assert single['b_gamma'][0] < direction['b_alpha'][0]


def test_force_decay_forgets_assistance_when_there_is_no_error() -> None:
    """eq. 3.4 first term: with s = 0 the modelled force Y a decays as exp(-t / tau)."""
    cfg = build_config(RbfAanConfig, {'decay_tau': 1.0})
    ctl = RbfAanController(cfg, 1)
    ctl.a_hat[:] = np.linspace(-0.5, 1.0, ctl.m)  # some learned model
    target = ([0.05], [0.0], [0.0])
    first = ctl.step(control_input(0.0, 0.05, 0.0, target), 1e-3).effort[0]
    for k in range(1, 1001):
        last = ctl.step(control_input(k * 1e-3, 0.05, 0.0, target), 1e-3).effort[0]
    assert first != 0.0
    assert last / first == pytest.approx(np.exp(-1.0), rel=2e-3)
    # With tau = inf (experiments 1, 2, 4) nothing is forgotten.
    keep = RbfAanController(RbfAanConfig(), 1)
    keep.a_hat[:] = 0.3
    f0 = keep.step(control_input(0.0, 0.05, 0.0, target), 1e-3).effort[0]
    for k in range(1, 200):
        f1 = keep.step(control_input(k * 1e-3, 0.05, 0.0, target), 1e-3).effort[0]
    assert f1 == pytest.approx(f0, rel=1e-12)
