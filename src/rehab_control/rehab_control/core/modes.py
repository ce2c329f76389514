"""Mode policy: what the controller node commands in each supervisor state and mode (ROS-free).

======================  =====================================================================
state / mode            effort
======================  =====================================================================
IDLE, INITIALIZING,     zero (transparent); a non-zero effort present at the transition
READY, DONE             decays to zero over ``blend_time`` (bumpless)
ESTOP, FAULT            zero at once: safety beats smoothness, the driver's damping takes over
PAUSED                  PD position hold on the target (the trajectory holds it) - the seed
                        controller is not stepped
RUNNING + PASSIVE       seed controller + PD position loop at full weight (seed 002 mode 0:
                        the robot moves the passive limb, "stiff assistance")
RUNNING + ACTIVE_ASSIST the seed controller as configured (it assists as needed itself)
RUNNING + RESISTIVE     seed controller + viscous resistance ``-B_res q'``
                        (admittance_dob switches to its pure admittance reference: the
                        robot moves only as the subject pushes against M_d, B_d, K_d -
                        the seed's resistive-assisted mode; see :func:`select_reference`)
ASSISTING               seed controller + PD position loop weighted by the blend ``w``
                        ramping 0 -> 1 over ``blend_time`` (and 1 -> 0 when it ends)
======================  =====================================================================

Bumpless transfer: whenever the composition changes (state, mode, or the controller's gains
are replaced), the step between the effort applied on the previous tick and the new
composition's effort is carried as an offset that decays linearly to zero over
``blend_time``; so no transition except into ESTOP/FAULT produces an effort step larger
than what the continuous parts change in one tick.

Adapters (the core controllers have no "applied effort" input): :func:`notify_applied`
tells admittance_dob's Kalman disturbance estimator the effort actually applied (otherwise
it would estimate the added PD assistance as a disturbance and cancel it),
:func:`select_reference` puts admittance_dob in its resistive (pure admittance) reference in
RESIST and back on the target otherwise, and
:func:`prepare_resume` re-initialises that estimator at the measured state when the
controller is stepped again after ticks in which it was not.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rehab_control.core.base import ControlInput, FloatArray
from rehab_control.core.supervisor import Mode, Ramp, State

__all__ = [
    'Action',
    'ModeConfig',
    'ModePolicy',
    'PolicyOutput',
    'action_for',
    'default_pd_gains',
    'notify_applied',
    'prepare_resume',
    'select_reference',
]

INF = math.inf


class Action(enum.Enum):
    """How the effort is composed."""

    OFF = 'off'                    # zero now (ESTOP, FAULT)
    ZERO = 'zero'                  # zero, reached bumplessly
    HOLD = 'hold'                  # PD on the target only
    PASSIVE = 'passive'            # controller + PD (weight 1)
    ASSIST_AS_NEEDED = 'active'    # controller (+ decaying PD after an assistance)
    RESIST = 'resist'              # controller - B_res q' (+ decaying PD)
    ASSISTING = 'assisting'        # controller + w PD


_ZERO_STATES = frozenset({State.IDLE, State.INITIALIZING, State.READY, State.DONE})


def action_for(state: State, mode: Mode) -> Action:
    """The composition for a supervisor state and mode (module table)."""
    if state in (State.ESTOP, State.FAULT):
        return Action.OFF
    if state in _ZERO_STATES:
        return Action.ZERO
    if state is State.PAUSED:
        return Action.HOLD
    if state is State.ASSISTING:
        return Action.ASSISTING
    if mode is Mode.PASSIVE:
        return Action.PASSIVE
    if mode is Mode.RESISTIVE:
        return Action.RESIST
    return Action.ASSIST_AS_NEEDED


_STEPS_CONTROLLER = frozenset({Action.PASSIVE, Action.ASSIST_AS_NEEDED, Action.RESIST,
                               Action.ASSISTING})
_PD_GOAL = {Action.HOLD: 1.0, Action.PASSIVE: 1.0, Action.ASSISTING: 1.0}


@dataclass(frozen=True)
class ModeConfig:
    """Parameters of the mode policy (per-joint tuples; empty = derived from the robot)."""

    pd_kp: tuple[float, ...] = field(default=(), metadata={
        'description': 'assistive PD stiffness; empty = effort_limit / assist_error',
        'unit': 'N*m/rad | N/m', 'range': (0.0, INF)})
    pd_kd: tuple[float, ...] = field(default=(), metadata={
        'description': 'assistive PD damping; empty = pd_kp * damping_time',
        'unit': 'N*m*s/rad | N*s/m', 'range': (0.0, INF)})
    assist_error: tuple[float, ...] = field(default=(), metadata={
        'description': 'error at which the derived PD reaches the effort limit; empty = '
                       '0.2 rad (revolute) / 0.02 m (prismatic)',
        'unit': 'rad | m', 'range': (1e-6, INF)})
    damping_time: float = field(default=0.05, metadata={
        'description': 'derived pd_kd = pd_kp * damping_time', 'unit': 's',
        'range': (0.0, 10.0)})
    resistive_damping: tuple[float, ...] = field(default=(0.0,), metadata={
        'description': 'viscous resistance B_res added in RESISTIVE mode',
        'unit': 'N*m*s/rad | N*s/m', 'range': (0.0, INF)})
    blend_time: float = field(default=0.5, metadata={
        'description': 'bumpless transfer and assistance blend time', 'unit': 's',
        'range': (0.0, 10.0)})


def _per_joint(value: Sequence[float], n: int, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.size != n:
        raise ValueError(f'{name}: expected 1 or {n} values, got {arr.size}')
    return arr.copy()


def default_pd_gains(config: ModeConfig, effort_limit: FloatArray,
                     prismatic: Sequence[bool]) -> tuple[FloatArray, FloatArray]:
    """PD gains of the assistive position loop: given ones, or full effort at assist_error."""
    n = int(effort_limit.size)
    if config.assist_error:
        err = _per_joint(config.assist_error, n, 'assist_error')
    else:
        err = np.array([0.02 if p else 0.2 for p in prismatic], dtype=float)
    kp = (_per_joint(config.pd_kp, n, 'pd_kp') if config.pd_kp
          else np.asarray(effort_limit, dtype=float) / err)
    kd = _per_joint(config.pd_kd, n, 'pd_kd') if config.pd_kd else kp * config.damping_time
    return kp, kd


@dataclass
class PolicyOutput:
    """One tick of the policy: the effort to command and how it was made."""

    effort: FloatArray          # final, saturated at the robot's effort limit
    assistance: FloatArray      # the controller's assistance + the PD part applied
    pd_weight: float            # weight of the PD position loop (the blend)
    action: Action
    stepped: bool               # whether the seed controller was stepped
    saturated: bool
    controller_output: Any = None  # the core's ControlOutput when stepped


class ModePolicy:
    """Compose the commanded effort per state/mode with bumpless transfer (module table)."""

    def __init__(self, config: ModeConfig, effort_limit: Sequence[float],
                 prismatic: Sequence[bool] | None = None) -> None:
        self.limit = np.asarray(effort_limit, dtype=float).copy()
        self.n = int(self.limit.size)
        self.pd_weight: Ramp = Ramp(config.blend_time)
        self.configure(config, prismatic if prismatic is not None else [False] * self.n)
        self.action = Action.ZERO
        self.last_effort = np.zeros(self.n)
        self._offset = np.zeros(self.n)
        self._offset_t0 = 0.0
        self._was_stepped = False
        self.discontinuity_pending = False

    def configure(self, config: ModeConfig, prismatic: Sequence[bool]) -> None:
        self.config = config
        self.prismatic = list(prismatic)
        self.kp, self.kd = default_pd_gains(config, self.limit, self.prismatic)
        self.b_res = _per_joint(config.resistive_damping, self.n, 'resistive_damping')
        self.pd_weight.duration = float(config.blend_time)
        self.discontinuity_pending = True

    def mark_discontinuity(self) -> None:
        """The next tick's composition may jump (e.g. new gains): transfer bumplessly."""
        self.discontinuity_pending = True

    def pd_effort(self, inp: ControlInput) -> FloatArray:
        e = inp.target_position - inp.position
        e_dot = inp.target_velocity - inp.velocity
        pd: FloatArray = self.kp * e + self.kd * e_dot
        return pd

    def step(self, t: float, state: State, mode: Mode, inp: ControlInput,
             controller_step: Callable[[], Any]) -> PolicyOutput:
        """Compose the effort at session time ``t``.

        ``controller_step()`` runs the seed controller for this tick and returns its
        ControlOutput; it is called only when the composition uses the controller.
        """
        action = action_for(state, mode)
        if action is Action.OFF:
            self.action = action
            self._offset = np.zeros(self.n)
            self.pd_weight.jump(0.0)
            self.last_effort = np.zeros(self.n)
            self._was_stepped = False
            return PolicyOutput(np.zeros(self.n), np.zeros(self.n), 0.0, action, False, False)
        self.pd_weight.set_goal(_PD_GOAL.get(action, 0.0), t)
        w = self.pd_weight.value(t)
        raw = np.zeros(self.n)
        assist = np.zeros(self.n)
        out = None
        stepped = action in _STEPS_CONTROLLER
        if stepped:
            out = controller_step()
            raw = raw + np.asarray(out.effort, dtype=float)
            assist = assist + np.asarray(out.assistance, dtype=float)
        if action is Action.RESIST:
            raw = raw - self.b_res * inp.velocity
        if w > 0.0:
            pd = w * self.pd_effort(inp)
            raw = raw + pd
            assist = assist + pd
        if action is not self.action or self.discontinuity_pending:
            self._offset = self.last_effort - np.clip(raw, -self.limit, self.limit)
            self._offset_t0 = t
            self.discontinuity_pending = False
        self.action = action
        decay = 0.0
        if self.config.blend_time > 0.0:
            # Clamped: robot time that went back (a reset, a clock step) must never scale
            # the held offset up (it gave the full effort limit in a zero-effort state).
            decay = min(1.0, max(0.0, 1.0 - (t - self._offset_t0) / self.config.blend_time))
        total = raw + self._offset * decay
        if decay == 0.0:
            self._offset = np.zeros(self.n)
        finite = np.isfinite(total)
        safe = np.where(finite, total, 0.0)
        effort = np.clip(safe, -self.limit, self.limit)
        saturated = bool(np.any(effort != safe) or not np.all(finite))
        self.last_effort = effort
        self._was_stepped = stepped
        return PolicyOutput(effort, np.clip(assist, -self.limit, self.limit), w, action,
                            stepped, saturated, out)

    @property
    def controller_was_stepped(self) -> bool:
        return self._was_stepped


