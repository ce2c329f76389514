"""One protocol trial in one loop, without DDS: the station's tick and the runner's rules.

:class:`TrialLoop` wires the cores the station process hosts, in the order its loop calls
them (``rehab_control.nodes.station_node.StationLoop.step``), around the simulator core:

1. tick k: the robot state of the simulator (stamped ``k x period`` on the robot clock);
2. the trajectory player's target for it (the virtual patient sees it, notes go to the
   controller's blocked-note window);
3. the controller runtime's command under the supervisor's modes, applied through the
   simulator's validation and limits;
4. the supervisor's session monitor checks state, target and command; a transition reaches
   the simulator (e-stop, the disturbance schedule's origin), the player and the controller
   at once, as the station's listener does;

and every ``wall_period`` of robot time the supervisor's wall tick (READY rules). The
session runner's part: ``start_session`` as soon as the supervisor is READY, the end of the
exercise (DONE after RUNNING, or the trial's duration plus its settle time, then
``stop_session``), a trial that e-stops fails.

The session analyzer is fed what the metrics node would receive: every robot_state, target
and effort_command, controller/status at its rate on the robot clock, the notes, each
supervisor state change (stamped with the robot time it was judged at); judged notes go back
to the controller as note_result. The summary is the analyzer's, so the trial metrics are
those of a graph run of the same ticks.

Time is the robot clock throughout: the monitor's ``now`` is the newest state's time (no
data is ever late here). The loop is deterministic: the same parts give the same numbers.
The idle ticks before the start are those of the supervisor's rules: IDLE -> INITIALIZING
at the first wall tick, READY at the next, the start right then (a graph run has as many
more as its runner takes to call ``start_session``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from rehab_control.core.base import FloatArray
from rehab_control.core.monitor import ACTIVE, SAFE, SessionInfo, SessionMonitor
from rehab_control.core.player import TrajectoryPlayer
from rehab_control.core.runtime import BlockedNote, ControllerRuntime, RuntimeResult
from rehab_control.core.samples import SPACE_TASK, RobotSample, TargetSample, sample_of_state
from rehab_control.core.supervisor import Event, Mode, State, Transition
from rehab_metrics.core.session import (
    Kind,
    Record,
    Scope,
    SessionAnalyzer,
    effort_events,
    parse_message,
    state_events,
    status_events,
    supervisor_events,
    target_events,
)
from rehab_sim.core.sim import SimConfigError, SimState, Simulator

__all__ = ['LoopOutcome', 'TrialLoop', 'TrialSpec']

#: The supervisor node's wall timer, s (here: of robot time).
WALL_PERIOD = 0.02
#: Analyzer input is handed over in batches of this many events (the metrics node's size).
BATCH = 100
#: Ticks after the end of the exercise at most, while nothing ended the trial yet: a bound
#: for a trial whose supervisor never leaves IDLE (robot moving, limits).
MAX_IDLE_S = 60.0


@dataclass(frozen=True)
class TrialSpec:
    """What the loop needs besides the cores: who and what, and the runner's end rules."""

    session: SessionInfo
    mode: Mode
    duration: float                 # s of session time
    settle: float                   # s after ``duration`` before the runner stops it
    space: int                      # target space (rehab_sim Target.SPACE_*)
    target_names: tuple[str, ...]
    kind: str                       # the trajectory generator (Target.kind)
    trial: int                      # Target.trial
    notes_rate: float               # Hz of the notes stream on the exercise clock
    lookahead: float                # s of notes ahead in each NoteArray
    status_rate: float              # Hz of controller/status on the robot clock


@dataclass
class LoopOutcome:
    """How the trial went: the analyzer's summary and what only the runner knows."""

    status: str                     # 'done' | 'failed'
    summary: dict[str, Any]
    end_reason: str = ''
    error: str = ''
    start_time: float = math.nan    # robot time of the start (s)
    end_time: float = math.nan      # robot time the runner saw the end at (s)
    assistance_count: int = 0
    controller_parameters: dict[str, float] = field(default_factory=dict)
    ticks: int = 0
    start_tick: int = -1            # the first tick of the session (-1: it never started)

    @property
    def elapsed(self) -> float:
        return self.end_time - self.start_time


