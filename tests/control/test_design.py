"""Gain design against the seeds' published tables (seed 002 Table 4.1, seed 004 Tables 6-7)."""

from __future__ import annotations

import math

import pytest

from rehab_control.core.design import exp_gains, exp_torque, pole_placement
from rehab_control.errors import ConfigError

# Seed 002 Table 4.1: (M, B_v, K_tr) -> (k_p, k_d). theta6's M is blank; erratum E5: M6 = 1.
TABLE_4_1 = {
    'theta1': ((17.0, 0.0139, 3.96), (53.6778, 21.4611)),
    'theta2': ((10.0, 0.0379, 2.77), (45.14, 18.0369)),
    'theta3': ((48.0, 0.0029, 16.0664), (37.3563, 14.9378)),
    'theta4': ((2.0, 0.0139, 1.98), (12.6301, 5.0435)),
    'theta5': ((30.0, 0.0014, 16.7120), (22.4457, 8.9755)),
    'theta6': ((1.0, 0.0011, 2.59), (4.8277, 1.9301)),
}


@pytest.mark.parametrize('axis', sorted(TABLE_4_1))
def test_pole_placement_reproduces_table_4_1(axis: str) -> None:
    (m, b, k), (kp_paper, kd_paper) = TABLE_4_1[axis]
    k_p, k_d = pole_placement(m, b, k, 1.0 / math.sqrt(2.0), 0.4)
    assert k_p == pytest.approx(kp_paper, rel=1e-3)
    assert k_d == pytest.approx(kd_paper, rel=1e-3)


def test_pole_placement_meets_its_specification() -> None:
    k_p, k_d = pole_placement(2.0, 0.0139, 1.98, 0.6, 0.5)
    w0 = math.sqrt(1.98 * k_p / 2.0)
    xi = (0.0139 + 1.98 * k_d) / (2.0 * math.sqrt(2.0 * 1.98 * k_p))
    assert xi == pytest.approx(0.6, rel=1e-12)
    assert 1.0 / (xi * w0) == pytest.approx(0.5, rel=1e-12)


@pytest.mark.parametrize(
    'args', [(0.0, 0.01, 1.0, 0.7, 0.4), (1.0, -0.1, 1.0, 0.7, 0.4), (1.0, 0.0, 1.0, 0.7, 0.0),
             (1.0, 100.0, 1.0, 0.7, 0.4), (1.0, 0.0, math.nan, 0.7, 0.4)])
def test_pole_placement_rejects_impossible_input(args: tuple[float, ...]) -> None:
    with pytest.raises(ConfigError):
        pole_placement(*args)


# Seed 004: controllers A/B/C = (S0, e_max) and Table 6 (ankle, 10 N*m) / Table 7.
DESIGN = {'low': (30.0, 0.07), 'medium': (100.0, 0.05), 'high': (300.0, 0.03)}
TABLE_7 = {
    ('hip', 50.0): {'low': (0.44, 67.62), 'medium': (1.38, 72.30), 'high': (3.20, 93.67)},
    ('knee', 20.0): {'low': (0.59, 50.71), 'medium': (2.14, 46.73), 'high': (6.29, 47.65)},
    # The ankle row equals Table 6 (A, B, C).
    ('ankle', 10.0): {'low': (0.81, 37.01), 'medium': (3.98, 25.13), 'high': (43.42, 6.91)},
}
CASES = [(joint, tau, level) for (joint, tau) in TABLE_7 for level in DESIGN]


@pytest.mark.parametrize(('joint', 'max_torque', 'level'), CASES)
def test_exp_gains_reproduce_tables_6_and_7(joint: str, max_torque: float, level: str) -> None:
    slope, e_max = DESIGN[level]
    k1_paper, k2_paper = TABLE_7[(joint, max_torque)][level]
    k1, k2 = exp_gains(slope, e_max, max_torque)
    # The tables print 2 decimals (+-0.005); the paper's own solve was evidently a little
    # coarser (e.g. ankle C: the printed K1 K2 = 300.03, not 300), so allow half a unit of
    # the last digit plus 0.1 % of the value.
    assert abs(k1 - k1_paper) <= 0.005 + 1e-3 * k1_paper
    assert abs(k2 - k2_paper) <= 0.005 + 1e-3 * k2_paper
    # The defining properties hold to solver precision: slope S0 and the point (e_max, T_max).
    assert k1 * k2 == pytest.approx(slope, rel=1e-9)
    assert exp_torque(k1, k2, e_max) == pytest.approx(max_torque, rel=1e-9)


def test_exp_gains_rejects_curves_below_their_tangent() -> None:
    with pytest.raises(ConfigError, match='must exceed'):
        exp_gains(300.0, 0.05, 10.0)  # S0 e_max = 15 > 10
    with pytest.raises(ConfigError):
        exp_gains(-1.0, 0.05, 10.0)
