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
                       min_assist_time=0.5, rest_velocity=0.05,
                       degraded_timeout=0.02)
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


# -- escalation of a degraded driver (issue 15) --------------------------------------------

WATCHDOG, REJECTED, MISS = 1, 8, 32


@pytest.mark.parametrize('bits', [WATCHDOG, REJECTED, MISS, WATCHDOG | REJECTED])
def test_a_run_of_degraded_states_escalates_to_estop_at_the_limit(bits: int) -> None:
    """Each degraded state is a safe hold for a tick; a run of them longer than
    degraded_timeout (here 20 ms) is a control loop that no longer works: ESTOP on the
    state 20 ms into the run, not the one before."""
    r = Run()
    r.to_running()
    for k in range(1, 21):                  # t = 1 .. 20 ms: the run spans 19 ms
        r.tick(k * 0.001, status=bits)
    assert r.m.sup.state is State.RUNNING
    r.tick(0.021, status=bits)              # 20 ms
    assert r.m.sup.state is State.ESTOP
    reason = r.log[-1].reason
    assert reason.startswith('driver degraded on every state for 0.020 s'), reason
    assert 'degraded_timeout 0.02 s' in reason
    if bits & WATCHDOG:
        assert 'watchdog' in reason
    if bits & REJECTED:
        assert 'rejected command' in reason


def test_a_healthy_state_restarts_the_run_and_idle_never_counts() -> None:
    r = Run()
    r.tick(0.0, status=WATCHDOG)            # IDLE: a driver with no controller yet
    assert r.m.degraded_since is None
    r.to_running()
    t = 0.0
    for _ in range(5):                      # 19 degraded, 1 healthy, five times: 95 of 100
        for _ in range(19):
            t += 0.001
            r.tick(t, status=MISS)
        t += 0.001
        r.tick(t)
    assert r.m.sup.state is State.RUNNING


def test_degraded_timeout_zero_never_escalates_and_bad_values_are_refused() -> None:
    cfg = SupervisorConfig(degraded_timeout=0.0)
    log: list[Transition] = []
    m = SessionMonitor(cfg, Mode.ACTIVE_ASSIST, LIMITS, STALE, True, log.append)
    m.observe(sample(0.0), None, 0, np.zeros(1), 0.0)
    m.tick(0.0)
    m.tick(0.0)
    assert m.start(INFO, 1, 0.0)[0]
    for k in range(1, 2000):
        m.observe(sample(k * 0.001, status=WATCHDOG), None, k, np.zeros(1), k * 0.001)
    assert m.sup.state is State.RUNNING
    for bad in (-1.0, float('nan')):
        with pytest.raises(ValueError, match='degraded_timeout'):
            SupervisorConfig(degraded_timeout=bad)


# -- the patient's range of motion bounds the supervisor's position limit (issue 15) -------

class _Robot:
    joint_names = ('elbow',)
    lower = (-1.0,)
    upper = (2.0,)
    velocity_limit = (3.0,)
    effort_limit = (10.0,)


def test_position_limit_is_the_patients_range_plus_the_margin() -> None:
    cfg = SupervisorConfig(rom_lower=(0.0,), rom_upper=(1.2,))
    lim, robot = LimitSpec.for_session(_Robot, cfg, 0.05, 1.0, 1.0)
    assert lim.lower.tolist() == pytest.approx([-0.05])
    assert lim.upper.tolist() == pytest.approx([1.25])
    assert [*robot.lower, *robot.upper] == pytest.approx([-1.05, 2.05])
    # Empty: the robot's range, as before.
    lim, _ = LimitSpec.for_session(_Robot, SupervisorConfig(), 0.05, 1.0, 1.0)
    assert lim.lower.tolist() == pytest.approx([-1.05])
    assert lim.upper.tolist() == pytest.approx([2.05])
    log: list[Transition] = []
    patient, robot = LimitSpec.for_session(_Robot, cfg, 0.05, 1.0, 1.0)
    m = SessionMonitor(CFG, Mode.ACTIVE_ASSIST, patient, STALE, True, log.append, robot)
    m.observe(sample(0.0, q=0.5), None, 0, np.zeros(1), 0.0)
    m.tick(0.0)
    m.tick(0.0)
    assert m.start(INFO, 1, 0.0)[0]
    m.observe(sample(0.001, q=1.24), None, 1, np.zeros(1), 0.001)
    assert m.sup.state is State.RUNNING      # inside the margin
    m.observe(sample(0.002, q=1.26), None, 2, np.zeros(1), 0.002)
    assert m.sup.state is State.ESTOP        # the person pushed past their range
    assert 'limit violation' in log[-1].reason


