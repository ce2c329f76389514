"""Hybrid high-level supervisor of a therapy session (seed 002 section 3.4.2; SPEC 2.3).

A pure, table-driven state machine. Time comes in as arguments (the robot_state stamp for
session logic, a monotonic wall time for the staleness watchdogs); nothing here reads a
clock, logs or holds module-level state.

States (values equal ``rehab_interfaces/SessionState.STATE_*``)::

    IDLE -> INITIALIZING -> READY -> RUNNING{PASSIVE | ACTIVE_ASSIST | RESISTIVE}
    RUNNING <-> ASSISTING, RUNNING/ASSISTING <-> PAUSED, -> DONE, any -> ESTOP | FAULT

The seed's deviation check (modes 1 and 2): every ``check_period`` (2 s) of session time
the deviation ``max_j |target_j - position_j|`` is compared against ``epsilon`` (1.5 deg);
``>= epsilon`` enters ASSISTING (position control) and counts one assistance. While
ASSISTING the deviation is checked on every tick (the seed: "until subject's movement is in
desired motion range"); once it is ``< epsilon`` and the assistance has lasted at least
``min_assist_time`` (so the blend has finished ramping in and the loop does not chatter at
the threshold), the supervisor returns to the state that was active before (RUNNING in the
same mode) and the next periodic check is one ``check_period`` later.

Every transition, accepted or refused, is a :class:`Transition` carrying its reason.
ESTOP is latched: only :attr:`Event.RESET` with the robot at rest leaves it.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_control.core.patient_limits import PatientLimits

FloatArray = NDArray[np.float64]

__all__ = [
    'ACTIVE_STATES',
    'DEVIATION_MODES',
    'Event',
    'LimitSpec',
    'Mode',
    'Ramp',
    'State',
    'Supervisor',
    'SupervisorConfig',
    'TRANSITIONS',
    'Transition',
    'Watchdog',
    'check_finite',
    'check_interaction',
    'check_limits',
    'deviation',
    'robot_at_rest',
]


class State(enum.IntEnum):
    """Supervisor states; values equal SessionState.STATE_*."""

    IDLE = 0
    INITIALIZING = 1
    READY = 2
    RUNNING = 3
    ASSISTING = 4
    PAUSED = 5
    ESTOP = 6
    DONE = 7
    FAULT = 8


class Mode(enum.IntEnum):
    """Therapy modes; values equal SessionState.MODE_* (seed 002 mode = 0, 1, 2)."""

    PASSIVE = 0
    ACTIVE_ASSIST = 1
    RESISTIVE = 2


class Event(enum.Enum):
    """Everything that can move the supervisor (requests and detected conditions)."""

    INITIALIZE = 'initialize'        # robot data flowing: record start position
    INITIALIZED = 'initialized'      # robot at rest, inside its limits, controller present
    START = 'start'                  # start_session: READY -> RUNNING in a mode
    SET_MODE = 'set_mode'            # therapist changes the mode
    DEVIATION = 'deviation'          # periodic check: deviation >= epsilon
    RECOVERED = 'recovered'          # assisting: deviation back below epsilon
    PAUSE = 'pause'
    RESUME = 'resume'
    STOP = 'stop'                    # stop_session
    FINISH = 'finish'                # the exercise's trajectory ended
    ESTOP = 'estop'                  # button, limit violation, stale data, node lost
    FAULT = 'fault'                  # driver fault / unrecoverable condition
    RESET = 'reset'                  # explicit reset (robot at rest) after ESTOP/FAULT/DONE


#: The whole transition table: (state, event) -> next state. Anything absent is refused.
TRANSITIONS: Mapping[tuple[State, Event], State] = {
    (State.IDLE, Event.INITIALIZE): State.INITIALIZING,
    (State.INITIALIZING, Event.INITIALIZED): State.READY,
    (State.READY, Event.START): State.RUNNING,
    (State.READY, Event.SET_MODE): State.READY,
    (State.RUNNING, Event.SET_MODE): State.RUNNING,
    (State.PAUSED, Event.SET_MODE): State.PAUSED,
    (State.RUNNING, Event.DEVIATION): State.ASSISTING,
    (State.ASSISTING, Event.RECOVERED): State.RUNNING,
    (State.RUNNING, Event.PAUSE): State.PAUSED,
    (State.ASSISTING, Event.PAUSE): State.PAUSED,
    (State.PAUSED, Event.RESUME): State.RUNNING,
    (State.RUNNING, Event.STOP): State.DONE,
    (State.ASSISTING, Event.STOP): State.DONE,
    (State.PAUSED, Event.STOP): State.DONE,
    (State.RUNNING, Event.FINISH): State.DONE,
    (State.ASSISTING, Event.FINISH): State.DONE,
    **{(s, Event.ESTOP): State.ESTOP for s in State if s not in (State.ESTOP, State.FAULT)},
    **{(s, Event.FAULT): State.FAULT for s in State if s is not State.FAULT},
    (State.ESTOP, Event.RESET): State.IDLE,
    (State.FAULT, Event.RESET): State.IDLE,
    (State.DONE, Event.RESET): State.IDLE,
}

#: States in which an exercise is under way (the trajectory runs, the controller acts).
ACTIVE_STATES = frozenset({State.RUNNING, State.ASSISTING})
#: Modes in which the seed checks the deviation (active-assisted, resistive-assisted).
DEVIATION_MODES = frozenset({Mode.ACTIVE_ASSIST, Mode.RESISTIVE})


@dataclass(frozen=True)
class Transition:
    """Outcome of one event: accepted or refused, always with a reason."""

    accepted: bool
    event: Event
    source: State
    target: State
    reason: str
    t: float


@dataclass(frozen=True)
class SupervisorConfig:
    """Session-logic parameters (seed 002 values as defaults)."""

    check_period: float = field(default=2.0, metadata={
        'description': 'period of the deviation check in modes 1 and 2', 'unit': 's',
        'range': (0.001, 600.0)})
    epsilon: float = field(default=math.radians(1.5), metadata={
        'description': 'allowed deviation |target - position| (seed 002: 1.5 deg)',
        'unit': 'rad | m', 'range': (1e-6, 10.0)})
    blend_time: float = field(default=0.5, metadata={
        'description': 'ramp time of the assistive blend weight 0 -> 1 and back', 'unit': 's',
        'range': (0.0, 10.0)})
    min_assist_time: float = field(default=0.5, metadata={
        'description': 'shortest assistance before returning (>= blend_time avoids chatter)',
        'unit': 's', 'range': (0.0, 60.0)})
    rest_velocity: float = field(default=0.05, metadata={
        'description': 'max |joint velocity| counted as at rest (reset, ready)',
        'unit': 'rad/s | m/s', 'range': (1e-6, 10.0)})
    rom_lower: tuple[float, ...] = field(default=(), metadata={
        'description': "patient's range of motion, lower end per joint (the session's "
                       "trajectory.params rom_lower by default); empty = the robot's joint "
                       'limit. The position limit is this minus position_margin',
        'unit': 'rad | m'})
    rom_upper: tuple[float, ...] = field(default=(), metadata={
        'description': "patient's range of motion, upper end per joint; empty = the robot's "
                       'joint limit. The position limit is this plus position_margin',
        'unit': 'rad | m'})
    degraded_timeout: float = field(default=0.25, metadata={
        'description': 'longest run of robot time in a session during which every state '
                       "reports the driver's watchdog, a rejected command or a lock-step "
                       'miss before the e-stop (0 = never). Each such state is already a '
                       'holding stop, not a missed torque as in Franka FCI (which stops after '
                       '20 missed 1 ms packets); a run this long is a control loop that has '
                       'failed while commands may still arrive',
        'unit': 's', 'range': (0.0, 600.0)})

    def __post_init__(self) -> None:
        for f in ('check_period', 'epsilon', 'blend_time', 'min_assist_time', 'rest_velocity',
                  'degraded_timeout'):
            v = getattr(self, f)
            if not math.isfinite(v) or v < 0.0:
                raise ValueError(f'SupervisorConfig.{f} must be finite and >= 0, got {v}')


def _show_deg(value: float) -> str:
    return f'{math.degrees(value):.2f} deg'


def _show_mm(value: float) -> str:
    return f'{1000.0 * value:.1f} mm'


class Ramp:
    """A weight moving between 0 and 1 at the constant rate ``1 / duration`` (1/s).

    ``set_goal(goal, t)`` starts moving from the current value at ``t`` (a reversal part way
    takes proportionally less time); ``value(t)`` is the weight at ``t``; ``duration`` 0
    jumps. Used for SessionState.blend and by the controller node's mode policy, so both
    sides compute the same weight from the same law.
    """

    def __init__(self, duration: float, value: float = 0.0) -> None:
        if not duration >= 0.0:
            raise ValueError(f'ramp duration must be >= 0 s, got {duration}')
        self.duration = float(duration)
        self._from = float(value)
        self._goal = float(value)
        self._t0 = 0.0

    @property
    def goal(self) -> float:
        return self._goal

    def value(self, t: float) -> float:
        if self.duration <= 0.0 or self._from == self._goal:
            return self._goal
        step = max(t - self._t0, 0.0) / self.duration
        if self._goal > self._from:
            return min(self._goal, self._from + step)
        return max(self._goal, self._from - step)

    def set_goal(self, goal: float, t: float) -> None:
        if goal == self._goal:
            return
        self._from = self.value(t)
        self._goal = float(goal)
        self._t0 = float(t)

    def jump(self, value: float) -> None:
        self._from = self._goal = float(value)


def deviation(target: Sequence[float] | FloatArray, position: Sequence[float] | FloatArray
              ) -> float:
    """``max_j |target_j - position_j|`` (rad | m), the seed's deviation measure."""
    tgt = np.asarray(target, dtype=float)
    pos = np.asarray(position, dtype=float)
    if tgt.shape != pos.shape or tgt.size == 0:
        raise ValueError(f'target {tgt.shape} and position {pos.shape} must match, non-empty')
    return float(np.max(np.abs(tgt - pos)))


