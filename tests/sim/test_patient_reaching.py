"""Seed 003 ch. 5 motor control model on the 2-DOF planar arm (SPEC section 1.5).

A plain-numpy two-link arm (no gravity, planar) driven only by the virtual patient makes the
8-target centre-out reaches of seed 003 section 5.2.3 (home 0.35 m in front of the shoulder,
targets at 0.15 m, 1 s minimum-jerk). The unimpaired model (eq. 5.3, profile arm_healthy)
must reach straight; the impaired one (arm_impaired: weight 0.1..1 over a workspace region,
noise variance 0.001 N*m^2, the region around home) must deviate (seed 003 Fig. 5.2).
"""

from __future__ import annotations

import math

import numpy as np

from rehab_sim.core.patient import LimbModel, VirtualPatient, load_profile

M1, I1, L1 = 2.0, 0.015, 0.33      # upper arm: kg, kg*m^2 (about its COM), m
M2, I2, L2 = 1.5, 0.018, 0.35      # forearm
C1, C2 = L1 / 2.0, L2 / 2.0        # COM mid-segment
HOME = np.array([0.0, 0.35])       # m, x right, y forward, origin at the shoulder
DT = 0.002                         # s
REACH_T = 1.0                      # s, minimum-jerk duration
DIRECTIONS = [i * math.pi / 4.0 for i in range(8)]


def mass_matrix(q: np.ndarray) -> np.ndarray:
    c2 = math.cos(q[1])
    m12 = I2 + M2 * (C2 * C2 + L1 * C2 * c2)
    m11 = I1 + I2 + M1 * C1 * C1 + M2 * (L1 * L1 + C2 * C2 + 2.0 * L1 * C2 * c2)
    return np.array([[m11, m12], [m12, I2 + M2 * C2 * C2]])


def coriolis(q: np.ndarray, qd: np.ndarray, v: np.ndarray) -> np.ndarray:
    """C(q, q') v with the Christoffel-symbol C of the two-link arm."""
    h = -M2 * L1 * C2 * math.sin(q[1])
    c = np.array([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0.0]])
    return c @ v


def hand(q: np.ndarray) -> np.ndarray:
    return np.array([L1 * math.cos(q[0]) + L2 * math.cos(q[0] + q[1]),
                     L1 * math.sin(q[0]) + L2 * math.sin(q[0] + q[1])])


def inverse_kinematics(x: np.ndarray) -> np.ndarray:
    d = (x @ x - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    q2 = math.atan2(math.sqrt(1.0 - d * d), d)
    q1 = math.atan2(x[1], x[0]) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    return np.array([q1, q2])


def joint_plan(target: np.ndarray, seconds: float) -> tuple[np.ndarray, ...]:
    """Min-jerk hand path home -> target, mapped to joint space (positions, vel, acc)."""
    t = np.arange(int(round(seconds / DT))) * DT
    s = np.clip(t / REACH_T, 0.0, 1.0)
    blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    path = HOME + blend[:, None] * (target - HOME)
    q = np.array([inverse_kinematics(p) for p in path])
    qd = np.gradient(q, DT, axis=0)
    qdd = np.gradient(qd, DT, axis=0)
    return q, qd, qdd, path


def reach(profile_name: str, direction: float, seed: int = 0,
          weight: float | None = None) -> tuple[float, float]:
    """(largest distance from the straight home-target line, largest tracking error), m."""
    target = HOME + 0.15 * np.array([math.cos(direction), math.sin(direction)])
    q_d, qd_d, qdd_d, path = joint_plan(target, 1.5 * REACH_T)
    limb = LimbModel(inertia=(0.1, 0.05), mass_matrix_fn=mass_matrix, coriolis_fn=coriolis)
    overrides = {} if weight is None else {'impairment_min_weight': weight}
    patient = VirtualPatient(load_profile(profile_name, overrides), 2, DT, seed,
                             ['revolute', 'revolute'], [1.0, 1.0], limb, task_map=hand)
    q, qd, zero = q_d[0].copy(), np.zeros(2), np.zeros(2)
    line = (target - HOME) / np.linalg.norm(target - HOME)
    worst, lag = 0.0, 0.0
    for k in range(len(q_d)):
        tau = patient.step(k * DT, q, qd, q_d[k], qd_d[k], qdd_d[k], zero)
        qdd = np.linalg.solve(mass_matrix(q), tau - coriolis(q, qd, qd))
        qd = qd + DT * qdd
        q = q + DT * qd
        x = hand(q)
        rel = x - HOME
        worst = max(worst, abs(rel[0] * line[1] - rel[1] * line[0]))
        lag = max(lag, float(np.linalg.norm(x - path[min(k + 1, len(path) - 1)])))
    return worst, lag


def test_unimpaired_model_reaches_straight() -> None:
    for a in DIRECTIONS:
        deviation, error = reach('arm_healthy', a)
        assert deviation < 0.001 and error < 0.002    # m: eq. 5.3, complete internal model


def test_impairment_region_bends_the_reaches_that_start_in_it() -> None:
    prof = load_profile('arm_impaired')
    centre, radius = np.array(prof.impairment_centre), prof.impairment_radius
    impaired = {round(math.degrees(a)): reach('arm_impaired', a) for a in DIRECTIONS}
    healthy = {round(math.degrees(a)): reach('arm_healthy', a) for a in DIRECTIONS}
    # Home lies near the region's centre (weight ~0.15): every reach starts weak, lags by
    # over a centimetre and bends (seed 003 Fig. 5.2, right), where the unimpaired model
    # stays within 0.1 mm.
    for d, (_, lag) in impaired.items():
        assert lag > 0.01 and lag > 50.0 * healthy[d][1], d
    # The worst reach ends inside the region too (its target's weight is well below 1).
    worst = max(impaired, key=lambda d: impaired[d][1])
    target = HOME + 0.15 * np.array([math.cos(math.radians(worst)),
                                     math.sin(math.radians(worst))])
    assert np.linalg.norm(target - centre) < 0.75 * radius


def test_without_the_weight_the_impaired_arm_reaches_like_the_healthy_one() -> None:
    """The region is what impairs: at weight 1 only the motor noise (0.001 N*m^2 against
    the 15 N*m/rad feedback) moves the hand off the line."""
    for a in DIRECTIONS:
        deviation, lag = reach('arm_impaired', a, weight=1.0)
        assert deviation < 0.003 and lag < 0.003
