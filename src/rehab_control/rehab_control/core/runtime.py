"""The controller runtime: one seed controller stepped under the supervisor's modes (ROS-free).

What the controller node does for every robot state, as a core that the node, the station
process and offline runs share: pair the state with its target, the control period (the
stamp difference, clamped), the blocked-note window of the note game, the mode policy of
:mod:`rehab_control.core.modes` around the controller's ``step`` (what the effort is made
of in each supervisor state and mode), the output checks (a non-finite output or state is a
fault: zero effort until the supervisor's reset), the task-space mapping tau = J^T F and
the saturation at the robot's effort limits.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rehab_control.core.base import ControlInput, Controller, FloatArray
from rehab_control.core.modes import (
    ModePolicy,
    PolicyOutput,
    action_for,
    notify_applied,
    prepare_resume,
    select_reference,
)
from rehab_control.core.samples import (
    SPACE_TASK,
    RobotSample,
    SampleError,
    TargetSample,
    control_input,
)
from rehab_control.core.supervisor import Mode, State
from rehab_sim.core.kinematics import task_effort_to_joints

__all__ = ['BlockedNote', 'ControllerRuntime', 'RuntimeResult']

#: A state more than this many nominal periods after the previous one starts a new control
#: period of one nominal length (a pause or a reset, not a tick to integrate over).
MAX_DT_PERIODS = 5.0


@dataclass(frozen=True)
class BlockedNote:
    """A note of the game as the controller needs it: its robot time (s), hold (s) and
    whether it is blocked (the robot holds the finger, seed 003 ch. 2)."""

    time: float
    hold: float
    blocked: bool


@dataclass(frozen=True)
class RuntimeResult:
    """One tick: the ``effort`` to command (N*m | N per joint, saturated), the supervisor
    ``state`` obeyed (FAULT while faulted), the controller input, the mode policy's output
    (None after a fault), why a target was ignored ('' = it was not) and the reason of a
    fault raised on this tick ('' = none)."""

    effort: FloatArray
    state: State
    inp: ControlInput
    policy: PolicyOutput | None
    target_ignored: str = ''
    new_fault: str = ''


class ControllerRuntime:
    """Steps ``controller`` for each state, obeying the supervisor (see the module doc).

    ``timer`` measures the controller's compute time (s); it is passed in so that the
    core reads no clock itself (the node passes ``time.perf_counter``).
    """

    def __init__(self, controller: Controller[Any], name: str, policy: ModePolicy,
                 robot: str, effort_limit: Sequence[float], control_rate: float,
                 timer: Callable[[], float], blocked_lead: float = 0.5,
                 blocked_lag: float = 0.5) -> None:
        self.controller = controller
        self.name = name
        self.policy = policy
        self.robot = robot
        self.limit = np.asarray(effort_limit, dtype=float)
        self.n = self.limit.size
        self.nominal_dt = 1.0 / float(control_rate)
        self.timer = timer
        self.blocked_lead = float(blocked_lead)
        self.blocked_lag = float(blocked_lag)
        self.sup_state = State.IDLE
        self.sup_mode = Mode.ACTIVE_ASSIST
        self.fault = False
        self.fault_reason = ''
        self.blocked = False
        self.notes: list[BlockedNote] = []
        self.last_t: float | None = None
        self.compute_time = 0.0

    @property
    def state(self) -> State:
        """The state the controller obeys (FAULT while faulted)."""
        return State.FAULT if self.fault else self.sup_state

    def set_supervisor(self, state: State, mode: Mode) -> bool:
        """Follow the supervisor; True when this cleared a fault (IDLE after a reset)."""
        self.sup_state, self.sup_mode = state, mode
        if state is State.IDLE and self.fault:
            self.fault = False
            self.fault_reason = ''
            return True
        return False

    def set_fault(self, reason: str) -> bool:
        """Latch a fault (zero effort until the supervisor resets); True if it is new."""
        new = not self.fault
        self.fault = True
        self.fault_reason = reason
        return new

    def dt(self, t: float) -> float:
        """The control period ending at robot time ``t``: the stamp difference, or the
        nominal period for the first tick, a time step backwards or a gap over
        ``MAX_DT_PERIODS`` periods."""
        nominal = self.nominal_dt
        if self.last_t is None:
            return nominal
        dt = t - self.last_t
        return dt if 0.0 < dt <= MAX_DT_PERIODS * nominal else nominal

    def blocked_active(self, t: float) -> bool:
        return any(n.blocked and n.time - self.blocked_lead <= t <= n.time + n.hold
                   + self.blocked_lag for n in self.notes)

    def step(self, sample: RobotSample, target: TargetSample | None) -> RuntimeResult:
        """The command for ``sample`` with ``target`` (None: hold the current position).

        Robot time must not go back: a state older than the previous one is a fault (zero
        effort until the supervisor's reset), never a command computed from it."""
        ignored = ''
        if self.last_t is not None and sample.t < self.last_t - 1e-9:
            reason = (f'robot time went back from {self.last_t:.6f} s to {sample.t:.6f} s '
                      '(a reset or a clock step during a session)')
            new = self.set_fault(reason)
            self.last_t = sample.t
            inp = control_input(sample, None)
            self.policy.step(sample.t, State.FAULT, self.sup_mode, inp, lambda: None)
            return RuntimeResult(np.zeros(self.n), State.FAULT, inp, None, '',
                                 reason if new else '')
        try:
            inp = control_input(sample, target)
            task_space = target is not None and target.space == SPACE_TASK
        except SampleError as exc:
            ignored = str(exc)
            inp = control_input(sample, None)
            task_space = False
        dt = self.dt(sample.t)
        self.last_t = sample.t
        blocked = self.blocked_active(sample.t)
        if blocked != self.blocked:
            self.blocked = blocked
            self.controller.set_blocked(blocked)
        state = self.state
        controller = self.controller
        policy = self.policy

        def controller_step() -> Any:
            if not policy.controller_was_stepped:
                prepare_resume(controller)
            select_reference(controller, action_for(state, self.sup_mode))
            t0 = self.timer()
            out = controller.step(inp, dt)
            self.compute_time = self.timer() - t0
            return out

        try:
            if not (np.isfinite(sample.position).all() and np.isfinite(sample.velocity).all()):
                raise FloatingPointError('non-finite robot state (position or velocity)')
            result = policy.step(sample.t, state, self.sup_mode, inp, controller_step)
            out = result.controller_output
            if out is not None:
                values = [out.effort, out.assistance, out.reference,
                          np.asarray(list(out.parameters.values()), dtype=float)]
                if not all(np.isfinite(v).all() for v in values):
                    raise FloatingPointError('non-finite controller output or state')
            effort = result.effort
            if task_space:
                # The controller worked in task space: its effort is a force at the task
                # point, applied through the joints as tau = J^T F.
                effort = task_effort_to_joints(self.robot, sample.position,
                                               sample.task_position, effort)
            if not np.isfinite(effort).all():
                raise FloatingPointError('non-finite joint effort')
        except Exception as exc:  # noqa: BLE001 - any core failure means zero torque
            reason = f'{self.name} failed: {type(exc).__name__}: {exc}'
            new = self.set_fault(reason)
            policy.step(sample.t, State.FAULT, self.sup_mode, inp, controller_step)
            return RuntimeResult(np.zeros(self.n), State.FAULT, inp, None, ignored,
                                 reason if new else '')
        if result.stepped:
            notify_applied(controller, result.effort)
        effort = np.clip(effort, -self.limit, self.limit)
        return RuntimeResult(effort, state, inp, result, ignored)