class Supervisor:
    """The session state machine: events in, transitions (with reasons) out."""

    def __init__(self, config: SupervisorConfig, mode: Mode = Mode.ACTIVE_ASSIST) -> None:
        self.config = config
        self.state = State.IDLE
        self.previous_state = State.IDLE
        self.mode = Mode(mode)
        self.reason = 'started'
        self.assistance_count = 0
        self.assistance_time = 0.0
        self.deviation = 0.0
        self.blend = Ramp(config.blend_time)
        self._next_check = math.inf
        self._assist_start = 0.0
        self._resume_state = State.RUNNING
        self.history: list[Transition] = []

    # -- events -------------------------------------------------------------------------------

    def allowed(self, event: Event) -> bool:
        return (self.state, event) in TRANSITIONS

    def handle(self, event: Event, t: float, reason: str = '',
               mode: Mode | None = None) -> Transition:
        """Apply ``event`` at session time ``t``; refused when absent from the table.

        ``mode`` goes with START and SET_MODE. The returned Transition says why either way.
        """
        source = self.state
        key = (source, event)
        if key not in TRANSITIONS:
            return self._refuse(event, t, self._why_refused(event))
        if event in (Event.START, Event.SET_MODE):
            if mode is None:
                return self._refuse(event, t, f'{event.value} needs a mode')
            try:
                mode = Mode(mode)
            except ValueError:
                return self._refuse(event, t, f'unknown mode {int(mode)}; valid: '
                                    + ', '.join(f'{m.value} {m.name}' for m in Mode))
        target = TRANSITIONS[key]
        text = reason or event.value
        if event is Event.SET_MODE and mode is not None:
            text = reason or f'mode {self.mode.name} -> {mode.name}'
            self.mode = mode
        if event is Event.START and mode is not None:
            self.mode = mode
            self.assistance_count = 0
            self.assistance_time = 0.0
            self.deviation = 0.0
            text = reason or f'session started in mode {mode.name}'
        self._leave(source, target, t)
        self._enter(target, t)
        if target is not source:
            self.previous_state = source
        self.state = target
        self.reason = text
        tr = Transition(True, event, source, target, text, t)
        self.history.append(tr)
        return tr

    def _refuse(self, event: Event, t: float, why: str) -> Transition:
        tr = Transition(False, event, self.state, self.state, why, t)
        self.history.append(tr)
        return tr

    def _why_refused(self, event: Event) -> str:
        s = self.state
        if s is State.ESTOP and event is not Event.RESET:
            return f'{event.value} refused: e-stop is latched; reset with the robot at rest'
        if s is State.FAULT and event is not Event.RESET:
            return f'{event.value} refused: supervisor is in FAULT; reset first'
        if event is Event.START:
            return f'start refused in {s.name}: the session can start only from READY'
        if event is Event.SET_MODE and s is State.ASSISTING:
            return 'set_mode refused while ASSISTING: wait for the assistance to end'
        if event is Event.RESET:
            return f'reset refused in {s.name}: nothing to reset (only ESTOP, FAULT, DONE)'
        valid = sorted(e.value for (st, e) in TRANSITIONS if st is s)
        return f'{event.value} is not allowed in {s.name}; allowed: {", ".join(valid)}'

    def _leave(self, source: State, target: State, t: float) -> None:
        if source is State.ASSISTING and target is not State.ASSISTING:
            self.assistance_time += max(0.0, t - self._assist_start)
            self.blend.set_goal(0.0, t)
        if target in (State.ESTOP, State.FAULT):
            self.blend.jump(0.0)

    def _enter(self, target: State, t: float) -> None:
        if target is State.ASSISTING:
            self.assistance_count += 1
            self._assist_start = t
            self.blend.set_goal(1.0, t)
        if target is State.RUNNING:
            self._next_check = t + self.config.check_period
        elif target is not State.ASSISTING:
            self._next_check = math.inf

    # -- periodic logic -----------------------------------------------------------------------

    def request_reset(self, t: float, max_speed: float, reason: str = '') -> Transition:
        """RESET guarded by "robot at rest" (``max_speed`` = max |joint velocity|)."""
        if self.allowed(Event.RESET) and self.state is not State.DONE and not (
                max_speed <= self.config.rest_velocity):
            return self._refuse(Event.RESET, t, (
                f'reset refused: robot not at rest (max |v| = {max_speed:.3g} > '
                f'{self.config.rest_velocity:.3g})'))
        return self.handle(Event.RESET, t, reason or 'reset')

    def update(self, t: float, target: Sequence[float] | FloatArray,
               position: Sequence[float] | FloatArray,
               task_space: bool = False) -> Transition | None:
        """One tick with a matched target and position at session time ``t``.

        Runs the seed's deviation logic in modes 1 and 2 and returns the transition it made,
        if any. The assistance time is accumulated on leaving ASSISTING. ``task_space``:
        the coordinates are metres (a hand position), which the reasons then report in mm
        instead of degrees.
        """
        show = _show_mm if task_space else _show_deg
        if self.state is State.RUNNING and self.mode in DEVIATION_MODES:
            if t >= self._next_check:
                self.deviation = deviation(target, position)
                # Next check one period after the scheduled one; skip periods missed in
                # between (a pause, a gap in the data) instead of checking in a burst.
                while self._next_check <= t:
                    self._next_check += self.config.check_period
                if self.deviation >= self.config.epsilon:
                    return self.handle(Event.DEVIATION, t, (
                        f'deviation {show(self.deviation)} >= epsilon '
                        f'{show(self.config.epsilon)} at the periodic check'))
        elif self.state is State.ASSISTING:
            self.deviation = deviation(target, position)
            long_enough = t - self._assist_start >= self.config.min_assist_time
            if self.deviation < self.config.epsilon and long_enough:
                return self.handle(Event.RECOVERED, t, (
                    f'deviation {show(self.deviation)} back below epsilon '
                    f'{show(self.config.epsilon)}'))
        return None

    def current_assistance_time(self, t: float) -> float:
        """Assistance time including a running assistance (s)."""
        if self.state is State.ASSISTING:
            return self.assistance_time + max(0.0, t - self._assist_start)
        return self.assistance_time


