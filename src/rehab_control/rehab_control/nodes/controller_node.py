"""controller_node: runs one seed controller in the loop, obeying the supervisor.

Event-driven: every RobotState is answered by exactly one EffortCommand with that state's
stamp and tick, computed once the node holds the state and the Target of the same stamp
(target late by more than ``target_timeout`` -> the last target is held; no target ever ->
hold the current position). What the effort is made of in each supervisor state and mode
is :mod:`rehab_control.core.modes`; the effort is saturated at the robot's limits.

Parameters: ``robot``, ``controller``, the controller's config as ``gains.<field>``, the mode
policy as ``modes.<field>``, ``state_file``, ``status_rate``, ``target_timeout``,
``blocked_lead`` / ``blocked_lag``. Services: ``reset_adaptation`` (std_srvs/Trigger).

In-process (``direct=True``, used by :mod:`rehab_control.nodes.fastpath_node`): the node
has no ``robot_state`` or ``target`` subscription; the driver that hosts it feeds targets
through :meth:`ControllerNode.on_target` and asks for each tick's command with
:meth:`ControllerNode.answer_direct`. Everything else (parameters, supervisor, notes,
status, the published ``effort_command`` the rest of the graph records) is the same node.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node
from std_srvs.srv import Trigger

from rehab_control import convert
from rehab_control.core.base import Controller
from rehab_control.core.gain_rules import ACTIVE_STATES, check_session_change
from rehab_control.core.modes import ModeConfig, ModePolicy
from rehab_control.core.registry import CONTROLLERS
from rehab_control.core.runtime import BlockedNote, ControllerRuntime
from rehab_control.core.samples import RobotSample, TargetSample
from rehab_control.core.supervisor import Mode, State
from rehab_control.errors import ConfigError
from rehab_control.nodes.common import declare_value, load_robot, steady_clock
from rehab_interfaces.msg import (
    ControllerStatus,
    EffortCommand,
    NoteArray,
    NoteResult,
    RobotState,
    SessionState,
    Target,
)
from rehab_sim import contract
from rehab_sim.ros_util import LiveConfig, StartupError, declare_config, run_node

STATE_FILE_VERSION = 1


class ControllerNode(Node):
    """Thin shell: messages -> ControlInput -> mode policy + core controller -> command."""

    def __init__(self, direct: bool = False, local_supervisor: bool = False,
                 **node_kwargs: Any) -> None:
        super().__init__('controller', **node_kwargs)
        self.direct = direct
        robot_name = str(declare_value(self, 'robot', 'elbow', 'robot model id'))
        self.spec = load_robot(robot_name)
        name = str(declare_value(self, 'controller', self.spec.default_controller,
                                 'controller: ' + '|'.join(sorted(CONTROLLERS))))
        if name not in CONTROLLERS:
            raise StartupError(f'unknown controller {name!r}; valid: '
                               f'{", ".join(sorted(CONTROLLERS))}')
        self.controller_name = name
        self.state_file = str(declare_value(self, 'state_file', '',
                                            'JSON file of the adaptation state ("" = none)'))
        self.status_rate = float(declare_value(self, 'status_rate', 50.0,
                                               'controller/status rate on the robot clock, Hz'))
        self.target_timeout = float(declare_value(
            self, 'target_timeout', 0.0, 'wall time to wait for the matching target, s; 0 = '
            '0.05 s in lock-step (use_sim_time), half a control period in real time'))
        self.blocked_lead = float(declare_value(
            self, 'blocked_lead', 0.5, 'a blocked note is active from this long before it, s'))
        self.blocked_lag = float(declare_value(
            self, 'blocked_lag', 0.5, 'and until this long after its hold ends, s'))
        if not (self.status_rate > 0 and self.target_timeout >= 0):
            raise StartupError('status_rate must be > 0 and target_timeout >= 0')
        if self.target_timeout == 0.0:
            lockstep = bool(self.get_parameter('use_sim_time').value)
            self.target_timeout = 0.05 if lockstep else 0.5 / float(self.spec.control_rate)

        self.names = tuple(self.spec.joint_names)
        self.n = len(self.names)
        self.limit = np.asarray(self.spec.effort_limit, dtype=float)
        self.cls = CONTROLLERS[name]
        fields = {f.name for f in dataclasses.fields(self.cls.config_type)}
        defaults: dict[str, Any] = {}
        if 'effort_limit' in fields:
            defaults['effort_limit'] = tuple(float(v) for v in self.limit)
        config = declare_config(self, self.cls.config_type, 'gains.', defaults, live=True)
        try:
            self._check_gains(config)
            self.controller: Controller[Any] = self.cls(config, self.n)
        except (ConfigError, ValueError) as exc:
            raise StartupError(f'{name}: invalid configuration: {exc}') from exc
        mode_config = declare_config(self, ModeConfig, 'modes.', live=True)
        prismatic = [j.kind == 'prismatic' for j in self.spec.joints]
        try:
            self.policy = ModePolicy(mode_config, self.limit.tolist(), prismatic)
        except ValueError as exc:
            raise StartupError(f'modes: {exc}') from exc
        self._prismatic = prismatic
        self.runtime = ControllerRuntime(
            self.controller, name, self.policy, self.spec.name, self.limit.tolist(),
            float(self.spec.control_rate), time.perf_counter, self.blocked_lead,
            self.blocked_lag)
        # The gains and modes at the start of the running session (None: no session runs);
        # while one runs, changes stay near them (rehab_control.core.gain_rules).
        self._session_gains: Any = None
        self._session_modes: Any = None
        self.gains = LiveConfig(self, self.cls.config_type, config, self._apply_gains, 'gains.')
        self.modes = LiveConfig(self, ModeConfig, mode_config, self._apply_modes, 'modes.')
        self._load_state()

        self.rejected = 0
        self.targets: OrderedDict[tuple[int, int], TargetSample] = OrderedDict()
        self.last_target: TargetSample | None = None
        self.pending: RobotSample | None = None
        self.last_answered: tuple[tuple[int, int], int] | None = None   # (stamp key, tick)
        self.frame_id = ''
        self.commands = convert.CommandMessages(self.names, name)
        self.last_status_t = -math.inf
        self.trajectory_present = False

        qos = contract.control_qos()
        self.cmd_pub = self.create_publisher(EffortCommand, contract.EFFORT_COMMAND, qos)
        # 2 s of history at 50 Hz: a reliable KEEP_LAST writer drops what a busy reader has
        # not acknowledged once its history is full (the metrics node lost 24 of 225 with 10).
        self.status_pub = self.create_publisher(ControllerStatus, contract.CONTROLLER_STATUS,
                                                contract.status_qos(100))
        if not direct:
            # Newest state only: never a backlog of states too old to answer.
            self.create_subscription(RobotState, contract.ROBOT_STATE, self._on_state,
                                     contract.latest_state_qos())
            self.create_subscription(Target, contract.TARGET, self.on_target, qos)
        if not local_supervisor:
            # In the station process the hosted supervisor and trajectory hand over their
            # state and notes directly; no other supervisor is obeyed there.
            self.create_subscription(SessionState, contract.SUPERVISOR_STATE,
                                     self.on_supervisor, contract.latched_qos())
            self.create_subscription(NoteArray, contract.NOTES, self.on_notes,
                                     contract.status_qos())
        self.create_subscription(NoteResult, contract.NOTE_RESULT, self._on_note_result,
                                 contract.status_qos())
        self.create_service(Trigger, 'reset_adaptation', self._on_reset_adaptation)
        wall = steady_clock()
        self.wait_timer = self.create_timer(self.target_timeout, self._on_target_timeout,
                                            clock=wall, autostart=False)
        if not direct:   # in-process the target comes with the state: no graph to watch
            self.create_timer(0.05, self._poll_graph, clock=wall)
        self.get_logger().info(
            f'{name} on {robot_name} ({self.n} joints, {self.spec.control_rate:g} Hz'
            f'{", in-process" if direct else ""})')

    # -- parameters -----------------------------------------------------------------------

    def _check_gains(self, config: Any) -> None:
        lim = getattr(config, 'effort_limit', None)
        if lim is not None:
            vals = np.broadcast_to(np.asarray(lim, dtype=float), (self.n,)) if len(lim) in (
                1, self.n) else None
            if vals is None:
                raise ValueError(f'effort_limit: expected 1 or {self.n} values, got {len(lim)}')
            if np.any(vals > self.limit * (1 + 1e-9)):
                raise ValueError(f'effort_limit {list(lim)} exceeds the robot limits '
                                 f'{self.limit.tolist()}')

    def _apply_gains(self, config: Any) -> None:
        """Swap in a controller built from the new config, carrying its adaptation state;
        the mode policy transfers bumplessly."""
        try:
            self._check_gains(config)
            if self._session_gains is not None:
                check_session_change(self._session_gains, config, 'gains.')
            new = self.cls(config, self.n)
        except ConfigError as exc:
            raise ValueError(str(exc)) from exc
        try:
            new.set_state(self.controller.get_state())
        except (ConfigError, ValueError) as exc:
            self.get_logger().warning(f'adaptation state not carried to the new gains: {exc}')
        self.controller = new
        self.runtime.controller = new
        self.policy.mark_discontinuity()

    def _apply_modes(self, config: ModeConfig) -> None:
        if self._session_modes is not None:
            check_session_change(self._session_modes, config, 'modes.')
        self.policy.configure(config, self._prismatic)

    # -- adaptation state file ------------------------------------------------------------

    def _load_state(self) -> None:
        if not self.state_file:
            return
        path = Path(self.state_file)
        if not path.exists():
            self.get_logger().info(f'{path} does not exist yet: starting with fresh adaptation')
            return
        try:
            data = json.loads(path.read_text(encoding='utf-8'))
            if data.get('controller') != self.controller_name or data.get('robot') != \
                    self.spec.name:
                raise ConfigError(f'it holds {data.get("controller")!r} on '
                                  f'{data.get("robot")!r}, not {self.controller_name!r} on '
                                  f'{self.spec.name!r}')
            self.controller.set_state(dict(data['state']))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise StartupError(f'state_file {path}: cannot load: {exc}') from exc
        self.get_logger().info(f'adaptation state loaded from {path}')

    def save_state(self) -> None:
        if not self.state_file:
            return
        path = Path(self.state_file)
        data = {'version': STATE_FILE_VERSION, 'controller': self.controller_name,
                'robot': self.spec.name, 'joints': list(self.names),
                'state': self.controller.get_state()}
        tmp = path.with_name(path.name + '.tmp')
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps(data, indent=1), encoding='utf-8')
            os.replace(tmp, path)
        except OSError as exc:
            self.get_logger().error(f'cannot save adaptation state to {path}: {exc}')
            return
        self.get_logger().info(f'adaptation state saved to {path}')

    # -- inputs ---------------------------------------------------------------------------

    def on_supervisor(self, msg: SessionState) -> None:
        try:
            state, mode = State(msg.state), Mode(msg.mode)
        except ValueError:
            self.rejected += 1
            self.get_logger().warning(f'supervisor/state with unknown state {msg.state} or '
                                      f'mode {msg.mode} rejected')
            return
        rt = self.runtime
        if state is rt.sup_state and mode is rt.sup_mode:
            return
        previous = rt.sup_state
        if rt.set_supervisor(state, mode):
            self.get_logger().info('controller fault cleared by the supervisor reset')
        if state not in ACTIVE_STATES:
            self._session_gains = self._session_modes = None
        elif self._session_gains is None:
            self._session_gains, self._session_modes = self.gains.current, self.modes.current
        if state is State.DONE and previous is not State.DONE:
            self.save_state()

    def on_notes(self, msg: NoteArray) -> None:
        self.runtime.notes = [BlockedNote(float(n.time), float(n.hold), bool(n.blocked))
                              for n in msg.notes]

    def _on_note_result(self, msg: NoteResult) -> None:
        try:
            self.controller.on_note_result(bool(msg.hit), bool(msg.blocked), int(msg.lane))
        except (ValueError, IndexError) as exc:
            self.rejected += 1
            self.get_logger().warning(f'note_result {msg.id} rejected: {exc}')

    def _on_reset_adaptation(self, request: Trigger.Request, response: Trigger.Response
                             ) -> Trigger.Response:
        self.controller.reset()
        self.policy.mark_discontinuity()
        response.success = True
        response.message = f'{self.controller_name} adaptation reset to its configured values'
        self.get_logger().info(response.message)
        return response

    def _poll_graph(self) -> None:
        self.trajectory_present = self.count_publishers(contract.TARGET) > 0

    def on_target(self, msg: Target) -> None:
        try:
            ts = convert.target_sample(msg)
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'target rejected: {exc}', throttle_duration_sec=1.0)
            return
        self.targets[ts.key] = ts
        while len(self.targets) > 64:
            self.targets.popitem(last=False)
        self.last_target = ts
        if self.pending is not None and self.pending.key == ts.key:
            self._answer(self.pending, ts)

    def _on_target_timeout(self) -> None:
        if self.pending is not None:
            self._answer(self.pending, self.last_target)

    def _sample(self, msg: RobotState) -> RobotSample | None:
        """The state as a core sample; a malformed one is answered with zero effort."""
        try:
            sample = convert.robot_sample(msg, self.names)
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'robot_state rejected: {exc}', throttle_duration_sec=1.0)
            key, tick = convert.stamp_key(msg.header.stamp), int(msg.tick)
            self._publish(key, tick, np.zeros(self.n))
            self._status(key, tick, None, None, fault_reason=f'robot_state rejected: {exc}',
                         force=True)
            return None
        self.frame_id = msg.header.frame_id
        return sample

    def answer_direct(self, msg: RobotState) -> EffortCommand:
        """In-process: the command for ``msg`` now, with the target of its stamp if it is
        in, else the newest target (a driver in lock-step waits for it before asking)."""
        sample = self._sample(msg)
        effort = np.zeros(self.n)
        if sample is not None:
            target = self.targets.get(sample.key)
            effort = self._answer(sample, target if target is not None else self.last_target)
        return convert.effort_command(msg, self.names, effort, self.controller_name,
                                      self.runtime.state, self.runtime.sup_mode)

    def _on_state(self, msg: RobotState) -> None:
        if self.pending is not None:  # the next tick came first: answer the old one now
            self._answer(self.pending, self.last_target)
        sample = self._sample(msg)
        if sample is None:
            return
        target = self.targets.get(sample.key)
        if target is not None or not self.trajectory_present:
            self._answer(sample, target if target is not None else self.last_target)
        else:
            self.pending = sample
            self.wait_timer.reset()

    # -- one tick -------------------------------------------------------------------------

    def _answer(self, sample: RobotSample, target: TargetSample | None) -> np.ndarray:
        """The command answering ``sample`` (published) and its effort."""
        self.pending = None
        self.wait_timer.cancel()
        res = self.runtime.step(sample, target)
        if res.target_ignored:
            self.rejected += 1
            self.get_logger().warning(f'target ignored: {res.target_ignored}',
                                      throttle_duration_sec=1.0)
        if res.new_fault:
            self.get_logger().error(f'controller fault, commanding zero effort: '
                                    f'{res.new_fault}')
        self._publish(sample.key, sample.tick, res.effort)
        self._status(sample.key, sample.tick, res.inp, res.policy, force=res.policy is None)
        return res.effort

    answer_sample = _answer   # in-process (the station process): sample, target

    def _publish(self, key: tuple[int, int], tick: int, effort: np.ndarray) -> None:
        rt = self.runtime
        self.cmd_pub.publish(self.commands.data(key, self.frame_id, tick, effort,
                                                int(rt.state), int(rt.sup_mode)))
        self.last_answered = (key, tick)

    def _status(self, key: tuple[int, int], tick: int, inp: Any, result: Any,
                fault_reason: str = '', force: bool = False) -> None:
        t = key[0] + 1e-9 * key[1]
        if not force and t - self.last_status_t < 1.0 / self.status_rate - 1e-9:
            return
        self.last_status_t = t
        n = inp.position.size if inp is not None else self.n
        error = (inp.target_position - inp.position) if inp is not None else np.zeros(n)
        out = result.controller_output if result is not None else None
        reference = out.reference if out is not None else (
            inp.target_position if inp is not None else np.zeros(n))
        assistance = result.assistance if result is not None else np.zeros(self.n)
        params = dict(out.parameters) if out is not None else {}
        if result is not None:
            params['pd_weight'] = result.pd_weight
        params['rejected'] = float(self.rejected)
        names = list(self.names) if inp is None or n == self.n else [
            f'task{i}' for i in range(n)]
        rt = self.runtime
        self.status_pub.publish(convert.controller_status(
            convert.key_to_stamp(key), tick, self.controller_name, rt.state, rt.sup_mode, names,
            error, reference, assistance, params, bool(result.saturated) if result else False,
            rt.fault, rt.fault_reason or fault_reason, rt.compute_time))

    def shutdown(self) -> None:
        """One zero-effort command for the last tick seen, then save the adaptation."""
        if self.last_answered is not None:
            key, tick = self.last_answered
            try:
                self.cmd_pub.publish(self.commands.data(
                    key, self.frame_id, tick, np.zeros(self.n), int(State.IDLE),
                    int(self.runtime.sup_mode)))
            except Exception as exc:  # noqa: BLE001 - context may already be gone
                print(f'controller: zero-effort command on shutdown failed: {exc}',
                      file=sys.stderr)
        self.save_state()


def _on_shutdown(node: Node) -> None:
    if isinstance(node, ControllerNode):
        node.shutdown()


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args=args, on_shutdown=_on_shutdown)


if __name__ == '__main__':
    sys.exit(main())
