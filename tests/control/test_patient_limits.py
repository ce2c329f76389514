"""The patient's limits on targets, paths and taught points (issue 15, 'Patient limits')."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rehab_control.core.patient_limits import SLACK, PatientLimits
from rehab_control.core.player import (
    Phase,
    TrajectoryConfig,
    TrajectoryPlayer,
    load_taught,
    patient_limits,
)
from rehab_control.errors import TrajectoryError
from rehab_sim.core.robots import get_robot

ELBOW = get_robot('elbow')            # range [0, 2.09] rad, 4 rad/s
LOWER = get_robot('lowerlimb')        # hip, knee, ankle


def _player(**params: object) -> TrajectoryPlayer:
    cfg = TrajectoryConfig(**params)  # type: ignore[arg-type]
    return TrajectoryPlayer(cfg, 1, limits=patient_limits(cfg, ELBOW))


def _start(p: TrajectoryPlayer, q0: float = 0.0) -> str:
    p.start()
    out = p.step(0.0, np.array([q0]))
    return out.event if out.failed else ''


def test_empty_limits_are_the_robots_own() -> None:
    lim = patient_limits(TrajectoryConfig(), LOWER)
    assert lim is not None
    np.testing.assert_array_equal(lim.lower, LOWER.lower)
    np.testing.assert_array_equal(lim.upper, LOWER.upper)
    np.testing.assert_array_equal(lim.speed, LOWER.velocity_limit)


@pytest.mark.parametrize('params, words', [
    ({'rom_upper': (2.5,)}, ["elbow: range of motion [0, 2.5] reaches beyond the robot's"]),
    ({'rom_lower': (-0.1,)}, ['reaches beyond']),
    ({'rom_lower': (1.0,), 'rom_upper': (0.5,)}, ['rom_lower 1 must be below rom_upper 0.5']),
    ({'max_speed': (5.0,)}, ['max_speed 5 must be in (0, 4]']),
    ({'max_speed': (0.0,)}, ['max_speed 0 must be in']),
    ({'rom_upper': (1.0, 2.0)}, ['rom_upper: expected 1 or 1 values']),
    ({'rom_upper': (float('nan'),)}, ['rom_upper: every value must be finite']),
])
def test_a_limit_beyond_the_robot_or_malformed_is_refused_with_the_joint(
        params: dict[str, object], words: list[str]) -> None:
    with pytest.raises(TrajectoryError) as err:
        patient_limits(TrajectoryConfig(**params), ELBOW)  # type: ignore[arg-type]
    for w in words:
        assert w in str(err.value)


def test_task_space_takes_no_joint_limits() -> None:
    with pytest.raises(ValueError, match='space joint'):
        TrajectoryConfig(space='task', rom_upper=(0.1,))
    assert patient_limits(TrajectoryConfig(space='task'), get_robot('planar_arm')) is None


def test_a_target_of_100_rad_is_refused_even_with_no_limits_set() -> None:
    p = _player(kind='min_jerk', end=(100.0,), duration=100.0)
    why = _start(p)
    assert 'outside the range of motion [0, 2.09]' in why and "patient's limits" in why
    assert p.phase is Phase.IDLE
    # while refused, the target holds the limb where it is
    out = p.step(0.01, np.array([0.3]))
    assert not out.active and out.position.tolist() == [0.3]


def test_a_sinusoid_beyond_the_patients_range_is_refused_inside_it_runs() -> None:
    # seed 000's sinusoid over theta_ach = 2.09 rad, for a patient who reaches 1.5 rad
    p = _player(kind='sinusoid', amplitude=(2.09,), completion_time=20.0, rom_upper=(1.5,))
    why = _start(p)
    assert 'elbow' in why and 'outside the range of motion [0, 1.5]' in why
    ok = _player(kind='sinusoid', amplitude=(1.4,), completion_time=20.0, rom_upper=(1.5,))
    assert _start(ok) == '' and ok.phase is Phase.RUNNING
    qs = [ok.step(t, np.array([0.0])).position[0] for t in np.arange(0.0, 20.0, 0.01)]
    assert max(qs) == pytest.approx(1.4, abs=1e-6) and ok.clamped == 0


def test_a_path_too_fast_for_the_patient_is_refused() -> None:
    # minimum jerk over 1 rad in 1 s peaks at 15/8 rad/s
    p = _player(kind='min_jerk', end=(1.0,), duration=1.0, max_speed=(1.5,))
    why = _start(p)
    assert 'elbow speed 1.5' in why and 'beyond the limit 1.5' in why   # the first sample over
    assert _start(_player(kind='min_jerk', end=(1.0,), duration=1.0, max_speed=(2.0,))) == ''


def test_a_small_overshoot_is_clamped_on_every_tick_not_refused() -> None:
    # the full-range sinusoid started 10 mrad above the end stop: 10 mrad past 2.09 rad
    p = _player(kind='sinusoid', amplitude=(2.09,), completion_time=4.0)
    assert _start(p, 0.01) == ''
    outs = [p.step(t, np.array([0.01])) for t in np.arange(0.0, 4.0, 0.001)]
    q = np.array([o.position[0] for o in outs])
    assert q.max() <= 2.09 + 1e-12 and q.max() == pytest.approx(2.09)
    assert p.clamped > 0
    assert any('clamped' in o.event for o in outs)
    # beyond the slack it is refused: 2 % of the 2.09 rad range is 41.8 mrad
    assert 'outside the range' in _start(_player(kind='sinusoid', amplitude=(2.09,),
                                                 completion_time=4.0), 0.05)
    assert SLACK * 2.09 < 0.05


def test_clamp_keeps_targets_finite_and_inside() -> None:
    lim = PatientLimits.build(('a', 'b'), (0.0, 0.0), (1.0, 1.0), (2.0, 2.0))
    p, v, a, changed = lim.clamp(np.array([1.5, np.nan]), np.array([1.0, np.inf]),
                                 np.array([3.0, np.nan]))
    assert changed
    assert p.tolist() == [1.0, 0.0] and v.tolist() == [0.0, 0.0] and a.tolist() == [0.0, 0.0]
    p, v, a, changed = lim.clamp(np.array([0.5, 0.5]), np.array([-5.0, 1.0]), np.zeros(2))
    assert changed and v.tolist() == [-2.0, 1.0] and p.tolist() == [0.5, 0.5]
    p, v, a, changed = lim.clamp(np.array([0.5, 0.5]), np.array([1.0, 1.0]), np.zeros(2))
    assert not changed


def test_idle_and_paused_holds_are_never_moved() -> None:
    # a limb resting outside the patient's range is not pulled into it while nothing runs
    p = _player(kind='sinusoid', amplitude=(0.5,), rom_lower=(0.5,), rom_upper=(1.5,))
    out = p.step(0.0, np.array([0.2]))
    assert not out.active and out.position.tolist() == [0.2] and p.clamped == 0


def test_taught_points_outside_the_range_are_refused(tmp_path: Path) -> None:
    lim = patient_limits(TrajectoryConfig(rom_upper=(0.7, 1.5, 0.5)), LOWER)
    f = tmp_path / 'path.yaml'
    f.write_text('points: [[0.1, 0.2, 0.0], [0.5, 1.8, 0.0]]\n', encoding='utf-8')
    with pytest.raises(TrajectoryError, match=r'point 1: knee 1.8 outside the range of '
                                              r'motion \[0, 1.5\]'):
        load_taught(f, 3, lim)
    assert len(load_taught(f, 3)) == 2      # the robot alone allows it (knee to 1.92)
