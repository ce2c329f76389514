"""Seed 003 ch. 2 success-rate gain adaptation: success -> alpha / (alpha + 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.base import build_config
from rehab_control.core.success_rate_pd import SuccessRatePdConfig, SuccessRatePdController
from tests.control._sim import control_input


def _hit_probability(kp: float) -> float:
    """Model person: more assistance (k_p) -> more hits; 50 % at 150 N/m."""
    return 1.0 / (1.0 + math.exp(-(kp - 150.0) / 25.0))


@pytest.mark.parametrize('alpha', [1.0, 3.0, 99.0])
def test_long_run_success_approaches_alpha_over_alpha_plus_one(alpha: float) -> None:
    rho = 1.0
    cfg = build_config(SuccessRatePdConfig, {'alpha': alpha, 'rho_p': rho, 'rho_d': 0.0,
                                             'kp_init': 100.0, 'kp_max': 5000.0})
    ctl = SuccessRatePdController(cfg, 1)
    rng = np.random.default_rng(20240601 + int(alpha))
    hits = judged = 0
    kp_seen = []
    for _ in range(20000):
        blocked = rng.random() < 0.15  # ~15 % blocked notes never adapt
        ctl.set_blocked(blocked)
        hit = bool(rng.random() < _hit_probability(float(ctl.kp[0])))
        kp_before = float(ctl.kp[0])
        ctl.on_note_result(hit, blocked)
        ctl.set_blocked(False)
        if blocked:
            assert ctl.kp[0] == kp_before
            continue
        judged += 1
        hits += hit
        kp_seen.append(float(ctl.kp[0]))
    kp = np.array(kp_seen)
    assert kp.min() > cfg.kp_min and kp.max() < cfg.kp_max  # bounds never clipped
    target = alpha / (alpha + 1.0)
    rate = hits / judged
    # With unclipped gains k_N = k_0 - rho H + alpha rho M exactly, so
    # H / N - alpha / (alpha + 1) = (k_0 - k_N) / (rho N (alpha + 1)): the deviation is set
    # by how far the gain wandered, whatever the person's hit curve.
    bound = (kp.max() - kp.min() + abs(kp[0] - 100.0)) / (rho * judged * (alpha + 1.0))
    assert abs(rate - target) <= bound + 1e-12
    assert abs(rate - target) < 0.01


def test_blocked_notes_use_fixed_high_gains_and_lanes_adapt_their_finger() -> None:
    ctl = SuccessRatePdController(SuccessRatePdConfig(), 2)
    tgt = ([0.05, 0.05], [0.0, 0.0], [0.0, 0.0])
    free = ctl.step(control_input(0.0, 0.04, 0.0, tgt), 1e-3)
    ctl.set_blocked(True)
    held = ctl.step(control_input(0.0, 0.04, 0.0, tgt), 1e-3)
    assert held.parameters['kp[0]'] == SuccessRatePdConfig().blocked_kp
    assert abs(held.effort[0]) > abs(free.effort[0])
    ctl.set_blocked(False)
    ctl.on_note_result(hit=False, blocked=False, lane=0)
    assert ctl.kp[0] == 100.0 + 3.0 * 5.0 and ctl.kp[1] == 100.0
    ctl.on_note_result(hit=True, blocked=False, lane=2)
    assert ctl.kp[0] == 110.0 and ctl.kp[1] == 95.0
