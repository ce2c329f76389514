"""Trajectory generators: continuity, boundary conditions, constant speed, analytic derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.trajectories import (
    Hold,
    LeadIn,
    MinimumJerk,
    PointToPoint,
    Sinusoid,
    Trajectory,
    Waypoints,
    center_out,
    random_targets,
)
from rehab_control.errors import TrajectoryError


def _check_derivatives(traj: Trajectory, times: np.ndarray, h: float = 1e-6,
                       tol: float = 1e-5) -> None:
    """Velocity and acceleration match central differences of position and velocity."""
    for t in times:
        p_plus, v_plus, _ = traj.sample(t + h)
        p_minus, v_minus, _ = traj.sample(t - h)
        _, v, a = traj.sample(t)
        scale_v = tol * (1 + np.abs(v).max())
        scale_a = tol * (1 + np.abs(a).max())
        np.testing.assert_allclose(v, (p_plus - p_minus) / (2 * h), atol=scale_v)
        np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * h), atol=scale_a)


def test_sinusoid_ends_at_theta_ach_continuously() -> None:
    """Seed 000 eq. 5 with erratum E1: starts at 0, ends at theta_ach without a jump."""
    for t_c in (5.0, 10.0, 20.0, 14.0):
        traj = Sinusoid(2.0 * math.pi / 3.0, t_c)
        p0, v0, _ = traj.sample(0.0)
        assert p0[0] == pytest.approx(0.0, abs=1e-12) and v0[0] == pytest.approx(0.0, abs=1e-12)
        before, v_before, _ = traj.sample(t_c - 1e-9)
        after, v_after, _ = traj.sample(t_c + 1e-9)
        assert before[0] == pytest.approx(2.0 * math.pi / 3.0, abs=1e-8)
        assert after[0] == pytest.approx(before[0], abs=1e-8)
        assert v_before[0] == pytest.approx(0.0, abs=1e-8) and v_after[0] == 0.0
        mid = traj.sample(0.5 * t_c)[0][0]
        assert mid == pytest.approx(math.pi / 3.0)  # half way at half time
        samples = np.array([traj.sample(t)[0][0] for t in np.linspace(0, 2 * t_c, 401)])
        assert samples.max() <= 2.0 * math.pi / 3.0 + 1e-12  # never 2 theta_ach (E1)
        _check_derivatives(traj, np.linspace(0.1, t_c - 0.1, 7))


def test_min_jerk_boundary_conditions_and_derivatives() -> None:
    traj = MinimumJerk([0.0, 1.0], [math.pi / 2.0, -0.5], 10.0, t0=1.0)
    for t, expect in ((1.0, [0.0, 1.0]), (11.0, [math.pi / 2.0, -0.5])):
        p, v, a = traj.sample(t)
        np.testing.assert_allclose(p, expect, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)
    p_mid, v_mid, a_mid = traj.sample(6.0)
    np.testing.assert_allclose(p_mid, [math.pi / 4.0, 0.25])
    np.testing.assert_allclose(v_mid, np.array([math.pi / 2.0, -1.5]) * 1.875 / 10.0)
    np.testing.assert_allclose(a_mid, 0.0, atol=1e-12)
    _check_derivatives(traj, np.linspace(1.1, 10.9, 9))


def test_point_to_point_random_targets_and_center_out() -> None:
    rng = np.random.default_rng(42)
    traj = random_targets(rng, 0.0, 0.114, 1.5, 30)
    assert traj.duration == pytest.approx(30 / 1.5)
    for i, start in enumerate(traj.starts):
        p, v, _ = traj.sample(start + 1.0 / 1.5)
        np.testing.assert_allclose(p, traj.points[i + 1], atol=1e-12)
        assert np.all((traj.points >= 0.0) & (traj.points <= 0.114))
    again = random_targets(np.random.default_rng(42), 0.0, 0.114, 1.5, 30)
    np.testing.assert_array_equal(again.points, traj.points)  # seeded -> reproducible
    _check_derivatives(traj, np.linspace(0.05, 19.9, 23))
    reach = center_out([0.0, 0.35], 0.15, 8, 1.0, rng=np.random.default_rng(1))
    assert reach.duration == pytest.approx(16.0)
    targets = reach.points[1::2]
    np.testing.assert_allclose(np.linalg.norm(targets - [0.0, 0.35], axis=1), 0.15)
    assert len({tuple(np.round(p, 9)) for p in targets}) == 8
    np.testing.assert_allclose(reach.points[2::2], [[0.0, 0.35]] * 8)  # returns home
    np.testing.assert_allclose(reach.sample(16.0)[0], [0.0, 0.35])


def test_waypoints_constant_speed_pauses_and_modes() -> None:
    pts = [[0.0, 0.0], [0.6, 0.0], [0.6, 0.4]]
    speed = 0.2
    bf = Waypoints(pts, speed, 'back_and_forth', end_pause=1.0, cycles=2)
    assert bf.period == pytest.approx(2 * (1.0 / speed) + 2 * 1.0)
    moving = []
    for t in np.linspace(0.01, bf.duration - 0.01, 997):
        _, v, _ = bf.sample(t)
        sp = float(np.linalg.norm(v))
        if sp > 0.0:
            moving.append(sp)
    np.testing.assert_allclose(moving, speed, rtol=1e-12)
    # pause of 1 s at the far end: at rest at the last point
    p, v, _ = bf.sample(5.5)
    np.testing.assert_allclose(p, [0.6, 0.4])
    assert np.all(v == 0.0)
    np.testing.assert_allclose(bf.sample(bf.duration + 1.0)[0], [0.0, 0.0])
    cyc = Waypoints(pts, speed, 'cycle', end_pause=0.0, cycles=1)
    assert cyc.period == pytest.approx((0.6 + 0.4 + math.hypot(0.6, 0.4)) / speed)
    assert cyc.segment_index(cyc.period * 0.5) == 0
    with pytest.raises(TrajectoryError):
        Waypoints([[0.0, 0.0]], speed)


def test_smoothed_waypoints_are_continuous_with_bounded_acceleration() -> None:
    pts = [[0.0], [0.5], [0.2]]
    w = Waypoints(pts, 0.25, 'cycle', end_pause=1.0, cycles=2, smoothing=0.4)
    times = np.linspace(0.0, w.duration, 4001)
    pos = np.array([w.sample(t)[0][0] for t in times])
    vel = np.array([w.sample(t)[1][0] for t in times])
    assert np.max(np.abs(np.diff(pos))) < 0.25 * (times[1] - times[0]) * 1.01
    assert np.max(np.abs(np.diff(vel))) < 2 * 0.25 / 0.4 * (times[1] - times[0]) * 1.5
    assert np.max(np.abs([w.sample(t)[2][0] for t in times])) <= 2 * 0.25 / 0.4 + 1e-12
    _check_derivatives(w, np.array([0.7, 2.3, 3.1, 5.7]), h=1e-7, tol=1e-4)
    assert w.sample(0.0)[0][0] == pytest.approx(0.0)


def test_hold() -> None:
    h = Hold([0.703, 0.097, 0.0])
    assert h.duration == math.inf and isinstance(h, Trajectory)
    np.testing.assert_allclose(h.sample(123.0)[0], [0.703, 0.097, 0.0])
    assert isinstance(PointToPoint([[0.0], [1.0]], 1.0), Trajectory)


def test_lead_in_approaches_the_path_start_smoothly_then_runs_the_path() -> None:
    """A taught path started away from its first point: no jump, min-jerk approach, then
    the path shifted by the lead-in time, the approach being segment 0."""
    path = Waypoints([[0.1, 0.3, 0.0], [0.6, 0.3, 0.0]], 0.1342, end_pause=1.0, cycles=2.0)
    rest = np.array([0.0, 1.607, 0.785])
    gen = LeadIn(rest, path, 2.0)
    assert np.allclose(gen.sample(0.0)[0], rest)
    assert np.allclose(gen.sample(0.0)[1], 0.0)
    assert np.allclose(gen.sample(1.0)[0], 0.5 * (rest + path.sample(0.0)[0]))   # symmetric
    # min-jerk peak speed 1.875 x distance / T at the middle
    assert np.allclose(gen.sample(1.0)[1], 1.875 * (path.sample(0.0)[0] - rest) / 2.0)
    for t in (2.0, 3.7, 12.0):
        for a, b in zip(gen.sample(t), path.sample(t - 2.0), strict=True):
            assert np.allclose(a, b)
    assert gen.duration == pytest.approx(2.0 + 2.0 * path.period)
    times = (0.0, 1.99, 2.0, 2.0 + path.period + 0.1)
    assert [gen.segment_index(t) for t in times] == [0, 0, 1, 2]
    with pytest.raises(TrajectoryError, match='lead-in time'):
        LeadIn(rest, path, 0.0)
    with pytest.raises(TrajectoryError, match='coordinates'):
        LeadIn([0.0, 0.0], path, 1.0)
