"""supervisor_node: the hybrid high-level controller of seed 002 with the safety chain.

Wraps :class:`rehab_control.core.supervisor.Supervisor`. Session logic runs on the robot
clock (robot_state stamps); the watchdogs run on a monotonic wall clock:

* robot_state / effort_command liveliness (contract.control_qos, 200 ms lease) and
  publisher counts: a publisher that was alive and lost its lease or left the graph, once
  its data confirms the silence -> ESTOP. A publisher not yet discovered, or discovered
  but whose liveliness has not been asserted yet, is "not yet alive": it keeps the
  supervisor out of READY (and a start is refused with that reason), it is never
  reported as lost. READY and start_session apply the same rules as a running session, so
  READY means a start would be accepted now;
* staleness: no robot_state (or no effort_command while robot_state flows) for
  ``stale_timeout`` (real-time) or ``lockstep_stale_timeout`` (lock-step, where the sim may
  legitimately wait for a slow node; the liveliness lease still catches a dead process
  within 250 ms) -> ESTOP;
* joint position / velocity / effort limits of the robot (rehab_sim.core.robots) with
  margins, interaction limit, NaN, a controller fault in controller/status, a driver
  fault or e-stop bit in robot_state -> ESTOP (driver fault -> FAULT).

Publishes supervisor/state (latched, on every change and at ``state_rate``) and
/diagnostics. Services: estop, reset, stop_session, pause, resume (std_srvs/Trigger),
set_mode (SetMode), start_session (StartSession).
"""

from __future__ import annotations

import sys
import time
from collections import OrderedDict
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_srvs.srv import Trigger

from rehab_control import convert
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
from rehab_control.nodes.common import declare_value, load_robot, steady_clock
from rehab_interfaces.msg import ControllerStatus, EffortCommand, RobotState, SessionState, Target
from rehab_interfaces.srv import SetMode, StartSession
from rehab_sim import contract
from rehab_sim.ros_util import StartupError, declare_config, run_node

_SAFE = (State.ESTOP, State.FAULT)
#: States with a session under way: staleness and lost nodes e-stop only here.
_ACTIVE = (State.RUNNING, State.ASSISTING, State.PAUSED)