# -- safety monitors (pure functions fed by the node) ---------------------------------------


@dataclass(frozen=True)
class LimitSpec:
    """Safety limits of one robot with margins already applied (SI units, shape (n,))."""

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    effort: FloatArray
    interaction: FloatArray
    names: tuple[str, ...]

    @classmethod
    def from_robot(cls, names: Sequence[str], lower: Sequence[float], upper: Sequence[float],
                   velocity_limit: Sequence[float], effort_limit: Sequence[float],
                   position_margin: float = 0.05, velocity_factor: float = 1.1,
                   effort_factor: float = 1.05,
                   interaction_limit: Sequence[float] | None = None) -> LimitSpec:
        """Limits from a robot specification: positions widened by ``position_margin``
        (rad | m), velocity and effort limits scaled by their factors. ``interaction_limit``
        defaults to three times the effort limit."""
        eff = np.asarray(effort_limit, dtype=float)
        inter = (3.0 * eff if interaction_limit is None or len(interaction_limit) == 0
                 else np.broadcast_to(np.asarray(interaction_limit, dtype=float),
                                      eff.shape).copy())
        return cls(
            lower=np.asarray(lower, dtype=float) - position_margin,
            upper=np.asarray(upper, dtype=float) + position_margin,
            velocity=np.asarray(velocity_limit, dtype=float) * velocity_factor,
            effort=eff * effort_factor,
            interaction=inter,
            names=tuple(names),
        )

    @classmethod
    def for_session(cls, spec: Any, cfg: SupervisorConfig, position_margin: float,
                    velocity_factor: float, effort_factor: float,
                    interaction_limit: Sequence[float] | None = None
                    ) -> tuple[LimitSpec, LimitSpec]:
        """The supervisor's limits on robot ``spec`` for a session of ``cfg``: (the
        patient's, the robot's). Positions: the patient's range of motion (``cfg.rom_lower``
        / ``rom_upper``; empty = the robot's range), resp. the robot's joint range, each
        widened by ``position_margin``; velocity, effort and interaction limits alike.

        Raises TrajectoryError naming the joint when the range reaches beyond the robot's."""
        rom = PatientLimits.build(spec.joint_names, spec.lower, spec.upper,
                                  spec.velocity_limit, cfg.rom_lower, cfg.rom_upper)
        def limits(lower: Sequence[float], upper: Sequence[float]) -> LimitSpec:
            return cls.from_robot(spec.joint_names, lower, upper, spec.velocity_limit,
                                  spec.effort_limit, position_margin, velocity_factor,
                                  effort_factor, interaction_limit)
        return (limits(rom.lower.tolist(), rom.upper.tolist()),
                limits(list(spec.lower), list(spec.upper)))


