"""SessionMonitor: the supervisor's session logic without ROS (rehab_control.core.monitor)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.monitor import (
    DRIVER_RELEASE_S,
    STATUS_ESTOP,
    STATUS_FAULT,
    SessionInfo,
    SessionMonitor,
)
from rehab_control.core.samples import SPACE_JOINT, RobotSample, TargetSample
from rehab_control.core.supervisor import LimitSpec, Mode, State, SupervisorConfig, Transition

NAMES = ('elbow',)
# One joint: position -1..2 rad, 3 rad/s, 10 N*m (no margins, interaction 30 N*m).
LIMITS = LimitSpec.from_robot(NAMES, [-1.0], [2.0], [3.0], [10.0], 0.0, 1.0, 1.0)
CFG = SupervisorConfig(check_period=2.0, epsilon=math.radians(1.5), blend_time=0.5,
                       min_assist_time=0.5, rest_velocity=0.05)
STALE = 0.2
INFO = SessionInfo('s1', 'test', 'p01', 3)


def sample(t: float, q: float = 0.0, v: float = 0.0, status: int = 0,
           effort: float = 0.0, interaction: float = 0.0) -> RobotSample:
    ns = int(round(t * 1e9))
    return RobotSample(t, divmod(ns, 1_000_000_000), int(round(t * 1000)), NAMES,
                       np.array([q]), np.array([v]), np.array([effort]),
                       np.array([interaction]), (), np.zeros(0), np.zeros(0), status)


def target(t: float, q: float, active: bool = True, progress: float = 0.5) -> TargetSample:
    ns = int(round(t * 1e9))
    return TargetSample(t, divmod(ns, 1_000_000_000), SPACE_JOINT, NAMES, np.array([q]),
                        np.zeros(1), np.zeros(1), active, progress, 0, 'sinusoid')


class Run:
    """A monitor and the transitions it reported, fed one tick per millisecond."""

    def __init__(self, mode: Mode = Mode.ACTIVE_ASSIST) -> None:
        self.log: list[Transition] = []
        self.m = SessionMonitor(CFG, mode, LIMITS, STALE, True, self.log.append)

    def tick(self, t: float, q: float = 0.0, tq: float | None = None, *, v: float = 0.0,
             status: int = 0, effort: float = 0.0, active: bool = True,
             progress: float = 0.5) -> None:
        s = sample(t, q, v, status)
        tg = None if tq is None else target(t, tq, active, progress)
        self.m.observe(s, tg, s.tick, np.array([effort]), t)

    def to_ready(self) -> None:
        self.tick(0.0)
        assert self.m.tick(0.0) is None
        assert self.m.tick(0.0) is None
        assert self.m.sup.state is State.READY

    def to_running(self) -> None:
        self.to_ready()
        ok, why = self.m.start(INFO, int(Mode.ACTIVE_ASSIST), 0.0)
        assert ok, why

    @property
    def accepted(self) -> list[tuple[State, State]]:
        return [(tr.source, tr.target) for tr in self.log if tr.accepted]


def test_ready_needs_fresh_data_rest_and_a_controller() -> None:
    r = Run()
    assert r.m.tick(0.0) is None and r.m.sup.state is State.IDLE   # no data yet
    r.m.state(sample(0.0, v=0.2), 0.0)
    assert r.m.tick(0.0) is None and r.m.sup.state is State.INITIALIZING
    why = r.m.tick(0.0)
    assert why == ['robot moving (|v| > 0.05 rad/s)',
                   'no controller answering (effort_command)']
    r.m.command(0, np.zeros(1), 0.0)
    r.m.state(sample(0.001), 0.001)
    assert r.m.tick(0.001) is None   # READY entered: nothing to wait for
    assert r.m.sup.state is State.READY
    assert r.accepted == [(State.IDLE, State.INITIALIZING), (State.INITIALIZING, State.READY)]


def test_link_problem_blocks_ready_and_start() -> None:
    r = Run()
    r.tick(0.0)
    r.m.tick(0.0)
    assert r.m.tick(0.0, 'effort_command publisher not discovered yet') == [
        'effort_command publisher not discovered yet']
    assert r.m.sup.state is State.INITIALIZING
    ok, why = r.m.start(INFO, 1, 0.0, 'effort_command publisher not discovered yet')
    assert not ok
    assert why == ('start refused in INITIALIZING: the session can start only from READY '
                   '(not ready yet: effort_command publisher not discovered yet)')


def test_start_rules() -> None:
    r = Run()
    r.to_ready()
    assert r.m.start(INFO, 7, 0.0) == (False, 'unknown mode 7; valid: 0, 1, 2')
    ok, why = r.m.start(SessionInfo('s1', 'test', 'Jane.Doe', 0), 1, 0.0)
    assert not ok and why.startswith('start refused: ')
    # READY but the data went stale (0.3 s > 0.2 s): refused with the reason.
    assert r.m.start(INFO, 1, 0.3) == (False, 'start refused: no fresh robot_state')
    ok, _ = r.m.start(INFO, int(Mode.RESISTIVE), 0.0)
    assert ok and r.m.sup.state is State.RUNNING and r.m.sup.mode is Mode.RESISTIVE
    assert r.m.session == INFO


def test_an_empty_subject_id_is_a_session_with_no_subject() -> None:
    """A dry run, a bench, the console's bare start: no subject recorded, no pseudonym to
    check; any other id must be a pseudonym."""
    r = Run()
    r.to_ready()
    ok, why = r.m.start(SessionInfo('s1', 'test', '', 0), 1, 0.0)
    assert ok, why
    assert r.m.session.subject_id == ''


def test_deviation_check_every_period_and_recovery() -> None:
    """Seed 002: the deviation is judged every check_period (2 s) of robot time; >= epsilon
    enters ASSISTING, below it after min_assist_time returns to RUNNING."""
    r = Run()
    r.to_running()
    eps = CFG.epsilon
    r.tick(1.999, 0.0, 2.0 * eps)     # before the first check: nothing
    assert r.m.sup.state is State.RUNNING
    r.tick(2.0, 0.0, 2.0 * eps)       # the check at start + 2 s
    assert r.m.sup.state is State.ASSISTING and r.m.sup.assistance_count == 1
    assert r.m.sup.deviation == pytest.approx(2.0 * eps)
    r.tick(2.4, 0.0, 0.5 * eps)       # below epsilon but only 0.4 s < 0.5 s of assistance
    assert r.m.sup.state is State.ASSISTING
    r.tick(2.5, 0.0, 0.5 * eps)
    assert r.m.sup.state is State.RUNNING
    assert r.m.sup.assistance_time == pytest.approx(0.5)
    r.tick(4.4, 0.0, 2.0 * eps)       # next check one period after the return (4.5 s)
    assert r.m.sup.state is State.RUNNING
    r.tick(4.5, 0.0, 0.99 * eps)      # just below epsilon at the check: no assistance
    assert r.m.sup.state is State.RUNNING and r.m.sup.assistance_count == 1


def test_end_of_the_exercise_is_done() -> None:
    r = Run()
    r.to_running()
    r.tick(0.1, 0.0, 0.0, active=False, progress=1.0)   # no active target seen yet
    assert r.m.sup.state is State.RUNNING
    r.tick(0.2, 0.0, 0.0)
    r.tick(0.3, 0.0, 0.0, active=False, progress=1.0)
    assert r.m.sup.state is State.DONE
    assert r.m.sup.reason == 'sinusoid trajectory finished'


@pytest.mark.parametrize(('kw', 'reason'), [
    ({'q': 2.1}, 'limit violation: elbow position 2.1 outside [-1, 2]'),
    ({'v': -3.5}, 'limit violation: elbow velocity -3.5 beyond +-3'),
    ({'effort': 12.0}, 'commanded elbow effort 12 beyond +-10'),
    ({'effort': math.nan}, 'malformed effort_command (tick 500): 1 values or NaN'),
    ({'status': STATUS_ESTOP}, 'driver reports STATUS_ESTOP'),
])
def test_safety_checks_latch_estop(kw: dict[str, float], reason: str) -> None:
    r = Run()
    r.to_running()
    r.tick(0.5, **kw)   # type: ignore[arg-type]
    assert r.m.sup.state is State.ESTOP
    assert r.m.sup.reason == reason


def test_interaction_limit_and_driver_fault() -> None:
    r = Run()
    r.to_running()
    r.m.state(sample(0.1, interaction=31.0), 0.1)
    assert r.m.sup.state is State.ESTOP
    assert r.m.sup.reason == 'limit violation: elbow interaction 31 beyond +-30'
    assert r.m.state(sample(0.2, status=STATUS_FAULT), 0.2) is False
    assert r.m.sup.state is State.FAULT


def test_stale_data_estops_only_during_a_session() -> None:
    r = Run()
    r.to_ready()
    r.m.tick(1.0)
    assert r.m.sup.state is State.READY   # stale, but no session
    r.m.start(INFO, 1, 0.0)
    r.m.tick(0.2)
    assert r.m.sup.state is State.RUNNING   # 0.2 s is the bound itself
    r.m.tick(0.2001)
    assert r.m.sup.state is State.ESTOP
    assert r.m.sup.reason.startswith('stale data: robot_state stale for 0.200 s (> 0.200 s)')


def test_reset_rules_and_the_estop_echo() -> None:
    r = Run()
    r.to_running()
    r.m.controller_fault('boom')
    assert r.m.sup.state is State.ESTOP and r.m.sup.reason == 'controller fault: boom'
    r.tick(0.1, v=0.2)
    ok, why = r.m.reset(0.1)
    assert not ok and why.startswith('reset refused: robot not at rest (max |v| = 0.2')
    assert r.m.reset(0.5) == (False, 'reset refused: no fresh robot_state')
    assert r.m.reset(0.1, 'no robot_state publisher') == (
        False, 'reset refused: no fresh robot_state')
    r.tick(0.2)
    assert r.m.reset(0.2) == (True, 'reset requested (service)')
    assert r.m.sup.state is State.IDLE
    # The driver still reports our e-stop until it has released its own latch (our
    # driver/reset request): ignored for DRIVER_RELEASE_S (> one staleness bound), and
    # READY is not entered meanwhile: a start now would meet a latched driver ...
    r.tick(0.3, status=STATUS_ESTOP)
    r.tick(0.41, status=STATUS_ESTOP)
    assert r.m.sup.state in (State.IDLE, State.INITIALIZING)
    assert 'driver still holds its e-stop' in r.m.control_problem(0.41)
    # ... after it, the driver's e-stop latches ours again (it refused the release).
    r.tick(0.2 + DRIVER_RELEASE_S + 0.01, status=STATUS_ESTOP)
    assert r.m.sup.state is State.ESTOP


def test_status_bits_equal_the_message_constants() -> None:
    msg = pytest.importorskip('rehab_interfaces.msg')
    assert STATUS_ESTOP == msg.RobotState.STATUS_ESTOP
    assert STATUS_FAULT == msg.RobotState.STATUS_FAULT


def test_stale_timeout_must_be_positive() -> None:
    with pytest.raises(ValueError, match='stale_timeout'):
        SessionMonitor(CFG, Mode.PASSIVE, LIMITS, 0.0)
