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
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_srvs.srv import Trigger

from rehab_control import convert
from rehab_control.core.base import Controller
from rehab_control.core.modes import (
    ModeConfig,
    ModePolicy,
    action_for,
    notify_applied,
    prepare_resume,
    select_reference,
)
from rehab_control.core.registry import CONTROLLERS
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
from rehab_sim.core.kinematics import task_effort_to_joints
from rehab_sim.ros_util import LiveConfig, StartupError, declare_config, run_node

STATE_FILE_VERSION = 1


class ControllerNode(Node):
    """Thin shell: messages -> ControlInput -> mode policy + core controller -> command."""

    def __init__(self, direct: bool = False, **node_kwargs: Any) -> None:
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
        config = declare_config(self, self.cls.config_type, 'gains.', defaults)
        try:
            self._check_gains(config)
            self.controller: Controller[Any] = self.cls(config, self.n)
        except (ConfigError, ValueError) as exc:
            raise StartupError(f'{name}: invalid configuration: {exc}') from exc
        mode_config = declare_config(self, ModeConfig, 'modes.')
        prismatic = [j.kind == 'prismatic' for j in self.spec.joints]
        try:
            self.policy = ModePolicy(mode_config, self.limit.tolist(), prismatic)
        except ValueError as exc:
            raise StartupError(f'modes: {exc}') from exc
        self._prismatic = prismatic
        self.gains = LiveConfig(self, self.cls.config_type, config, self._apply_gains, 'gains.')
        self.modes = LiveConfig(self, ModeConfig, mode_config, self._apply_modes, 'modes.')
        self.add_on_set_parameters_callback(self._refuse_frozen)
        self._load_state()

        self.sup_state = State.IDLE
        self.sup_mode = Mode.ACTIVE_ASSIST
        self.fault = False
        self.fault_reason = ''
        self.rejected = 0
        self.blocked = False
        self.notes: list[Any] = []
        self.targets: OrderedDict[tuple[int, int], convert.TargetSample] = OrderedDict()
        self.last_target: convert.TargetSample | None = None
        self.pending: tuple[RobotState, convert.RobotSample] | None = None
        self.last_t: float | None = None
        self.last_msg: RobotState | None = None
        self.last_status_t = -math.inf
        self.trajectory_present = False
        self.compute_time = 0.0

        qos = contract.control_qos()
        self.cmd_pub = self.create_publisher(EffortCommand, contract.EFFORT_COMMAND, qos)
        self.status_pub = self.create_publisher(ControllerStatus, contract.CONTROLLER_STATUS,
                                                contract.status_qos())
        self.last_command: EffortCommand | None = None
        if not direct:
            # Newest state only: never a backlog of states too old to answer.
            self.create_subscription(RobotState, contract.ROBOT_STATE, self._on_state,
                                     contract.latest_state_qos())
            self.create_subscription(Target, contract.TARGET, self.on_target, qos)
        self.create_subscription(SessionState, contract.SUPERVISOR_STATE, self._on_supervisor,
                                 contract.latched_qos())
        self.create_subscription(NoteResult, contract.NOTE_RESULT, self._on_note_result,
                                 contract.status_qos())
        self.create_subscription(NoteArray, contract.NOTES, self._on_notes,
                                 contract.status_qos())
        self.create_service(Trigger, 'reset_adaptation', self._on_reset_adaptation)
        wall = steady_clock()
        self.wait_timer = self.create_timer(self.target_timeout, self._on_target_timeout,
                                            clock=wall, autostart=False)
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
            new = self.cls(config, self.n)
        except ConfigError as exc:
            raise ValueError(str(exc)) from exc
        try:
            new.set_state(self.controller.get_state())
        except (ConfigError, ValueError) as exc:
            self.get_logger().warning(f'adaptation state not carried to the new gains: {exc}')
        self.controller = new
        self.policy.mark_discontinuity()

    def _apply_modes(self, config: ModeConfig) -> None:
        self.policy.configure(config, self._prismatic)

    def _refuse_frozen(self, params: list[Any]) -> SetParametersResult:
        for p in params:
            if p.name in ('robot', 'controller', 'state_file'):
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} cannot change while running')
        return SetParametersResult(successful=True)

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

    def _on_supervisor(self, msg: SessionState) -> None:
        try:
            state, mode = State(msg.state), Mode(msg.mode)
        except ValueError:
            self.rejected += 1
            self.get_logger().warning(f'supervisor/state with unknown state {msg.state} or '
                                      f'mode {msg.mode} rejected')
            return
        if state is self.sup_state and mode is self.sup_mode:
            return
        previous = self.sup_state
        self.sup_state, self.sup_mode = state, mode
        if state is State.IDLE and self.fault:
            self.fault = False
            self.fault_reason = ''
            self.get_logger().info('controller fault cleared by the supervisor reset')
        if state is State.DONE and previous is not State.DONE:
            self.save_state()

    def _on_notes(self, msg: NoteArray) -> None:
        self.notes = list(msg.notes)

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
        if self.pending is not None and self.pending[1].key == ts.key:
            self._answer(*self.pending, ts)

    def _on_target_timeout(self) -> None:
        if self.pending is not None:
            self._answer(*self.pending, self.last_target)

    def _sample(self, msg: RobotState) -> convert.RobotSample | None:
        """The state as a core sample; a malformed one is answered with zero effort."""
        try:
            return convert.robot_sample(msg, self.names)
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'robot_state rejected: {exc}', throttle_duration_sec=1.0)
            self._publish(msg, np.zeros(self.n))
            self._status(msg, None, None, fault_reason=f'robot_state rejected: {exc}',
                         force=True)
            return None

    def answer_direct(self, msg: RobotState) -> EffortCommand:
        """In-process: the command for ``msg`` now, with the target of its stamp if it is
        in, else the newest target (a driver in lock-step waits for it before asking)."""
        sample = self._sample(msg)
        if sample is not None:
            target = self.targets.get(sample.key)
            self._answer(msg, sample, target if target is not None else self.last_target)
        assert self.last_command is not None
        return self.last_command

    def _on_state(self, msg: RobotState) -> None:
        if self.pending is not None:  # the next tick came first: answer the old one now
            self._answer(*self.pending, self.last_target)
        sample = self._sample(msg)
        if sample is None:
            return
        target = self.targets.get(sample.key)
        if target is not None or not self.trajectory_present:
            self._answer(msg, sample, target if target is not None else self.last_target)
        else:
            self.pending = (msg, sample)
            self.wait_timer.reset()

    # -- one tick -------------------------------------------------------------------------

    def _dt(self, t: float) -> float:
        nominal = 1.0 / float(self.spec.control_rate)
        if self.last_t is None:
            return nominal
        dt = t - self.last_t
        return dt if 0.0 < dt <= 5.0 * nominal else nominal

    def _blocked_active(self, t: float) -> bool:
        return any(n.blocked and n.time - self.blocked_lead <= t <= n.time + n.hold
                   + self.blocked_lag for n in self.notes)

    def _answer(self, msg: RobotState, sample: convert.RobotSample,
                target: convert.TargetSample | None) -> None:
        self.pending = None
        self.wait_timer.cancel()
        try:
            inp = convert.control_input(sample, target)
            task_space = target is not None and target.space == Target.SPACE_TASK
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'target ignored: {exc}', throttle_duration_sec=1.0)
            inp = convert.control_input(sample, None)
            task_space = False
        dt = self._dt(sample.t)
        self.last_t = sample.t
        blocked = self._blocked_active(sample.t)
        if blocked != self.blocked:
            self.blocked = blocked
            self.controller.set_blocked(blocked)
        state = State.FAULT if self.fault else self.sup_state
        controller = self.controller

        def step() -> Any:
            if not self.policy.controller_was_stepped:
                prepare_resume(controller)
            select_reference(controller, action_for(state, self.sup_mode))
            t0 = time.perf_counter()
            out = controller.step(inp, dt)
            self.compute_time = time.perf_counter() - t0
            return out

        try:
            result = self.policy.step(sample.t, state, self.sup_mode, inp, step)
            out = result.controller_output
            if out is not None:
                values = [out.effort, out.assistance, out.reference,
                          np.asarray(list(out.parameters.values()), dtype=float)]
                if not all(np.all(np.isfinite(v)) for v in values) or (
                        out.saturated and not np.all(np.isfinite(out.effort))):
                    raise FloatingPointError('non-finite controller output or state')
        except Exception as exc:  # noqa: BLE001 - any core failure means zero torque
            self._set_fault(f'{self.controller_name} failed: {type(exc).__name__}: {exc}')
            self.policy.step(sample.t, State.FAULT, self.sup_mode, inp, step)
            self._publish(msg, np.zeros(self.n))
            self._status(msg, inp, None, force=True)
            return
        if result.stepped:
            notify_applied(controller, result.effort)
        effort = result.effort
        if task_space:
            # The controller worked in task space: its effort is a force at the task point,
            # applied through the joints as tau = J^T F.
            effort = task_effort_to_joints(self.spec.name, sample.position,
                                           sample.task_position, effort)
        effort = np.clip(effort, -self.limit, self.limit)
        self._publish(msg, effort)
        self._status(msg, inp, result)

    def _set_fault(self, reason: str) -> None:
        if not self.fault:
            self.get_logger().error(f'controller fault, commanding zero effort: {reason}')
        self.fault = True
        self.fault_reason = reason

    def _publish(self, msg: RobotState, effort: np.ndarray) -> None:
        state = State.FAULT if self.fault else self.sup_state
        command = convert.effort_command(msg, self.names, effort, self.controller_name, state,
                                         self.sup_mode)
        self.cmd_pub.publish(command)
        self.last_command = command
        self.last_msg = msg

    def _status(self, msg: RobotState, inp: Any, result: Any, fault_reason: str = '',
                force: bool = False) -> None:
        t = convert.stamp_to_sec(msg.header.stamp)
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
        self.status_pub.publish(convert.controller_status(
            msg.header.stamp, msg.tick, self.controller_name,
            State.FAULT if self.fault else self.sup_state, self.sup_mode, names, error,
            reference, assistance, params, bool(result.saturated) if result else False,
            self.fault, self.fault_reason or fault_reason, self.compute_time))

    def shutdown(self) -> None:
        """One zero-effort command for the last tick seen, then save the adaptation."""
        if self.last_msg is not None:
            try:
                self.cmd_pub.publish(convert.effort_command(
                    self.last_msg, self.names, np.zeros(self.n), self.controller_name,
                    State.IDLE, self.sup_mode))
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
