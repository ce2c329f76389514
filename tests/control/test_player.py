"""The trajectory player's phase machine (ROS-free): start, pause, resume, finish, stop."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_control.core.player import Phase, TrajectoryConfig, TrajectoryPlayer
from rehab_control.core.supervisor import State

AMP, TC = 2.0, 4.0


def _player() -> TrajectoryPlayer:
    return TrajectoryPlayer(TrajectoryConfig(kind='sinusoid', amplitude=(AMP,),
                                             completion_time=TC), 1)


def _theta(t: float, start: float = 0.0) -> float:
    """Seed 000 eq. 5 with erratum E1: (theta_ach / 2) (1 + sin(pi t / T_c - pi / 2))."""
    return start + AMP / 2.0 * (1.0 + np.sin(np.pi * t / TC - np.pi / 2.0))


def test_idle_holds_the_current_position_inactive() -> None:
    p = _player()
    out = p.step(3.0, np.array([0.4]))
    assert not out.active and out.progress == 0.0 and out.session_time is None
    assert out.position.tolist() == [0.4] and out.velocity.tolist() == [0.0]


def test_start_takes_effect_at_the_next_state_from_its_position() -> None:
    p = _player()
    assert p.start() == (True, 'starts at the next robot_state')
    out = p.step(10.0, np.array([0.3]))          # starts here: session time 0
    assert p.phase is Phase.RUNNING and out.active and 'started' in out.event
    assert out.position[0] == pytest.approx(0.3)  # no jump at the start
    out = p.step(10.0 + TC / 2.0, np.array([0.9]))
    assert out.position[0] == pytest.approx(_theta(TC / 2.0, 0.3))
    assert out.progress == pytest.approx(0.5) and out.session_time == pytest.approx(TC / 2)
    assert p.start() == (False, 'already running')


def test_pause_holds_and_resume_excludes_the_paused_time() -> None:
    p = _player()
    p.start()
    p.step(0.0, np.array([0.0]))
    p.step(1.0, np.array([0.25]))
    assert p.pause() == (True, 'paused')
    held = p.step(1.5, np.array([0.5]))
    assert not held.active and held.position.tolist() == [0.25]   # the pause position
    assert held.progress == pytest.approx(1.0 / TC)
    p.step(3.0, np.array([0.5]))                                  # still paused
    assert p.resume() == (True, 'resumed')
    out = p.step(4.0, np.array([0.5]))                            # 2 s paused (1 .. 3)
    assert out.session_time == pytest.approx(2.0)
    assert out.position[0] == pytest.approx(_theta(2.0))


def test_finish_holds_the_end_with_progress_one() -> None:
    p = _player()
    p.start()
    p.step(0.0, np.array([0.0]))
    last = p.step(TC, np.array([1.9]))
    assert p.phase is Phase.FINISHED and not last.active and last.progress == 1.0
    after = p.step(TC + 5.0, np.array([1.5]))
    assert after.position[0] == pytest.approx(AMP) and after.progress == 1.0
    assert after.session_time is None


def test_the_supervisor_drives_the_phases() -> None:
    p = _player()
    p.on_supervisor(State.READY)
    p.on_supervisor(State.RUNNING)
    p.step(0.0, np.array([0.0]))
    assert p.phase is Phase.RUNNING
    p.on_supervisor(State.ASSISTING)          # assistance keeps the exercise going
    p.on_supervisor(State.RUNNING)
    assert p.phase is Phase.RUNNING
    p.on_supervisor(State.PAUSED)
    assert p.phase is Phase.PAUSED
    p.on_supervisor(State.RUNNING)            # resumes, does not restart
    assert p.phase is Phase.RUNNING and p.t0 == 0.0
    p.on_supervisor(State.ESTOP)
    assert p.phase is Phase.IDLE and p.gen is None


def test_a_start_that_cannot_build_reports_the_reason() -> None:
    p = TrajectoryPlayer(TrajectoryConfig(kind='waypoints'), 2)   # no points, none taught
    p.start()
    out = p.step(0.0, np.zeros(2))
    assert out.failed and 'cannot start the waypoints trajectory' in out.event
    assert p.phase is Phase.IDLE and not out.active
