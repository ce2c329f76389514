"""The controller runtime (rehab_control.core.runtime, ROS-free): pairing a state with its
target under the supervisor's modes, the control period, faults."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_control.core.modes import ModeConfig, ModePolicy
from rehab_control.core.registry import make_controller
from rehab_control.core.runtime import BlockedNote, ControllerRuntime
from rehab_control.core.samples import (
    SPACE_JOINT,
    SPACE_TASK,
    RobotSample,
    TargetSample,
    key_of_ns,
)
from rehab_control.core.supervisor import Mode, State

RATE = 1000.0
NAMES = ('j0',)


def _runtime(gains: dict | None = None) -> ControllerRuntime:
    ctrl = make_controller('pid', 1, gains or {'kp': [10.0], 'ki': [0.0], 'kd': [0.0]})
    policy = ModePolicy(ModeConfig(blend_time=0.0), [5.0])
    rt = ControllerRuntime(ctrl, 'pid', policy, 'elbow', [5.0], RATE, lambda: 0.0)
    rt.set_supervisor(State.RUNNING, Mode.ACTIVE_ASSIST)
    return rt


def _state(t: float, q: float = 0.0) -> RobotSample:
    z = np.zeros(1)
    return RobotSample(t, key_of_ns(int(round(t * 1e9))), int(round(t * RATE)), NAMES,
                       np.array([q]), z, z, z, (), np.zeros(0), np.zeros(0), 0)


def _target(t: float, q: float) -> TargetSample:
    z = np.zeros(1)
    return TargetSample(t, key_of_ns(int(round(t * 1e9))), SPACE_JOINT, NAMES,
                        np.array([q]), z, z, True, 0.5, 0, 'hold')


def test_the_controller_tracks_its_target_within_the_effort_limit() -> None:
    rt = _runtime()
    res = rt.step(_state(0.0, 0.0), _target(0.0, 0.1))
    assert res.effort[0] == pytest.approx(1.0)          # kp * error
    res = rt.step(_state(0.001, 0.0), _target(0.001, 2.0))
    assert res.effort[0] == pytest.approx(5.0)          # saturated at the robot's limit
    assert rt.step(_state(0.002), None).effort[0] == pytest.approx(0.0)  # hold in place


def test_the_control_period_is_the_stamp_difference_clamped() -> None:
    rt = _runtime()
    assert rt.dt(0.0) == pytest.approx(1e-3)             # first tick: nominal
    rt.last_t = 1.0
    assert rt.dt(1.002) == pytest.approx(0.002)
    assert rt.dt(1.5) == pytest.approx(1e-3)             # a pause, not one long period
    assert rt.dt(0.9) == pytest.approx(1e-3)


def test_a_target_of_other_joints_is_ignored_with_the_reason() -> None:
    rt = _runtime()
    bad = TargetSample(0.0, (0, 0), SPACE_JOINT, ('other',), np.array([1.0]), np.zeros(1),
                       np.zeros(1), True, 0.0, 0, 'hold')
    res = rt.step(_state(0.0), bad)
    assert 'do not match' in res.target_ignored and res.effort[0] == pytest.approx(0.0)


def test_robot_time_going_back_is_a_fault_with_zero_effort_until_the_reset() -> None:
    rt = _runtime()
    rt.step(_state(60.0), _target(60.0, 0.1))
    res = rt.step(_state(0.0), _target(0.0, 0.1))
    assert res.state is State.FAULT and res.effort[0] == 0.0
    assert 'robot time went back' in res.new_fault
    res = rt.step(_state(0.001), _target(0.001, 0.1))
    assert res.state is State.FAULT and res.effort[0] == 0.0 and not res.new_fault
    assert rt.set_supervisor(State.IDLE, Mode.ACTIVE_ASSIST)   # the reset clears it
    rt.set_supervisor(State.RUNNING, Mode.ACTIVE_ASSIST)
    assert rt.step(_state(0.002), _target(0.002, 0.1)).effort[0] == pytest.approx(1.0)


def test_a_blocked_note_fixes_the_gains_only_around_its_time() -> None:
    rt = _runtime()
    rt.notes = [BlockedNote(time=1.0, hold=0.5, blocked=True)]
    assert not rt.blocked_active(0.4) and rt.blocked_active(0.6)
    assert rt.blocked_active(1.9) and not rt.blocked_active(2.1)   # 0.5 s lead and lag


def test_a_task_space_target_on_a_joint_robot_is_ignored_not_raised() -> None:
    """Found by the fuzz suite (tests/faults): the elbow has no task coordinates."""
    rt = _runtime()
    bad = TargetSample(0.0, (0, 0), SPACE_TASK, (), np.zeros(0), np.zeros(0), np.zeros(0),
                       True, 0.0, 0, 'hold')
    res = rt.step(_state(0.0, 0.1), bad)
    assert 'no task coordinates' in res.target_ignored
    assert res.state is State.RUNNING and np.isfinite(res.effort).all()


def test_a_non_finite_state_is_a_fault_with_zero_effort() -> None:
    rt = _runtime()
    res = rt.step(_state(0.0, float('nan')), _target(0.0, 0.1))
    assert res.state is State.FAULT and 'non-finite robot state' in res.new_fault
    assert np.array_equal(res.effort, np.zeros(1))
