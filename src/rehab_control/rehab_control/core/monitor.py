"""The supervisor's per-sample and per-tick session logic, without ROS (seed 002 sec. 3.4.2).

:class:`SessionMonitor` wraps :class:`~rehab_control.core.supervisor.Supervisor` with what
the supervisor node used to do in its callbacks:

* per robot state (:meth:`SessionMonitor.state`): the driver's fault and e-stop bits (an
  e-stop echo right after our own reset is ignored for one staleness bound), the joint
  position / velocity / effort limits (positions: the patient's range of motion, widened
  by the margin) and the interaction limit -> ESTOP (fault -> FAULT); a run of states of a
  session, longer than ``degraded_timeout``, each with the driver's watchdog,
  rejected-command or lock-step-miss bit -> ESTOP (escalation);
* per matched state and target (:meth:`SessionMonitor.check`): the seed's deviation logic
  and the end of the exercise (an inactive target at progress 1 after an active one ->
  DONE);
* per command (:meth:`SessionMonitor.command`): shape, NaN and the effort limits;
* per recorder status (:meth:`SessionMonitor.recorder`): a write error (a full disk) ends
  a session with ESTOP and blocks READY;
* per wall tick (:meth:`SessionMonitor.tick`): staleness of the data during a session
  (robot_state, effort_command and, once a trajectory has sent one, target) and the
  automatic IDLE -> INITIALIZING -> READY transitions;
* the start and reset rules of the ``start_session`` and ``reset`` services.

Time comes in as arguments: session logic runs on the robot time of the newest state, the
staleness watchdog on ``now`` (a monotonic wall time in the node; the robot time in the
in-process loop, where no data can be late). Whether the control publishers are fit (DDS
liveliness, discovery) is the node's business: it passes the reason they are not as
``link_problem`` ('' = fit). Every transition, accepted or refused, goes to the
``on_transition`` callback in the order it happened, so a caller acts on it in the tick it
was decided in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rehab_control.core.samples import SPACE_TASK, RobotSample, TargetSample
from rehab_control.core.supervisor import (
    Event,
    LimitSpec,
    Mode,
    State,
    Supervisor,
    SupervisorConfig,
    Transition,
    Watchdog,
    check_interaction,
    check_limits,
    robot_at_rest,
)
from rehab_sim.core.driver_rules import Status
from rehab_sim.core.pseudonym import PseudonymError, check_pseudonym

__all__ = ['ACTIVE', 'DEGRADED', 'SAFE', 'STATUS_ESTOP', 'STATUS_FAULT', 'SessionInfo',
           'SessionMonitor']

#: States in which torque is off or held safe.
SAFE = (State.ESTOP, State.FAULT)
#: States with a session under way: staleness and lost nodes e-stop only here.
ACTIVE = (State.RUNNING, State.ASSISTING, State.PAUSED)
#: s after a reset of our e-stop during which the driver may still report STATUS_ESTOP: it
#: releases its own latch on our ``driver/reset`` request, one service round trip later.
DRIVER_RELEASE_S = 1.0

#: Driver status bits (rehab_interfaces/RobotState.STATUS_*, one home: driver_rules.Status).
STATUS_ESTOP = int(Status.ESTOP)
STATUS_FAULT = int(Status.FAULT)
#: Bits of a driver that is degraded but has not stopped on its own: no fresh command (its
#: watchdog stop), the last command refused, or (lock-step) the answer missed its tick.
DEGRADED = {int(Status.WATCHDOG): 'watchdog', int(Status.REJECTED_COMMAND): 'rejected command',
            int(Status.LOCKSTEP_MISS): 'lock-step miss'}
_DEGRADED_MASK = sum(DEGRADED)


@dataclass(frozen=True)
class SessionInfo:
    """Who and what a session is (the start_session request), echoed in every state."""

    session_id: str = ''
    protocol: str = ''
    subject_id: str = ''
    trial: int = 0


class SessionMonitor:
    """Session logic of one supervisor: samples and requests in, transitions out.

    ``stale_timeout`` (s of ``now``) bounds the age of robot_state and effort_command during
    a session and for READY; ``require_controller``: READY needs commands flowing.

    ``limits`` are the patient's (their range of motion): they hold during a session and
    READY waits for the limb to be inside them; ``robot_limits`` (default: the same) are the
    machine's, which hold at any time and bound the reset, so a limb that came to rest past
    the patient's range after an e-stop can be reset and moved back before the next start.
    """

    def __init__(self, config: SupervisorConfig, mode: Mode, limits: LimitSpec,
                 stale_timeout: float, require_controller: bool = True,
                 on_transition: Callable[[Transition], None] | None = None,
                 robot_limits: LimitSpec | None = None) -> None:
        if not stale_timeout > 0.0:
            raise ValueError(f'stale_timeout must be > 0 s, got {stale_timeout}')
        self.config = config
        self.sup = Supervisor(config, mode)
        self.limits = limits
        self.robot_limits = limits if robot_limits is None else robot_limits
        self.stale_timeout = float(stale_timeout)
        self.require_controller = bool(require_controller)
        self.on_transition = on_transition
        # target: armed by the first target (a graph with no trajectory node never arms it);
        # a trajectory that dies in a session leaves the controller holding its last
        # target with no exercise, no end and no deviation check: stale -> ESTOP.
        self.watchdog = Watchdog({'robot_state': stale_timeout,
                                  'effort_command': stale_timeout,
                                  'target': stale_timeout})
        self.session = SessionInfo()
        self.last_state: RobotSample | None = None
        self.seen_active_target = False
        self.rejected = 0
        # After a reset of our e-stop the driver keeps reporting STATUS_ESTOP until it has
        # released its own latch (our driver/reset request): that echo is no new e-stop
        # until this time (``now``), DRIVER_RELEASE_S or one staleness bound after the
        # reset; a driver still e-stopped after it latches again. READY waits for it.
        self.echo_until: float | None = None
        # Escalation: robot time at which the current run of DEGRADED states of a session
        # began (None: the last state was healthy), and the bits seen in the run.
        self.degraded_since: float | None = None
        self.degraded_bits = 0
        # recorder name -> the write error it reports (a full disk, a failed write).
        self.recorder_errors: dict[str, str] = {}

    # -- helpers --------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Robot time of the newest state (s); 0 before the first."""
        return self.last_state.t if self.last_state is not None else 0.0

    def event(self, event: Event, reason: str = '', mode: Mode | None = None) -> Transition:
        tr = self.sup.handle(event, self.t, reason, mode)
        self._emit(tr)
        return tr

    def _emit(self, tr: Transition) -> None:
        if self.on_transition is not None:
            self.on_transition(tr)

    def estop(self, reason: str) -> None:
        """Latch ESTOP unless already in ESTOP or FAULT."""
        if self.sup.state not in SAFE:
            self.event(Event.ESTOP, reason)

    def fresh(self, now: float, topic: str = 'robot_state') -> bool:
        return self.watchdog.age(topic, now) <= self.stale_timeout

    # -- data -----------------------------------------------------------------------------

    def state(self, sample: RobotSample, now: float) -> bool:
        """The per-state safety checks; False when the driver reported a fault (nothing
        else is judged on that state)."""
        self.watchdog.feed('robot_state', now)
        self.last_state = sample
        if sample.status & STATUS_FAULT and self.sup.state is not State.FAULT:
            self.event(Event.FAULT, 'driver reports STATUS_FAULT')
            return False
        if sample.status & STATUS_ESTOP:
            if self.echo_until is None or now >= self.echo_until:
                self.echo_until = None
                self.estop('driver reports STATUS_ESTOP')
        limits = self.limits if self.sup.state in ACTIVE else self.robot_limits
        problems = check_limits(limits, sample.position, sample.velocity, sample.effort)
        problems += check_interaction(limits, sample.interaction)
        if problems:
            self.estop('limit violation: ' + '; '.join(problems))
        self._escalate(sample)
        return True

    def _escalate(self, sample: RobotSample) -> None:
        """A driver degraded on every state of a session for longer than
        ``degraded_timeout`` of robot time (its watchdog stop, a refused command, a missed
        lock-step answer) -> ESTOP: each alone is a safe hold for a tick, but a run of them
        is a control loop that no longer works, whether or not commands still arrive."""
        bits = sample.status & _DEGRADED_MASK
        if self.sup.state not in ACTIVE or not bits:
            self.degraded_since = None
            self.degraded_bits = 0
            return
        if self.degraded_since is None:
            self.degraded_since = sample.t
        self.degraded_bits |= bits
        limit = float(self.config.degraded_timeout)
        run = sample.t - self.degraded_since
        if limit > 0.0 and run >= limit:
            what = ', '.join(name for bit, name in DEGRADED.items() if self.degraded_bits & bit)
            self.estop(f'driver degraded on every state for {run:.3f} s ({what}; '
                       f'degraded_timeout {limit:g} s)')

    def target(self, now: float) -> None:
        """A target arrived (from the trajectory, at ``now``): feeds its staleness bound."""
        self.watchdog.feed('target', now)

    def check(self, sample: RobotSample, target: TargetSample) -> None:
        """Deviation logic and the end of the exercise, on a matched state and target."""
        s = self.sup
        if s.state not in (State.RUNNING, State.ASSISTING):
            return
        if target.active:
            self.seen_active_target = True
            task = target.space == SPACE_TASK
            pos = sample.task_position if task else sample.position
            if pos.shape != target.position.shape:
                self.rejected += 1
                return
            tr = s.update(sample.t, target.position, pos, task)
            if tr is not None:
                self._emit(tr)
        elif self.seen_active_target and target.progress >= 1.0:
            self.event(Event.FINISH, f'{target.kind or "exercise"} trajectory finished')

    def command(self, tick: int, effort: np.ndarray, now: float) -> None:
        """The command answering ``tick``: n finite values within the effort limits."""
        self.watchdog.feed('effort_command', now)
        names = self.limits.names
        if effort.shape != (len(names),) or not np.isfinite(effort).all():
            self.rejected += 1
            self.estop(f'malformed effort_command (tick {tick}): {effort.size} values or NaN')
            return
        over = np.abs(effort) > self.limits.effort
        if np.any(over):
            j = int(np.argmax(over))
            self.estop(f'commanded {names[j]} effort {effort[j]:.4g} beyond '
                       f'+-{self.limits.effort[j]:.4g}')

    def observe(self, sample: RobotSample, target: TargetSample | None, tick: int,
                effort: np.ndarray, now: float) -> None:
        """One tick's state, its target and the command answering it."""
        if target is not None:
            self.target(now)
        if self.state(sample, now) and target is not None:
            self.check(sample, target)
        self.command(tick, effort, now)

    def recorder(self, name: str, error: str) -> None:
        """The recorder ``name`` reports ``error`` ('' = it records fine, which clears it).

        During a session a failed recording (a full disk, a write error) latches ESTOP: the
        session ends with the recorder's reason while what was written stays readable; READY
        and a start wait while any recorder reports an error."""
        if not error:
            self.recorder_errors.pop(name, None)
            return
        self.recorder_errors[name] = error
        if self.sup.state in ACTIVE:
            self.estop(f'recording failed ({name}): {error}')

    def controller_fault(self, reason: str) -> None:
        """The controller reports a fault (zero effort): latch ESTOP."""
        self.estop(f'controller fault: {reason}')

    # -- wall tick ------------------------------------------------------------------------

    def control_problem(self, now: float, link_problem: str = '') -> str:
        """Why the control loop is not fit to start a session ('' = it is).

        READY is entered only when this is '' and a start checks it again, so READY means
        that a start would be accepted now."""
        if link_problem:
            return link_problem
        for name, error in self.recorder_errors.items():
            return f'recording failed ({name}): {error}'
        if not self.fresh(now):
            return 'no fresh robot_state'
        if self.last_state is not None and self.last_state.status & STATUS_ESTOP:
            return 'the driver still holds its e-stop (driver/reset pending or refused)'
        if self.require_controller and not self.fresh(now, 'effort_command'):
            return 'no controller answering (effort_command)'
        return ''

    def tick(self, now: float, link_problem: str = '') -> list[str] | None:
        """Staleness during a session and the automatic transitions towards READY.

        Returns what READY still waits for while INITIALIZING (None otherwise)."""
        s = self.sup
        if s.state in ACTIVE:
            stale = self.watchdog.stale(now)
            if stale:
                self.estop('stale data: ' + '; '.join(stale))
        if s.state is State.IDLE and self.fresh(now):
            self.event(Event.INITIALIZE, 'robot data flowing: start position recorded')
            return None
        if s.state is not State.INITIALIZING or self.last_state is None:
            return None
        last = self.last_state
        rest = robot_at_rest(last.velocity, self.config.rest_velocity)
        outside = self.outside()
        control = self.control_problem(now, link_problem)
        if rest and not outside and not control:
            self.event(Event.INITIALIZED, 'robot at rest within its limits, controller up')
            return None
        return [w for w in (
            '' if rest else f'robot moving (|v| > {self.config.rest_velocity:g} rad/s)',
            outside, control) if w]

    def outside(self) -> str:
        """Why the newest state is outside the session's (the patient's) limits; ''."""
        last = self.last_state
        if last is None:
            return ''
        problems = check_limits(self.limits, last.position, last.velocity)
        return 'robot outside its limits (' + '; '.join(problems) + ')' if problems else ''

    # -- requests -------------------------------------------------------------------------

    def start(self, info: SessionInfo, mode: int, now: float,
              link_problem: str = '') -> tuple[bool, str]:
        """start_session: READY -> RUNNING in ``mode`` for the session ``info``."""
        try:
            therapy = Mode(mode)
        except ValueError:
            return False, f'unknown mode {mode}; valid: 0, 1, 2'
        try:
            # An empty subject id is a session with no subject recorded (a dry run, a
            # bench); anything else must be a pseudonym.
            if info.subject_id:
                check_pseudonym(info.subject_id)
        except PseudonymError as exc:
            return False, f'start refused: {exc}'
        why = self.control_problem(now, link_problem) or self.outside()
        if self.sup.state is State.READY:
            if why:
                return False, f'start refused: {why}'
            self.session = info
            self.seen_active_target = False
        tr = self.event(Event.START, f'session {info.session_id!r} trial {info.trial} '
                        f'started in mode {therapy.name}', therapy)
        message = tr.reason
        if not tr.accepted and why and self.sup.state in (State.IDLE, State.INITIALIZING):
            message += f' (not ready yet: {why})'   # what READY still waits for
        return tr.accepted, message

    def reset(self, now: float, link_problem: str = '') -> tuple[bool, str]:
        """The e-stop reset: from ESTOP / FAULT only with fresh data, the robot inside its
        limits and at rest; from DONE at any time."""
        last = self.last_state
        if self.sup.state in SAFE:
            if not self.fresh(now) or link_problem:
                return False, 'reset refused: no fresh robot_state'
            if last is not None:
                problems = check_limits(self.robot_limits, last.position, last.velocity)
                if problems:
                    return False, 'reset refused: ' + '; '.join(problems)
        speed = float(np.max(np.abs(last.velocity))) if last is not None else float('inf')
        tr = self.sup.request_reset(self.t, speed, 'reset requested (service)')
        self._emit(tr)
        if tr.accepted and tr.source in SAFE:
            self.echo_until = now + max(self.stale_timeout, DRIVER_RELEASE_S)
        if tr.accepted:
            self.seen_active_target = False
        return tr.accepted, tr.reason