class _Note:
    """Duck-typed Note of rehab_interfaces (what parse_message reads)."""

    __slots__ = ('blocked', 'hold', 'id', 'lane', 'target', 'time')

    def __init__(self, note: Any, t0: float) -> None:
        self.id = int(note.index)
        self.time = float(t0 + float(note.time))
        self.lane = int(note.lane)
        self.target = float(note.target)
        self.hold = float(note.hold)
        self.blocked = bool(note.blocked)


class _Stamp:
    __slots__ = ('nanosec', 'sec')

    def __init__(self, key: tuple[int, int]) -> None:
        self.sec, self.nanosec = key


class _Header:
    __slots__ = ('stamp',)

    def __init__(self, key: tuple[int, int]) -> None:
        self.stamp = _Stamp(key)


class _NoteArray:
    __slots__ = ('header', 'notes')

    def __init__(self, key: tuple[int, int], notes: list[_Note]) -> None:
        self.header = _Header(key)
        self.notes = notes


def stamp_key(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of ``t`` s, rounded as the node shells' sec_to_stamp rounds."""
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), nsec


class TrialLoop:
    """One trial: the cores in the station's order, the runner's start and end rules."""

    def __init__(self, sim: Simulator, player: TrajectoryPlayer, runtime: ControllerRuntime,
                 monitor: SessionMonitor, analyzer: SessionAnalyzer, spec: TrialSpec,
                 *, session_clock: bool = True,
                 note_result: Callable[[bool, bool, int], None] | None = None) -> None:
        self.sim, self.player, self.runtime = sim, player, runtime
        self.monitor, self.analyzer, self.spec = monitor, analyzer, spec
        self.note_result = note_result
        robot = sim.robot
        self.robot = robot.name
        self.names = tuple(robot.joint_names)
        self.task_names = tuple(robot.task_names)
        self.sensor_names = tuple(robot.sensor_names)
        self.period_ns = int(round(1e9 / robot.control_rate))
        self.task = spec.space == SPACE_TASK
        self._noise_pending = sim.config.patient_noise_from_start
        self._origin_pending = session_clock
        # Arrival order of the analyzer's input: an event, or the index of a tick's row in
        # _rows (its robot_state, target and effort_command, made in bulk at the flush).
        self._items: list[tuple[str, Kind, Any] | int] = []
        self._rows: list[tuple[Any, ...]] = []
        self._pending = 0
        self._last_status_t = -math.inf
        self._last_notes_t = -math.inf
        self.parameters: dict[str, float] = {}
        self.rejected = 0
        self.bad_targets = 0
        self.states: list[State] = [monitor.sup.state]
        self.start_time = math.nan
        monitor.on_transition = self._on_transition
        self._feed_supervisor(0.0)   # the latched IDLE the metrics node gets first

    # -- the analyzer's input ----------------------------------------------------------------

    def _push(self, topic: str, kind: Kind, ev: Any) -> None:
        self._items.append((topic, kind, ev))
        self._pending += 1
        if self._pending >= BATCH:
            self.flush()

    def flush(self) -> None:
        """Hand what arrived to the analyzer, in arrival order (the metrics node's batch)."""
        items, rows = self._items, self._rows
        self._items, self._rows, self._pending = [], [], 0
        if not items:
            return
        if rows:
            ticks = self._tick_events(rows)
            items = [x for it in items for x in (ticks[it] if isinstance(it, int) else (it,))]
        for rec in self.analyzer.feed_parsed(items):  # type: ignore[arg-type]
            self._on_record(rec)

    def _tick_events(self, rows: list[tuple[Any, ...]]
                     ) -> list[tuple[tuple[str, Kind, Any], ...]]:
        """The robot_state, target and effort_command events of many ticks, made as the
        metrics node makes them from a batch of messages (the same validation)."""
        (t, tick, pos, vel, eff, inter, sensors, task, tpos, active, segment,
         effort) = zip(*rows, strict=True)
        stack = np.array
        n = len(rows)
        task_rows = stack(task) if self.task_names else np.zeros((n, 0))
        st = state_events(t, tick, self.robot, self.names, stack(pos), stack(vel), stack(eff),
                          stack(inter), self.sensor_names, stack(sensors), self.task_names,
                          task_rows)
        tg = target_events(t, self.spec.target_names, stack(tpos), active, segment,
                           [self.spec.trial] * n, [self.spec.space] * n, self.spec.kind)
        ec = effort_events(t, self.names, stack(effort))
        return [(('robot_state', Kind.ROBOT_STATE, a), ('target', Kind.TARGET, b),
                 ('effort_command', Kind.EFFORT_COMMAND, c)) for a, b, c in zip(st, tg, ec,
                                                                              strict=True)]

    def _on_record(self, rec: Record) -> None:
        if rec.scope is Scope.NOTE and rec.note is not None and self.note_result is not None:
            o = rec.note
            self.note_result(bool(o.hit), bool(o.blocked), int(o.lane))

    def _feed_supervisor(self, t: float) -> None:
        s, info = self.monitor.sup, self.monitor.session
        sec, nsec = stamp_key(t)
        stamp = sec + nsec * 1e-9
        ev = supervisor_events([stamp], [int(s.state)], [s.assistance_count],
                               [s.current_assistance_time(t)], info.session_id,
                               info.protocol, info.subject_id)[0]
        self._push('supervisor/state', Kind.SUPERVISOR, ev)

    def _feed_tick(self, sample: RobotSample, sensors: FloatArray, target: TargetSample,
                   effort: FloatArray) -> None:
        """One tick's robot_state, target and effort_command (made in bulk at the flush)."""
        self._items.append(len(self._rows))
        self._rows.append((sample.t, sample.tick, sample.position, sample.velocity,
                           sample.effort, sample.interaction, sensors, sample.task_position,
                           target.position, target.active, target.segment, effort))
        self._pending += 3
        if self._pending >= BATCH:
            self.flush()

    def _feed_status(self, sample: RobotSample, res: RuntimeResult) -> None:
        """controller/status at its rate on the robot clock (every tick once faulted), with
        the parameters the runner keeps (``controller.<name>``)."""
        t = sample.t
        if res.policy is not None and t - self._last_status_t < 1.0 / self.spec.status_rate \
                - 1e-9:
            return
        self._last_status_t = t
        n = res.inp.position.size
        names = self.names if n == len(self.names) else tuple(f'task{i}' for i in range(n))
        assistance = (res.policy.assistance if res.policy is not None
                      else np.zeros(len(self.names)))
        out = res.policy.controller_output if res.policy is not None else None
        params = dict(out.parameters) if out is not None else {}
        if res.policy is not None:
            params['pd_weight'] = res.policy.pd_weight
        params['rejected'] = float(self.rejected)
        for k, v in params.items():
            self.parameters[str(k).replace('[', '.').replace(']', '')] = float(v)
        ev = status_events([t], names, np.atleast_2d(np.asarray(assistance, dtype=float)))
        self._push('controller/status', Kind.STATUS, ev[0])

    def _feed_notes(self, key: tuple[int, int], session_time: float) -> None:
        song = self.player.song
        if song is None or session_time - self._last_notes_t < 1.0 / self.spec.notes_rate \
                - 1e-9:
            return
        self._last_notes_t = session_time
        window = song.window(session_time, self.spec.lookahead, behind=2.0)
        t0 = self.player.t0 + self.player.paused_total
        notes = [_Note(n, t0) for n in window]
        self.runtime.notes = [BlockedNote(n.time, n.hold, n.blocked) for n in notes]
        self._push('notes', Kind.NOTES, parse_message(Kind.NOTES, _NoteArray(key, notes)))

    # -- the supervisor's listeners ----------------------------------------------------------

    def _on_transition(self, tr: Transition) -> None:
        if not tr.accepted:
            return
        s = self.monitor.sup
        state, mode = s.state, s.mode
        self.states.append(state)
        self._feed_supervisor(tr.t)
        self.sim.set_estop(state in SAFE)
        if state is State.RUNNING and self._origin_pending:
            self._origin_pending = False
            sec, nsec = stamp_key(tr.t)
            stamp = sec + nsec * 1e-9
            now = float(self.sim.state.time)
            self.sim.disturbances.set_origin(stamp if 0.0 < stamp <= now else now)
        self.player.on_supervisor(state)
        self.runtime.set_supervisor(state, mode)

    # -- one tick ------------------------------------------------------------------------------

    def _apply_target(self, stamp_ns: int, target: TargetSample) -> None:
        """What the person sees; the patient's noise starts with the first active target."""
        if self._noise_pending and target.active:
            self._noise_pending = False
            origin = 1e-9 * stamp_ns
            now = float(self.sim.state.time)
            self.sim.restart_patient_noise(origin if 0.0 <= origin <= now else now)
        try:
            self.sim.set_target(cast(Sequence[float], target.position),
                                cast(Sequence[float], target.velocity),
                                cast(Sequence[float], target.acceleration),
                                task_space=self.task)
        except SimConfigError:
            self.bad_targets += 1   # sim_node counts and ignores it: the last target holds

    def step(self, state: SimState) -> None:
        """Answer the state of one tick (the station loop's step)."""
        stamp_ns = int(state.tick) * self.period_ns
        sample = sample_of_state(state, stamp_ns, self.names, self.task_names)
        t, key = sample.t, sample.key
        out = self.player.step(t, sample.task_position if self.task else sample.position)
        if out.session_time is not None:
            self._feed_notes(key, out.session_time)
        target = TargetSample(t, key, self.spec.space, self.spec.target_names, out.position,
                              out.velocity, out.acceleration, out.active, out.progress,
                              out.segment, self.spec.kind)
        self._apply_target(stamp_ns, target)
        res = self.runtime.step(sample, target)
        if res.target_ignored:
            self.rejected += 1
        self._feed_tick(sample, state.sensor_value, target, res.effort)
        self._feed_status(sample, res)
        self.sim.submit_command(sample.tick, self.names, cast(Sequence[float], res.effort))
        if self.runtime.fault:
            self.monitor.controller_fault(self.runtime.fault_reason)
        self.monitor.observe(sample, target, sample.tick, res.effort, t)

    # -- the runner ----------------------------------------------------------------------------

    def _start(self, now: float) -> str:
        """The runner's start_session, called in READY; why it was refused ('' = it was
        not)."""
        ok, why = self.monitor.start(self.spec.session, int(self.spec.mode), now)
        if ok:
            self.start_time = self.monitor.t
        return '' if ok else f'start_session refused in READY: {why}'

    def _ended(self) -> tuple[str, str] | None:
        """(status, reason) once the runner would end the trial, else None."""
        seen = self.states
        if State.RUNNING in seen:
            after = seen[seen.index(State.RUNNING):]
            if State.DONE in after:
                return 'done', 'supervisor DONE'
            if self.monitor.sup.state in SAFE:
                s = self.monitor.sup
                return 'failed', f'supervisor went to {s.state.name}: {s.reason}'
            if self.monitor.t - self.start_time >= self.spec.duration + self.spec.settle:
                return 'done', 'sim time reached the trial duration'
        elif self.monitor.sup.state in SAFE:
            s = self.monitor.sup
            return 'failed', f'supervisor {s.state.name} before the start: {s.reason}'
        return None

    def run(self, start_tick: int | None = None) -> LoopOutcome:
        """Tick until the end of the trial; the summary as the runner takes it.

        ``start_tick``: the first tick of the session (start_session is called once the
        ticks before it are answered, in READY); None: at the first wall tick in READY, as
        few idle ticks as the supervisor's rules allow. A graph run has more (its runner
        calls start_session some wall time after READY): its analyzer's trial start, in
        ticks, replays it."""
        wall_ticks = max(1, int(round(WALL_PERIOD * 1e9 / self.period_ns)))
        limit = int((self.spec.duration + self.spec.settle + MAX_IDLE_S) * 1e9
                    / self.period_ns) + (start_tick or 0)
        state = self.sim.state
        ended: tuple[str, str] | None = None
        ticks = 0
        first = -1
        while ticks <= limit:
            if ticks and ticks % wall_ticks == 0:
                self.monitor.tick(self.monitor.t)
            if (first < 0 and self.monitor.sup.state is State.READY
                    and (start_tick is None or ticks >= start_tick)):
                refused = self._start(self.monitor.t)
                if refused:
                    ended = ('failed', refused)
                    break
                first = ticks
            self.step(state)
            ticks += 1
            ended = self._ended()
            if ended is not None:
                break
            state = self.sim.step()
        if ended is None:
            ended = ('failed', f'no end within {limit} ticks (supervisor '
                     f'{self.monitor.sup.state.name}: {self.monitor.sup.reason})')
        status, reason = ended
        end_time = self.monitor.t
        if status == 'done' and self.monitor.sup.state in ACTIVE:
            self.monitor.event(Event.STOP, 'session stopped (service)')
        self.flush()
        return LoopOutcome(status, self.analyzer.summary(),
                           reason if status == 'done' else '',
                           reason if status != 'done' else '', self.start_time, end_time,
                           self.monitor.sup.assistance_count, dict(self.parameters), ticks,
                           first)