def test_a_patients_range_beyond_the_robots_is_refused_naming_the_joint() -> None:
    from rehab_control.errors import TrajectoryError
    with pytest.raises(TrajectoryError, match='elbow: range of motion'):
        LimitSpec.for_session(_Robot, SupervisorConfig(rom_upper=(2.5,)), 0.05, 1.0, 1.0)


def test_outside_a_session_the_robots_limits_hold_and_ready_waits_inside_the_range() -> None:
    """Before a session the therapist positions the limb: resting past the patient's range
    is no e-stop (only the robot's limits hold), but READY waits, naming the joint, and a
    start is refused; the reset after an e-stop past the range is judged on the robot's."""
    cfg = SupervisorConfig(rom_lower=(0.5,), rom_upper=(1.2,))
    limits, robot = LimitSpec.for_session(_Robot, cfg, 0.05, 1.0, 1.0)
    log: list[Transition] = []
    m = SessionMonitor(CFG, Mode.ACTIVE_ASSIST, limits, STALE, True, log.append, robot)
    m.observe(sample(0.0, q=0.0), None, 0, np.zeros(1), 0.0)
    m.tick(0.0)
    why = m.tick(0.0)
    assert m.sup.state is State.INITIALIZING
    assert why == ['robot outside its limits (elbow position 0 outside [0.45, 1.25])']
    m.observe(sample(0.01, q=0.8), None, 10, np.zeros(1), 0.01)     # moved into the range
    assert m.tick(0.01) is None and m.sup.state is State.READY
    m.observe(sample(0.02, q=0.3), None, 20, np.zeros(1), 0.02)     # and out again
    ok, why = m.start(INFO, 1, 0.02)
    assert not ok and 'robot outside its limits (elbow position 0.3' in why
    m.observe(sample(0.03, q=0.8), None, 30, np.zeros(1), 0.03)
    assert m.start(INFO, 1, 0.03)[0]
    m.observe(sample(0.04, q=1.3), None, 40, np.zeros(1), 0.04)     # pushed past the range
    assert m.sup.state is State.ESTOP
    m.observe(sample(0.05, q=1.3), None, 50, np.zeros(1), 0.05)     # at rest there
    ok, why = m.reset(0.05)
    assert ok, why


def test_a_failed_recording_ends_the_session_and_blocks_the_next_start() -> None:
    r = Run()
    r.to_running()
    r.m.recorder('/recorder', '')                                   # records fine
    assert r.m.sup.state is State.RUNNING
    r.m.recorder('/recorder', 'bag_0.mcap: disk full (ENOSPC); recording stopped')
    assert r.m.sup.state is State.ESTOP
    assert r.log[-1].reason == ('recording failed (/recorder): bag_0.mcap: disk full '
                                '(ENOSPC); recording stopped')
    r.tick(0.1)
    assert r.m.reset(0.1)[0]
    r.tick(0.2)
    r.m.tick(0.2)
    assert r.m.tick(0.2) == ['recording failed (/recorder): bag_0.mcap: disk full (ENOSPC); '
                             'recording stopped']
    assert r.m.sup.state is State.INITIALIZING
    r.m.recorder('/recorder', '')                                   # a new recorder is fine
    assert r.m.tick(0.2) is None and r.m.sup.state is State.READY


def test_a_trajectory_that_goes_quiet_in_a_session_is_stale_data() -> None:
    """The target stream is watched once a target has come: a dead trajectory node would
    leave the controller holding its last target with no end and no deviation check."""
    r = Run()
    r.to_running()
    r.m.command(1, np.zeros(1), 0.1)
    r.m.state(sample(0.1), 0.1)
    r.m.tick(0.1)
    assert r.m.sup.state is State.RUNNING          # no target ever: not watched
    r.tick(0.2, tq=0.0)                            # the trajectory's first target
    r.tick(0.35)                                   # states and commands go on, no target
    r.m.tick(0.35)
    assert r.m.sup.state is State.RUNNING          # 0.15 s < 0.2 s
    r.tick(0.45)
    r.m.tick(0.45)
    assert r.m.sup.state is State.ESTOP
    assert r.log[-1].reason == 'stale data: target stale for 0.250 s (> 0.200 s)'