def check_finite(**arrays: Sequence[float] | FloatArray) -> list[str]:
    """Names of the arrays that contain NaN or infinity."""
    return [f'non-finite {k}' for k, a in arrays.items()
            if not np.all(np.isfinite(np.asarray(a, dtype=float)))]


def check_limits(limits: LimitSpec, position: Sequence[float] | FloatArray,
                 velocity: Sequence[float] | FloatArray,
                 effort: Sequence[float] | FloatArray | None = None) -> list[str]:
    """Every limit violation as a readable reason (empty list = safe)."""
    pos = np.asarray(position, dtype=float)
    vel = np.asarray(velocity, dtype=float)
    # The common case in one pass (called every tick): within every limit, all finite (a
    # NaN fails every comparison, so it takes the detailed path below).
    inside = (pos >= limits.lower) & (pos <= limits.upper) & (np.abs(vel) <= limits.velocity)
    if effort is None or len(effort) == 0:
        if inside.all():
            return []
    elif (inside & (np.abs(np.asarray(effort, dtype=float)) <= limits.effort)).all():
        return []
    out = check_finite(position=pos, velocity=vel)
    if out:
        return out
    for j, name in enumerate(limits.names):
        if pos[j] < limits.lower[j] or pos[j] > limits.upper[j]:
            out.append(f'{name} position {pos[j]:.4g} outside '
                       f'[{limits.lower[j]:.4g}, {limits.upper[j]:.4g}]')
        if abs(vel[j]) > limits.velocity[j]:
            out.append(f'{name} velocity {vel[j]:.4g} beyond +-{limits.velocity[j]:.4g}')
    if effort is not None and len(effort) > 0:
        eff = np.asarray(effort, dtype=float)
        if not np.all(np.isfinite(eff)):
            return [*out, 'non-finite effort']
        for j, name in enumerate(limits.names):
            if abs(eff[j]) > limits.effort[j]:
                out.append(f'{name} effort {eff[j]:.4g} beyond +-{limits.effort[j]:.4g}')
    return out