def notify_applied(controller: Any, effort: FloatArray) -> None:
    """Tell a controller the effort actually applied on this tick (adapter).

    admittance_dob's Kalman estimator propagates with the current it believes was
    commanded (``u_prev``); with added PD assistance or a bumpless offset the applied
    current differs, and the estimator would otherwise learn the difference as a
    disturbance and cancel the assistance.
    """
    if getattr(controller, 'name', '') == 'admittance_dob':
        ktr = np.asarray(controller.ktr, dtype=float)
        lim = np.asarray(controller.current_limit, dtype=float)
        controller.u_prev = np.clip(np.asarray(effort, dtype=float) / ktr, -lim, lim)


def prepare_resume(controller: Any) -> None:
    """Called before a controller is stepped again after ticks without stepping (adapter).

    admittance_dob re-initialises its estimator at the measured state on the next step
    (its own start-up rule), so a stale estimate from before the pause is not used.
    """
    if getattr(controller, 'name', '') == 'admittance_dob':
        controller.u_prev = np.zeros(controller.n)
        controller._started = False  # noqa: SLF001 - adapter, see docstring


def select_reference(controller: Any, action: Action) -> None:
    """Give admittance_dob the reference of the composition (adapter).

    RESIST: the pure admittance response (seed 002 resistive-assisted mode: the subject
    drives the robot through M_d, B_d); every other composition: the target + admittance
    offset, which includes the seed's position-control assistance (ASSISTING).
    """
    setter = getattr(controller, 'set_resistive', None)
    if callable(setter):
        setter(action is Action.RESIST)