class SupervisorNode(Node):
    """Thin shell: messages and wall-clock watchdogs -> supervisor events -> state out."""

    def __init__(self) -> None:
        super().__init__('supervisor')
        robot_name = str(declare_value(self, 'robot', 'elbow', 'robot model id'))
        self.spec = load_robot(robot_name)
        self.cfg = declare_config(self, SupervisorConfig)
        mode = int(declare_value(self, 'mode', int(Mode.ACTIVE_ASSIST),
                                 'initial therapy mode (0 passive, 1 active-assist, 2 resistive)'))
        pos_margin = float(declare_value(self, 'position_margin', 0.05,
                                         'margin beyond the joint limits, rad | m'))
        vel_factor = float(declare_value(self, 'velocity_factor', 1.1,
                                         'velocity limit = factor x robot limit'))
        eff_factor = float(declare_value(self, 'effort_factor', 1.05,
                                         'effort limit = factor x robot limit'))
        inter = list(declare_value(self, 'interaction_limit', [0.0],
                                   'interaction limit per joint; [0] = 3 x effort limit'))
        self.stale_timeout = float(declare_value(
            self, 'stale_timeout', 0.2, 'real-time: max wall age of robot_state/command, s'))
        self.lockstep_stale_timeout = float(declare_value(
            self, 'lockstep_stale_timeout', 5.0, 'lock-step: max wall age of data, s (sim time '
            'stands still meanwhile; a loaded 2-core machine stalls for over 2 s)'))
        self.dead_confirm = float(declare_value(
            self, 'dead_confirm', 0.05, 'real-time: lost liveliness counts once the data is '
            'this old, s (lock-step: lockstep_stale_timeout)'))
        self.require_controller = bool(declare_value(
            self, 'require_controller', True, 'READY needs an effort_command publisher'))
        self.state_rate = float(declare_value(self, 'state_rate', 10.0,
                                              'supervisor/state republish rate, Hz'))
        try:
            mode_enum = Mode(mode)
        except ValueError as exc:
            raise StartupError(f'mode {mode} unknown; valid: 0, 1, 2') from exc
        checks = {'position_margin': (pos_margin, 0.0, 1.0),
                  'velocity_factor': (vel_factor, 1.0, 10.0),
                  'effort_factor': (eff_factor, 1.0, 10.0),
                  'dead_confirm': (self.dead_confirm, 0.0, 10.0),
                  'stale_timeout': (self.stale_timeout, 0.001, 60.0),
                  'lockstep_stale_timeout': (self.lockstep_stale_timeout, 0.001, 600.0),
                  'state_rate': (self.state_rate, 0.1, 1000.0)}
        for key, (v, lo, hi) in checks.items():
            if not lo <= v <= hi:
                raise StartupError(f'parameter {key!r} = {v} is outside {lo} .. {hi}')
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        n = len(self.spec.joint_names)
        inter_limit = None if all(v == 0.0 for v in inter) else (
            inter if len(inter) in (1, n) else None)
        if inter_limit is None and not all(v == 0.0 for v in inter):
            raise StartupError(f'interaction_limit: expected 1 or {n} values, got {len(inter)}')
        self.limits = LimitSpec.from_robot(
            self.spec.joint_names, self.spec.lower, self.spec.upper, self.spec.velocity_limit,
            self.spec.effort_limit, pos_margin, vel_factor, eff_factor, inter_limit)
        self.sup = Supervisor(self.cfg, mode_enum)
        timeout = self.lockstep_stale_timeout if self.lockstep else self.stale_timeout
        self.watchdog = Watchdog({'robot_state': timeout, 'effort_command': timeout})
        self.session: dict[str, Any] = {'session_id': '', 'protocol': '', 'subject_id': '',
                                        'trial': 0}
        self.last_state: convert.RobotSample | None = None
        self.last_state_msg_stamp: Any = None
        self.states: OrderedDict[tuple[int, int], convert.RobotSample] = OrderedDict()
        self.targets: OrderedDict[tuple[int, int], convert.TargetSample] = OrderedDict()
        self.seen_active_target = False
        topics = ('robot_state', 'effort_command')
        # Per control topic: alive_count of the last liveliness event, whether liveliness
        # was ever asserted (a publisher never alive is "not yet alive", never "lost"),
        # whether a publisher is in the graph, and a loss awaiting confirmation by the data.
        self.alive: dict[str, int] = dict.fromkeys(topics, 0)
        self.ever_alive: dict[str, bool] = dict.fromkeys(topics, False)
        self.discovered: dict[str, bool] = dict.fromkeys(topics, False)
        self.suspect: dict[str, str] = {}
        self.rejected = 0
        self.last_publish_wall = 0.0
        self.last_diag_wall = 0.0
        self.init_wall: float | None = None   # monotonic time of the last 'not READY' log
        self.last_estop_wall: float | None = None
        # After a reset of our e-stop the driver keeps reporting STATUS_ESTOP until it has
        # seen the new state (and states from before it saw our e-stop, without the bit,
        # may still be in flight): that echo is not a new e-stop. It is ignored until this
        # monotonic time, one staleness bound after the reset; a driver still e-stopped
        # after it (its own e-stop, e.g. a hardware button) latches ESTOP again.
        self.echo_until: float | None = None

        qos = contract.monitor_qos(self.lockstep)
        self.state_pub = self.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                               contract.latched_qos())
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, 10)
        self.create_subscription(
            RobotState, contract.ROBOT_STATE, self._on_state, qos,
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=lambda info: self._on_liveliness('robot_state', info)))
        self.create_subscription(
            EffortCommand, contract.EFFORT_COMMAND, self._on_command, qos,
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=lambda info: self._on_liveliness('effort_command', info)))
        self.create_subscription(Target, contract.TARGET, self._on_target, qos)
        self.create_subscription(ControllerStatus, contract.CONTROLLER_STATUS,
                                 self._on_status, contract.status_qos())
        for name, cb in (('estop', self._srv_estop), ('reset', self._srv_reset),
                         ('stop_session', self._srv_stop), ('pause', self._srv_pause),
                         ('resume', self._srv_resume)):
            self.create_service(Trigger, name, cb)
        self.create_service(SetMode, 'set_mode', self._srv_set_mode)
        self.create_service(StartSession, 'start_session', self._srv_start)
        self.create_timer(0.02, self._on_wall_tick, clock=steady_clock())
        self._publish_state()
        self.get_logger().info(
            f'supervising {robot_name} ({"lock-step" if self.lockstep else "real-time"}, '
            f'stale after {timeout:.3f} s, epsilon {np.degrees(self.cfg.epsilon):.2f} deg '
            f'every {self.cfg.check_period:g} s)')

    # -- helpers --------------------------------------------------------------------------

    def _t(self) -> float:
        return self.last_state.t if self.last_state is not None else 0.0

    def _event(self, event: Event, reason: str = '', mode: Mode | None = None) -> Transition:
        tr = self.sup.handle(event, self._t(), reason, mode)
        self._log(tr)
        return tr

    def _log(self, tr: Transition) -> None:
        if tr.accepted:
            text = f'{tr.source.name} -> {tr.target.name} on {tr.event.value}: {tr.reason}'
            if tr.target in _SAFE:
                self.last_estop_wall = time.monotonic()
                self.get_logger().error(text)
            else:
                self.get_logger().info(text)
            self._publish_state(tr.t)
        else:
            self.get_logger().warning(f'refused in {tr.source.name}: {tr.reason}')

    def _estop(self, reason: str) -> None:
        if self.sup.state not in _SAFE:
            self._event(Event.ESTOP, reason)

    def _publish_state(self, t_event: float | None = None) -> None:
        """Publish the state; a transition is stamped with the robot time it was judged at."""
        t = self._t() if t_event is None else t_event
        stamp = self.last_state_msg_stamp
        if t_event is not None and self.last_state is not None:
            stamp = convert.sec_to_stamp(t_event)
        elif stamp is None:
            stamp = self.get_clock().now().to_msg()
        s = self.sup
        self.state_pub.publish(convert.session_state(
            stamp, int(s.state), int(s.mode), int(s.previous_state), s.reason,
            self.session['session_id'], self.session['protocol'], self.session['subject_id'],
            int(self.session['trial']), s.assistance_count, s.current_assistance_time(t),
            s.deviation, s.blend.value(t)))
        self.last_publish_wall = time.monotonic()

    # -- inputs ---------------------------------------------------------------------------

    def _on_liveliness(self, topic: str, info: Any) -> None:
        """A control publisher lost its liveliness (lease 200 ms) or left the graph.

        Confirmed by the data itself: the stream must also have gone quiet for
        ``dead_confirm`` (a process starved by a loaded machine can miss a lease while its
        data still flows). Acted on only while a session is under way; before and after
        one no effort is applied and READY / start_session need the publishers alive.
        """
        alive = int(info.alive_count)
        before = self.alive[topic]
        self.alive[topic] = alive
        if alive > 0:
            if not self.ever_alive[topic]:
                self.get_logger().info(f'{topic} publisher alive')
            self.ever_alive[topic] = True
            self.discovered[topic] = True
            if topic in self.suspect:
                self.get_logger().info(f'{topic} publisher alive again')
            self.suspect.pop(topic, None)
        elif before > 0 and self.ever_alive[topic]:
            # Only a publisher seen alive can be lost; a not-alive event for one that never
            # asserted its liveliness (still starting up) leaves it "not yet alive".
            lost = 'lost liveliness' if int(info.not_alive_count) > 0 else 'left the graph'
            self.suspect[topic] = f'{topic} publisher {lost} (node died or hung)'
            self.get_logger().warning(self.suspect[topic])
            self._confirm_dead(time.monotonic())

    def _data_asserts_liveliness(self, topic: str) -> None:
        """A message is its writer's liveliness assertion (AUTOMATIC liveliness).

        Without this a publisher whose first liveliness event never reached us (seen once
        in CI on a loaded machine: data flowing, no event, READY never entered), or one that
        left the graph cache for a moment and came back, would block READY for ever.
        A loss already reported stays with :meth:`_on_liveliness` and its confirmation.
        """
        if not self.ever_alive[topic]:
            self.ever_alive[topic] = True
            self.discovered[topic] = True
            self.get_logger().info(f'{topic} publisher alive (its data arrived first)')

    def _confirm_window(self) -> float:
        """How long a lost publisher's data must be silent before the loss counts, s.

        Lock-step: the loop legitimately stalls while a node is slow, so only the long
        staleness bound confirms (the sim's own watchdog holds safe torque meanwhile);
        real-time: a short silence (a killed process is silent, a starved one usually not).
        """
        return self.lockstep_stale_timeout if self.lockstep else self.dead_confirm

    def _confirmed(self, topic: str, now: float) -> bool:
        return topic in self.suspect and self.watchdog.age(topic, now) > self._confirm_window()

    def _confirm_dead(self, now: float) -> None:
        if self.sup.state not in _ACTIVE:
            return
        for topic, reason in list(self.suspect.items()):
            if self._confirmed(topic, now):
                self._estop(reason)
                self.suspect.pop(topic, None)

    def _on_state(self, msg: RobotState) -> None:
        now = time.monotonic()
        try:
            sample = convert.robot_sample(msg, self.spec.joint_names)
        except convert.MessageError as exc:
            self.rejected += 1
            self._estop(f'malformed robot_state: {exc}')
            return
        self.watchdog.feed('robot_state', now)
        self._data_asserts_liveliness('robot_state')
        self.last_state = sample
        self.last_state_msg_stamp = msg.header.stamp
        self.states[sample.key] = sample
        while len(self.states) > 4096:
            self.states.popitem(last=False)
        if sample.status & RobotState.STATUS_FAULT and self.sup.state is not State.FAULT:
            self._event(Event.FAULT, 'driver reports STATUS_FAULT')
            return
        if sample.status & RobotState.STATUS_ESTOP:
            if self.echo_until is not None and now < self.echo_until:
                pass   # the driver still obeys our own e-stop, which the reset just released
            else:
                self.echo_until = None
                self._estop('driver reports STATUS_ESTOP')
        problems = check_limits(self.limits, sample.position, sample.velocity, sample.effort)
        problems += check_interaction(self.limits, sample.interaction)
        if problems:
            self._estop('limit violation: ' + '; '.join(problems))
        if sample.key in self.targets:
            self._check(sample, self.targets[sample.key])

    def _on_target(self, msg: Target) -> None:
        try:
            ts = convert.target_sample(msg)
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'target rejected: {exc}', throttle_duration_sec=1.0)
            return
        self.targets[ts.key] = ts
        while len(self.targets) > 4096:
            self.targets.popitem(last=False)
        sample = self.states.get(ts.key)
        if sample is not None:
            self._check(sample, ts)

    def _check(self, sample: convert.RobotSample, target: convert.TargetSample) -> None:
        """Deviation logic and the end of the exercise, on a matched state and target."""
        s = self.sup
        if s.state not in (State.RUNNING, State.ASSISTING):
            return
        if target.active:
            self.seen_active_target = True
            pos = sample.task_position if target.space == Target.SPACE_TASK else sample.position
            if pos.shape != target.position.shape:
                self.rejected += 1
                return
            tr = s.update(sample.t, target.position, pos, target.space == Target.SPACE_TASK)
            if tr is not None:
                self._log(tr)
        elif self.seen_active_target and target.progress >= 1.0:
            self._event(Event.FINISH, f'{target.kind or "exercise"} trajectory finished')

    def _on_command(self, msg: EffortCommand) -> None:
        self.watchdog.feed('effort_command', time.monotonic())
        self._data_asserts_liveliness('effort_command')
        eff = np.asarray(msg.effort, dtype=float)
        if eff.shape != (len(self.spec.joint_names),) or not np.all(np.isfinite(eff)):
            self.rejected += 1
            self._estop(f'malformed effort_command (tick {msg.tick}): {eff.size} values or NaN')
            return
        over = np.abs(eff) > self.limits.effort
        if np.any(over):
            j = int(np.argmax(over))
            self._estop(f'commanded {self.spec.joint_names[j]} effort {eff[j]:.4g} beyond '
                        f'+-{self.limits.effort[j]:.4g}')

    def _on_status(self, msg: ControllerStatus) -> None:
        if msg.fault:
            self._estop(f'controller fault: {msg.fault_reason}')

    # -- wall clock ----------------------------------------------------------------------

    def _on_wall_tick(self) -> None:
        now = time.monotonic()
        self._confirm_dead(now)
        for topic in ('robot_state', 'effort_command'):
            count = self.count_publishers(topic)
            if count > 0:
                self.discovered[topic] = True
                if 'disappeared' in self.suspect.get(topic, ''):
                    self.suspect.pop(topic)
            elif self.discovered[topic]:
                self.discovered[topic] = False
                if self.ever_alive[topic]:
                    self.suspect[topic] = f'{topic} publisher disappeared from the graph'
                # A publisher that comes back must assert its liveliness again.
                self.ever_alive[topic] = False
                self.alive[topic] = 0
        if self.sup.state in _ACTIVE:
            stale = self.watchdog.stale(now)
            if stale:
                self._estop('stale data: ' + '; '.join(stale))
        self._auto_transitions(now)
        if now - self.last_publish_wall >= 1.0 / self.state_rate:
            self._publish_state()
        if now - self.last_diag_wall >= 1.0:
            self._publish_diagnostics(now)

    def _publisher_problem(self, topic: str, now: float, required: bool = True) -> str:
        """Why the publisher of ``topic`` is not fit for a session ('' = it is).

        The rules of a running session: a lost lease counts once the data confirms it
        (:meth:`_confirm_window`); until then the publisher, whose data still flows, is fit.
        A publisher that is not ``required`` only blocks when it was lost.
        """
        if self._confirmed(topic, now):
            age = self.watchdog.age(topic, now)
            return f'{self.suspect[topic]}, no data for {age:.3f} s'
        if not required:
            return ''
        if self.count_publishers(topic) == 0:
            return f'{topic} publisher not discovered yet'
        if not self.ever_alive[topic]:
            return f'{topic} publisher discovered but not alive yet (liveliness not asserted)'
        return ''

    def _control_alive(self, now: float) -> str:
        """Why the control loop is not fit to start a session ('' = it is).

        READY is entered only when this is '' and start_session checks it again, so READY
        means that a start would be accepted now: callers wait for READY, not retry.
        """
        problems = [p for p in (
            self._publisher_problem('robot_state', now),
            self._publisher_problem('effort_command', now, self.require_controller)) if p]
        if problems:
            return '; '.join(problems)
        if not self._fresh(now):
            return 'no fresh robot_state'
        if self.require_controller and not self._fresh(now, 'effort_command'):
            # The staleness bound of a running session (it was 1 s: READY, then an e-stop
            # on stale data right after the start).
            return 'no controller answering (effort_command)'
        return ''

    def _fresh(self, now: float, topic: str = 'robot_state') -> bool:
        limit = self.lockstep_stale_timeout if self.lockstep else self.stale_timeout
        return self.watchdog.age(topic, now) <= limit

    def _auto_transitions(self, now: float) -> None:
        s = self.sup
        if s.state is State.IDLE and self._fresh(now):
            self._event(Event.INITIALIZE, 'robot data flowing: start position recorded')
        elif s.state is State.INITIALIZING and self.last_state is not None:
            rest = robot_at_rest(self.last_state.velocity, self.cfg.rest_velocity)
            safe = not check_limits(self.limits, self.last_state.position,
                                    self.last_state.velocity)
            control = self._control_alive(now)
            if rest and safe and not control:
                self._event(Event.INITIALIZED, 'robot at rest within its limits, controller up')
                self.init_wall = None
                return
            # Say what READY waits for, 5 s after INITIALIZING and every 5 s after that.
            if self.init_wall is None:
                self.init_wall = now
            elif now - self.init_wall >= 5.0:
                self.init_wall = now
                why = [w for w in (
                    '' if rest else 'robot moving (|v| > '
                                    f'{self.cfg.rest_velocity:g} rad/s)',
                    '' if safe else 'robot outside its limits', control) if w]
                self.get_logger().warning('not READY yet: ' + '; '.join(why))

    def _publish_diagnostics(self, now: float) -> None:
        self.last_diag_wall = now
        s = self.sup
        level = (DiagnosticStatus.ERROR if s.state in _SAFE else DiagnosticStatus.OK)
        values = {'state': s.state.name, 'mode': s.mode.name, 'reason': s.reason,
                  'assistance_count': s.assistance_count,
                  'assistance_time': f'{s.current_assistance_time(self._t()):.3f}',
                  'robot_state_age': f'{self.watchdog.age("robot_state", now):.3f}',
                  'effort_command_age': f'{self.watchdog.age("effort_command", now):.3f}',
                  'start_blocked_by': self._control_alive(now) or 'nothing',
                  'rejected_messages': self.rejected,
                  'time_model': 'lock-step' if self.lockstep else 'real-time'}
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [convert.diagnostic_status(f'{self.get_name()}: session', level,
                                                f'{s.state.name}: {s.reason}', values)]
        self.diag_pub.publish(arr)

    # -- services -------------------------------------------------------------------------

    @staticmethod
    def _reply(res: Any, tr: Transition) -> Any:
        res.success = tr.accepted
        res.message = tr.reason
        return res

    def _srv_estop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.sup.state is State.ESTOP:
            res.success, res.message = True, 'e-stop already latched'
            return res
        return self._reply(res, self._event(Event.ESTOP, 'e-stop requested (service)'))

    def _srv_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        now = time.monotonic()
        if self.sup.state in _SAFE:
            if not self._fresh(now) or self.count_publishers(contract.ROBOT_STATE) == 0:
                res.success, res.message = False, 'reset refused: no fresh robot_state'
                return res
            if self.last_state is not None:
                problems = check_limits(self.limits, self.last_state.position,
                                        self.last_state.velocity)
                if problems:
                    res.success = False
                    res.message = 'reset refused: ' + '; '.join(problems)
                    return res
        speed = (float(np.max(np.abs(self.last_state.velocity)))
                 if self.last_state is not None else float('inf'))
        tr = self.sup.request_reset(self._t(), speed, 'reset requested (service)')
        self._log(tr)
        if tr.accepted and tr.source in _SAFE:
            self.echo_until = now + (self.lockstep_stale_timeout if self.lockstep
                                     else self.stale_timeout)
        if tr.accepted:
            self.seen_active_target = False
        return self._reply(res, tr)

    def _srv_stop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self._event(Event.STOP, 'session stopped (service)'))

    def _srv_pause(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self._event(Event.PAUSE, 'paused (service)'))

    def _srv_resume(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self._event(Event.RESUME, 'resumed (service)'))

    def _srv_set_mode(self, req: SetMode.Request, res: SetMode.Response) -> SetMode.Response:
        try:
            mode = Mode(req.mode)
        except ValueError:
            res.success = False
            res.message = f'unknown mode {req.mode}; valid: 0 PASSIVE, 1 ACTIVE_ASSIST, ' \
                          '2 RESISTIVE'
            return res
        return self._reply(res, self._event(Event.SET_MODE, '', mode))

    def _srv_start(self, req: StartSession.Request, res: StartSession.Response
                   ) -> StartSession.Response:
        try:
            mode = Mode(req.mode)
        except ValueError:
            res.success = False
            res.message = f'unknown mode {req.mode}; valid: 0, 1, 2'
            return res
        why = self._control_alive(time.monotonic())
        if self.sup.state is State.READY and why:
            res.success, res.message = False, f'start refused: {why}'
            self.get_logger().warning(res.message)
            return res
        if self.sup.state is State.READY:
            self.session = {'session_id': req.session_id, 'protocol': req.protocol,
                            'subject_id': req.subject_id, 'trial': int(req.trial)}
            self.seen_active_target = False
        res = self._reply(res, self._event(
            Event.START, f'session {req.session_id!r} trial {req.trial} started in mode '
            f'{mode.name}', mode))
        if not res.success and why and self.sup.state in (State.IDLE, State.INITIALIZING):
            res.message += f' (not ready yet: {why})'   # what READY still waits for
        return res


def main(args: list[str] | None = None) -> int:
    return run_node(SupervisorNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