def check_interaction(limits: LimitSpec, interaction: Sequence[float] | FloatArray) -> list[str]:
    """Interaction efforts beyond their limit (the person pushing too hard, a collision)."""
    if len(interaction) == 0:
        return []
    f = np.asarray(interaction, dtype=float)
    if (np.abs(f) <= limits.interaction).all():
        return []   # the common case (a NaN fails the comparison)
    if not np.all(np.isfinite(f)):
        return ['non-finite interaction']
    return [f'{name} interaction {f[j]:.4g} beyond +-{limits.interaction[j]:.4g}'
            for j, name in enumerate(limits.names) if abs(f[j]) > limits.interaction[j]]


def robot_at_rest(velocity: Sequence[float] | FloatArray, rest_velocity: float) -> bool:
    v = np.asarray(velocity, dtype=float)
    return bool(v.size > 0 and np.all(np.isfinite(v)) and np.max(np.abs(v)) <= rest_velocity)


class Watchdog:
    """Staleness of named data streams on a monotonic time passed in (s).

    ``feed(name, now)`` marks fresh data; ``stale(now)`` lists the streams whose last data is
    older than their timeout. A stream never fed is not stale (it has not started yet); the
    node decides separately whether a missing stream blocks READY.
    """

    def __init__(self, timeouts: Mapping[str, float]) -> None:
        self.timeouts = dict(timeouts)
        self.last: dict[str, float] = {}

    def set_timeout(self, name: str, timeout: float) -> None:
        self.timeouts[name] = float(timeout)

    def feed(self, name: str, now: float) -> None:
        self.last[name] = now

    def forget(self, name: str) -> None:
        self.last.pop(name, None)

    def age(self, name: str, now: float) -> float:
        return now - self.last[name] if name in self.last else math.inf

    def stale(self, now: float) -> list[str]:
        return [f'{name} stale for {now - self.last[name]:.3f} s (> {limit:.3f} s)'
                for name, limit in self.timeouts.items()
                if name in self.last and now - self.last[name] > limit]
