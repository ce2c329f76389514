"""supervisor_node: the hybrid high-level controller of seed 002 with the safety chain.

A thin shell around :class:`rehab_control.core.monitor.SessionMonitor` (the session logic:
limit, interaction and driver-bit checks, the deviation check, the end of the exercise, the
READY, start and reset rules, on the robot clock). The shell keeps what needs DDS: the
liveliness and discovery of the control publishers, services, publishing. The watchdogs
run on a monotonic wall clock:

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
from collections.abc import Callable
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_srvs.srv import Trigger

from rehab_control import convert
from rehab_control.core.monitor import ACTIVE, SAFE, SessionInfo, SessionMonitor
from rehab_control.core.supervisor import (
    Event,
    LimitSpec,
    Mode,
    State,
    SupervisorConfig,
    Transition,
)
from rehab_control.errors import TrajectoryError
from rehab_control.nodes.common import declare_value, load_robot, steady_clock
from rehab_interfaces.msg import ControllerStatus, EffortCommand, RobotState, SessionState, Target
from rehab_interfaces.srv import SetMode, StartSession
from rehab_sim import contract
from rehab_sim.ros_util import StartupError, declare_config, run_node

_TOPICS = ('robot_state', 'effort_command')


class SupervisorNode(Node):
    """Thin shell: messages and wall-clock watchdogs -> session monitor -> state out."""

    def __init__(self, direct: bool = False) -> None:
        super().__init__('supervisor')
        self.direct = direct
        self._listeners: list[Callable[[SessionState], None]] = []
        robot_name = str(declare_value(self, 'robot', 'elbow', 'robot model id'))
        self.spec = load_robot(robot_name)
        self.cfg = declare_config(self, SupervisorConfig)
        mode = self._declare_plain()
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        timeout = self.lockstep_stale_timeout if self.lockstep else self.stale_timeout
        self.monitor = SessionMonitor(self.cfg, mode, self.limits, timeout,
                                      self.require_controller, self._log, self.robot_limits)
        self.sup = self.monitor.sup
        self.watchdog = self.monitor.watchdog
        self.states: OrderedDict[tuple[int, int], convert.RobotSample] = OrderedDict()
        self.targets: OrderedDict[tuple[int, int], convert.TargetSample] = OrderedDict()
        self.last_state_key: tuple[int, int] | None = None
        # Per control topic: alive_count of the last liveliness event, whether liveliness
        # was ever asserted (a publisher never alive is "not yet alive", never "lost"),
        # whether a publisher is in the graph, and a loss awaiting confirmation by the data.
        self.alive: dict[str, int] = dict.fromkeys(_TOPICS, 0)
        self.ever_alive: dict[str, bool] = dict.fromkeys(_TOPICS, False)
        self.discovered: dict[str, bool] = dict.fromkeys(_TOPICS, False)
        self.suspect: dict[str, str] = {}
        self.last_publish_wall = 0.0
        self.last_diag_wall = 0.0
        self.init_wall: float | None = None   # monotonic time of the last 'not READY' log
        self.last_estop_wall: float | None = None

        qos = contract.monitor_qos(self.lockstep)
        # A liveliness lease on the state: the driver latches its e-stop when we vanish.
        self.state_pub = self.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                               contract.supervisor_state_qos())
        # Our reset releases the driver's own latch (rehab_sim.driver_latch) too.
        self.driver_reset = self.create_client(Trigger, contract.DRIVER_RESET)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, 10)
        if not direct:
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
        # The recorder's status (a full disk ends the session), over DDS even in the station
        # process: the recorder is always a process of its own.
        self.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                 contract.status_qos())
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

    def _declare_plain(self) -> Mode:
        """The node's own parameters (limits margins, watchdogs); the initial mode."""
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
        n = len(self.spec.joint_names)
        inter_limit = None if all(v == 0.0 for v in inter) else (
            inter if len(inter) in (1, n) else None)
        if inter_limit is None and not all(v == 0.0 for v in inter):
            raise StartupError(f'interaction_limit: expected 1 or {n} values, got {len(inter)}')
        try:
            self.limits, self.robot_limits = LimitSpec.for_session(
                self.spec, self.cfg, pos_margin, vel_factor, eff_factor, inter_limit)
        except TrajectoryError as exc:
            raise StartupError(f'patient range of motion: {exc}') from exc
        return mode_enum

    # -- helpers --------------------------------------------------------------------------

    @property
    def last_state(self) -> convert.RobotSample | None:
        return self.monitor.last_state

    def _t(self) -> float:
        return self.monitor.t

    def _log(self, tr: Transition) -> None:
        """Every transition of the monitor: logged; an accepted one published at once."""
        if tr.accepted:
            text = f'{tr.source.name} -> {tr.target.name} on {tr.event.value}: {tr.reason}'
            if tr.target in SAFE:
                self.last_estop_wall = time.monotonic()
                self.get_logger().error(text)
            else:
                self.get_logger().info(text)
            self._publish_state(tr.t)
        else:
            self.get_logger().warning(f'refused in {tr.source.name}: {tr.reason}')

    def _publish_state(self, t_event: float | None = None) -> None:
        """Publish the state; a transition is stamped with the robot time it was judged at."""
        t = self._t() if t_event is None else t_event
        if t_event is not None and self.last_state is not None:
            stamp = convert.sec_to_stamp(t_event)
        elif self.last_state_key is not None:
            stamp = Time(sec=self.last_state_key[0], nanosec=self.last_state_key[1])
        else:
            stamp = self.get_clock().now().to_msg()
        s, info = self.sup, self.monitor.session
        msg = convert.session_state(
            stamp, int(s.state), int(s.mode), int(s.previous_state), s.reason,
            info.session_id, info.protocol, info.subject_id, int(info.trial),
            s.assistance_count, s.current_assistance_time(t), s.deviation, s.blend.value(t))
        self.state_pub.publish(msg)
        for listener in self._listeners:
            listener(msg)
        self.last_publish_wall = time.monotonic()

    def add_listener(self, listener: Callable[[SessionState], None]) -> None:
        """In-process (the station process): ``listener`` gets every published state at
        once, before any DDS delivery, so the hosted driver, trajectory and controller act on
        a transition in the tick it was decided in."""
        self._listeners.append(listener)

    def observe(self, sample: convert.RobotSample, target: convert.TargetSample | None,
                tick: int, effort: np.ndarray) -> None:
        """In-process (``direct=True``): one tick's state, its target and the command that
        answers it, checked as the three subscriptions would check them."""
        self.last_state_key = sample.key
        self._data_asserts_liveliness('robot_state')
        self._data_asserts_liveliness('effort_command')
        self.monitor.observe(sample, target, tick, effort, time.monotonic())

    def controller_fault(self, reason: str) -> None:
        """The controller reports a fault (zero effort): latch ESTOP."""
        self.monitor.controller_fault(reason)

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
        if self.sup.state not in ACTIVE:
            return
        for topic, reason in list(self.suspect.items()):
            if self._confirmed(topic, now):
                self.monitor.estop(reason)
                self.suspect.pop(topic, None)

    def _on_state(self, msg: RobotState) -> None:
        now = time.monotonic()
        try:
            sample = convert.robot_sample(msg, self.spec.joint_names)
        except convert.MessageError as exc:
            self.monitor.rejected += 1
            self.monitor.estop(f'malformed robot_state: {exc}')
            return
        self.last_state_key = sample.key
        self.states[sample.key] = sample
        while len(self.states) > 4096:
            self.states.popitem(last=False)
        self._data_asserts_liveliness('robot_state')
        if self.monitor.state(sample, now) and sample.key in self.targets:
            self.monitor.check(sample, self.targets[sample.key])

    def _on_target(self, msg: Target) -> None:
        try:
            ts = convert.target_sample(msg)
        except convert.MessageError as exc:
            self.monitor.rejected += 1
            self.get_logger().warning(f'target rejected: {exc}', throttle_duration_sec=1.0)
            return
        self.monitor.target(time.monotonic())
        self.targets[ts.key] = ts
        while len(self.targets) > 4096:
            self.targets.popitem(last=False)
        sample = self.states.get(ts.key)
        if sample is not None:
            self.monitor.check(sample, ts)

    def _on_command(self, msg: EffortCommand) -> None:
        self._data_asserts_liveliness('effort_command')
        self.monitor.command(int(msg.tick), np.asarray(msg.effort, dtype=float),
                             time.monotonic())

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """The recorders of this namespace (status ``<ns>/<name>: recorder``): an ERROR is
        a failed recording, anything else clears it."""
        ns = self.get_namespace().rstrip('/') + '/'
        for status in msg.status:
            source, _, role = status.name.rpartition(': ')
            if role != 'recorder' or not source.startswith(ns) or '/' in source[len(ns):]:
                continue     # another station's recorder, or not a recorder
            error = ((status.message or 'error') if status.level == DiagnosticStatus.ERROR
                     else '')
            self.monitor.recorder(source, error)

    def _on_status(self, msg: ControllerStatus) -> None:
        if msg.fault:
            self.controller_fault(msg.fault_reason)

    # -- wall clock ----------------------------------------------------------------------

    def _on_wall_tick(self) -> None:
        now = time.monotonic()
        self._confirm_dead(now)
        # In the station process the publishers are this process's own nodes; a graph query
        # there would block the control loop while DDS discovery holds the graph (seen:
        # 336 ms when the runner's participant joined).
        for topic in () if self.direct else _TOPICS:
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
        waiting = self.monitor.tick(now, self._link_problem(now))
        if waiting is None:
            self.init_wall = None
        elif self.init_wall is None:
            self.init_wall = now
        elif now - self.init_wall >= 5.0:
            # Say what READY waits for, 5 s after INITIALIZING and every 5 s after that.
            self.init_wall = now
            self.get_logger().warning('not READY yet: ' + '; '.join(waiting))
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
        if not self.direct and self.count_publishers(topic) == 0:
            return f'{topic} publisher not discovered yet'
        if not self.ever_alive[topic]:
            return f'{topic} publisher discovered but not alive yet (liveliness not asserted)'
        return ''

    def _link_problem(self, now: float) -> str:
        """Why the control publishers are not fit ('' = they are): the DDS part of the
        READY and start rules; the monitor adds the data's freshness."""
        return '; '.join(p for p in (
            self._publisher_problem('robot_state', now),
            self._publisher_problem('effort_command', now, self.require_controller)) if p)

    def _control_alive(self, now: float) -> str:
        return self.monitor.control_problem(now, self._link_problem(now))

    def _publish_diagnostics(self, now: float) -> None:
        self.last_diag_wall = now
        s = self.sup
        level = (DiagnosticStatus.ERROR if s.state in SAFE else DiagnosticStatus.OK)
        values = {'state': s.state.name, 'mode': s.mode.name, 'reason': s.reason,
                  'assistance_count': s.assistance_count,
                  'assistance_time': f'{s.current_assistance_time(self._t()):.3f}',
                  'robot_state_age': f'{self.watchdog.age("robot_state", now):.3f}',
                  'effort_command_age': f'{self.watchdog.age("effort_command", now):.3f}',
                  'start_blocked_by': self._control_alive(now) or 'nothing',
                  'rejected_messages': self.monitor.rejected,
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
        return self._reply(res, self.monitor.event(Event.ESTOP, 'e-stop requested (service)'))

    def _srv_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        latched = self.sup.state in SAFE
        gone = latched and self.count_publishers(contract.ROBOT_STATE) == 0
        res.success, res.message = self.monitor.reset(
            time.monotonic(), 'no robot_state publisher' if gone else '')
        if res.success and latched:
            res.message += self._release_driver()
        return res

    def _release_driver(self) -> str:
        """Ask the driver to release its own latch (asynchronously; the answer is logged).

        The driver keeps STATUS_ESTOP until it has released: READY waits for that, and a
        driver that refuses (the limb moving) reports STATUS_ESTOP past the echo window, so
        the e-stop latches here again."""
        if not self.driver_reset.service_is_ready():
            self.get_logger().warning(f'no {contract.DRIVER_RESET} service: a latch the '
                                      'driver holds stays set')
            return f'; no {contract.DRIVER_RESET} service'

        def done(future: Any) -> None:
            answer = future.result()
            log = self.get_logger().info if answer.success else self.get_logger().warning
            log(f'{contract.DRIVER_RESET}: {answer.message}')

        self.driver_reset.call_async(Trigger.Request()).add_done_callback(done)
        return f'; {contract.DRIVER_RESET} requested'

    def _srv_stop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self.monitor.event(Event.STOP, 'session stopped (service)'))

    def _srv_pause(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self.monitor.event(Event.PAUSE, 'paused (service)'))

    def _srv_resume(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self.monitor.event(Event.RESUME, 'resumed (service)'))

    def _srv_set_mode(self, req: SetMode.Request, res: SetMode.Response) -> SetMode.Response:
        try:
            mode = Mode(req.mode)
        except ValueError:
            res.success = False
            res.message = f'unknown mode {req.mode}; valid: 0 PASSIVE, 1 ACTIVE_ASSIST, ' \
                          '2 RESISTIVE'
            return res
        return self._reply(res, self.monitor.event(Event.SET_MODE, '', mode))

    def _srv_start(self, req: StartSession.Request, res: StartSession.Response
                   ) -> StartSession.Response:
        now = time.monotonic()
        info = SessionInfo(req.session_id, req.protocol, req.subject_id, int(req.trial))
        res.success, res.message = self.monitor.start(info, int(req.mode), now,
                                                      self._link_problem(now))
        if not res.success and res.message.startswith('start refused: '):
            self.get_logger().warning(res.message)
        return res


def main(args: list[str] | None = None) -> int:
    return run_node(SupervisorNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
