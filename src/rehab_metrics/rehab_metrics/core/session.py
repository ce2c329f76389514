"""SessionAnalyzer: every metric of a session from a stream of (topic, time, message) events.

The live ``metrics_node`` and the offline ``rehab-analyze`` feed the same analyzer, so a live
summary equals the offline one by construction. Messages are duck-typed on the attribute
names of the rehab_interfaces messages (rclpy messages and rosbags dataclasses both work).

Ordering. Live, the node sees each topic in publication order but topics interleave by
arrival; a bag interleaves them by the recorder's receive time. So that both give the same
answer, events are processed in the order of their *header stamps* (ties: supervisor state,
notes, controller status, target, robot state, then arrival): each event waits in a reorder
buffer until the newest stamp seen, and the newest stamp of each per-tick stream
(robot_state, target), are ``reorder_horizon`` seconds later (a stalled stream holds the
rest back at most ``max_wait``). An event that comes later than that is dropped and counted
as ``late``. Stamps are taken as they are (the event time given with a message is not used
for ordering: live it is the node clock, offline the recorder's wall clock).

Pairing. A robot_state sample at stamp t is paired with the latest target (and controller
status) stamped at or before t; in lock-step the trajectory answers the state of tick k with
a target of the same stamp, so the pairing is exact. Only samples whose target is ``active``
count, and only against a target at most ``max_target_age`` older (a reader that lost the
targets in between must not score the old one: counted as ``unpaired``).
``Target.trial`` changes open a new trial, the supervisor's DONE closes it;
``Target.segment`` changes (or the known ``cycle_period``) delimit movement cycles.

Every scored sample also feeds, at the full rate, the effort figures of its scope (trial and
session): applied actuator effort RMS / max, mean |effort x velocity|, interaction, the
controller's assistance effort; joint-space samples the per-segment error and torque peak
and the final error. A task-space target (``Target.space`` TASK) is scored against the
state's ``task_position`` (``task_error_*``) and feeds no joint tracking metric; a target
that matches neither the joints nor the task coordinates counts as ``untracked``.
"""

from __future__ import annotations

import copy
import enum
import heapq
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rehab_metrics.core.cycles import Cycle, cycle_statistics, segment_by_index, segment_by_period
from rehab_metrics.core.metrics import (
    AssistanceTracker,
    FloatArray,
    SignalAccumulator,
    TrackingAccumulator,
    box_stats,
)
from rehab_metrics.core.notes_judge import (
    JudgeConfig,
    NoteJudge,
    NoteOutcome,
    NoteSpec,
    lane_of,
    note_summary,
)
from rehab_metrics.errors import MalformedMessageError, MetricInputError

__all__ = [
    'AnalyzerConfig',
    'Record',
    'Scope',
    'SessionAnalyzer',
    'classify_topic',
    'json_safe',
]

FORMAT = 'rehab-metrics/1'
RAD2DEG = 180.0 / math.pi
STATE_ASSISTING = 4   # rehab_interfaces/SessionState.STATE_ASSISTING
STATE_DONE = 7        # rehab_interfaces/SessionState.STATE_DONE
SPACE_JOINT = 0       # rehab_interfaces/Target.SPACE_JOINT
LINEAR_ROBOTS = ('finger', 'parallel4')


class Scope(enum.IntEnum):
    """Scope of a metrics record; values equal rehab_interfaces/Metrics.SCOPE_*."""

    PERIODIC = 0
    TRIAL = 1
    CYCLE = 2
    NOTE = 3
    SESSION = 4


class Kind(enum.IntEnum):
    """Known input topics; the value is the tie-break rank at equal stamps."""

    SUPERVISOR = 0
    NOTES = 1
    STATUS = 2
    TARGET = 3
    ROBOT_STATE = 4


# Plain module constants: Enum attribute access is slow on a 1 kHz path.
_RS, _TG, _NT, _SV, _ST = (Kind.ROBOT_STATE, Kind.TARGET, Kind.NOTES, Kind.SUPERVISOR,
                           Kind.STATUS)

_TOPICS = {
    'robot_state': Kind.ROBOT_STATE,
    'target': Kind.TARGET,
    'notes': Kind.NOTES,
    'supervisor/state': Kind.SUPERVISOR,
    'controller/status': Kind.STATUS,
}
# Topics of a session that the analyzer knows but does not need (outputs it recomputes,
# tool topics). They are skipped without a notice.
DERIVED_TOPICS = ('metrics', 'note_result', 'joint_states', 'interaction_wrench',
                  'effort_command', 'disturbance', '/clock', '/diagnostics', '/rosout',
                  '/parameter_events', 'session/metadata')


def classify_topic(topic: str) -> Kind | None:
    """Kind of a (possibly namespaced) topic name, None when the analyzer does not use it."""
    name = topic.strip('/')
    for suffix, kind in _TOPICS.items():
        if name == suffix or name.endswith('/' + suffix):
            return kind
    return None


def is_derived_topic(topic: str) -> bool:
    name = topic.strip('/')
    return any(name == d.strip('/') or name.endswith('/' + d.strip('/'))
               for d in DERIVED_TOPICS)


def _p(default: object, description: str, unit: str,
       rng: tuple[float, float] | None = None) -> Any:
    meta: dict[str, object] = {'description': description, 'unit': unit}
    if rng is not None:
        meta['range'] = rng
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class AnalyzerConfig:
    """How the session stream is cut and which signals feed which metric."""

    reorder_horizon: float = _p(0.5, 'events are processed in stamp order once the newest '
                                'stamp is this much later', 's', (0.0, 60.0))
    max_wait: float = _p(5.0, 'a stalled robot_state or target stream holds the other '
                         'topics back at most this long (stamp time)', 's', (0.0, 600.0))
    max_target_age: float = _p(0.05, 'a robot_state is scored only against a target stamped '
                               'at most this much earlier; older = the targets between were '
                               'lost, the sample is counted as unpaired', 's', (0.0, 60.0))
    cycle_period: float = _p(0.0, 'known cycle period; 0 = cut cycles where Target.segment '
                             'changes', 's', (0.0, 1e6))
    min_cycle_fraction: float = _p(0.5, 'cycles shorter than this fraction of the median '
                                   'cycle are dropped from the cycle statistics', '1',
                                   (0.0, 1.0))
    series_dt: float = _p(0.02, 'time step of the decimated series kept for plots; 0 = '
                          'every sample', 's', (0.0, 10.0))
    force_channels: str = _p('', 'comma-separated force sensor channels for the seed 000 '
                             'strength and work indices; empty = all', '')
    finger_joints: tuple[int, ...] = _p((0, 1), 'joint indices of the [index, middle] '
                                        'fingers for note judging', '', (0, 64))
    note_time_origin: str = _p('clock', "Note.time is on the stamp clock ('clock', as the "
                               "trajectory node publishes it) or seconds since the trial's "
                               "first active target ('trial_start')", '')
    torque_source: str = _p('assistance', "cycle torque: controller/status assistance "
                            "effort ('assistance', robot effort until a status arrives) "
                            "or robot_state effort ('effort')", '')

    def __post_init__(self) -> None:
        if self.note_time_origin not in ('trial_start', 'clock'):
            raise MetricInputError(f"note_time_origin must be 'trial_start' or 'clock', got "
                                   f'{self.note_time_origin!r}')
        if self.torque_source not in ('assistance', 'effort'):
            raise MetricInputError(f"torque_source must be 'assistance' or 'effort', got "
                                   f'{self.torque_source!r}')
        if len(self.finger_joints) != 2:
            raise MetricInputError(f'finger_joints needs 2 joint indices, got '
                                   f'{self.finger_joints}')


@dataclass(frozen=True)
class Record:
    """A set of metric values of one scope (a Metrics message, a metrics.json entry)."""

    scope: Scope
    index: int
    t: float
    names: tuple[str, ...]
    values: tuple[float, ...]
    units: tuple[str, ...]
    note: NoteOutcome | None = None

    def as_dict(self) -> dict[str, object]:
        return {'scope': self.scope.name.lower(), 'index': self.index, 't': self.t,
                'metrics': dict(zip(self.names, self.values, strict=True)),
                'units': dict(zip(self.names, self.units, strict=True))}


class _Values:
    """Ordered name -> (value, unit) collection."""

    def __init__(self) -> None:
        self.items: dict[str, tuple[float, str]] = {}

    def add(self, name: str, value: float, unit: str) -> None:
        self.items[name] = (float(value), unit)

    def record(self, scope: Scope, index: int, t: float,
               note: NoteOutcome | None = None) -> Record:
        names = tuple(self.items)
        return Record(scope, index, t, names, tuple(v for v, _ in self.items.values()),
                      tuple(u for _, u in self.items.values()), note)

    def metrics(self) -> dict[str, float]:
        return {k: v for k, (v, _) in self.items.items()}

    def units(self) -> dict[str, str]:
        return {k: u for k, (_, u) in self.items.items()}


# --- internal, validated events -----------------------------------------------------------

@dataclass(frozen=True)
class _StateEv:
    t: float
    tick: int
    names: tuple[str, ...]
    robot: str
    position: FloatArray
    velocity: FloatArray          # empty when the driver does not report it
    effort: FloatArray
    interaction: FloatArray
    sensors: tuple[tuple[str, float], ...]
    task_names: tuple[str, ...]
    task_position: FloatArray     # indexed like task_names (empty without task space)


@dataclass(frozen=True)
class _TargetEv:
    t: float
    names: tuple[str, ...]
    position: FloatArray
    active: bool
    segment: int
    trial: int
    joint_space: bool


@dataclass(frozen=True)
class _NotesEv:
    t: float
    notes: tuple[tuple[int, float, int, float, float, bool], ...]


@dataclass(frozen=True)
class _SupEv:
    t: float
    state: int
    assistance_count: int
    assistance_time: float
    session_id: str
    protocol: str
    subject_id: str


@dataclass(frozen=True)
class _StatusEv:
    t: float
    names: tuple[str, ...]
    assistance: FloatArray


def _stamp(msg: Any) -> float:
    try:
        st = msg.header.stamp
        t = float(st.sec) + float(st.nanosec) * 1e-9
    except AttributeError as exc:
        raise MalformedMessageError(f'no header.stamp ({exc})') from exc
    # The stamp is used as is, even 0 (tick 0 of a sim clock): falling back to the receive
    # time would mix clocks (sim stamps, wall-clock bag log times) and differ live/offline.
    return t


def _arr(msg: Any, name: str, n: int | None, allow_empty: bool = False) -> FloatArray:
    try:
        a = np.asarray(getattr(msg, name), dtype=np.float64).ravel()
    except (AttributeError, TypeError, ValueError) as exc:
        raise MalformedMessageError(f'field {name!r} unreadable ({exc})') from exc
    if allow_empty and a.size == 0:
        return a
    if n is not None and a.size != n:
        raise MalformedMessageError(f'field {name!r} has {a.size} values for {n} names')
    if not math.isfinite(float(a.sum())):   # NaN / inf anywhere make the sum non-finite
        raise MalformedMessageError(f'field {name!r} holds NaN or inf')
    return a


def _optional(msg: Any, name: str, n: int) -> FloatArray:
    """A field the metrics can do without: empty when absent, mis-sized or non-finite."""
    try:
        a = np.asarray(getattr(msg, name, ()), dtype=np.float64).ravel()
    except (TypeError, ValueError):
        return np.zeros(0)
    if a.size != n or not math.isfinite(float(a.sum())):
        return np.zeros(0)
    return a


def _names(msg: Any, attr: str = 'name') -> tuple[str, ...]:
    try:
        return tuple(str(s) for s in getattr(msg, attr))
    except (AttributeError, TypeError) as exc:
        raise MalformedMessageError(f'field {attr!r} unreadable ({exc})') from exc


def _parse(kind: Kind, msg: Any) -> Any:
    t = _stamp(msg)
    if kind is _RS:
        names = _names(msg)
        if not names:
            raise MalformedMessageError('robot_state has no joint names')
        n = len(names)
        pos = _arr(msg, 'position', n)
        eff = _arr(msg, 'effort', n, allow_empty=True)
        inter = _arr(msg, 'interaction', n, allow_empty=True)
        snames = _names(msg, 'sensor_name')
        svals = _arr(msg, 'sensor_value', len(snames))
        tnames = tuple(str(s) for s in getattr(msg, 'task_name', ()) or ())
        tpos = _optional(msg, 'task_position', len(tnames)) if tnames else np.zeros(0)
        return _StateEv(t, int(getattr(msg, 'tick', 0)), names, str(getattr(msg, 'robot', '')),
                        pos, _optional(msg, 'velocity', n),
                        eff if eff.size else np.zeros(n), inter if inter.size else np.zeros(n),
                        tuple(zip(snames, (float(v) for v in svals), strict=True)),
                        tnames if tpos.size else (), tpos)
    if kind is _TG:
        names = _names(msg)
        pos = _arr(msg, 'position', len(names))
        try:
            return _TargetEv(t, names, pos, bool(msg.active), int(msg.segment), int(msg.trial),
                             int(msg.space) == SPACE_JOINT)
        except (AttributeError, TypeError, ValueError) as exc:
            raise MalformedMessageError(f'target fields unreadable ({exc})') from exc
    if kind is _NT:
        notes = []
        try:
            for n in msg.notes:
                vals = (int(n.id), float(n.time), int(n.lane), float(n.target), float(n.hold),
                        bool(n.blocked))
                if not all(math.isfinite(v) for v in vals[1:5]) or vals[4] < 0.0:
                    raise MalformedMessageError(f'note {vals[0]} has a non-finite time, '
                                                'target or hold (or hold < 0)')
                lane_of(vals[2])
                notes.append(vals)
        except (AttributeError, TypeError, ValueError) as exc:
            raise MalformedMessageError(f'notes unreadable ({exc})') from exc
        return _NotesEv(t, tuple(notes))
    if kind is _SV:
        try:
            return _SupEv(t, int(msg.state), int(msg.assistance_count),
                          float(msg.assistance_time), str(msg.session_id), str(msg.protocol),
                          str(msg.subject_id))
        except (AttributeError, TypeError, ValueError) as exc:
            raise MalformedMessageError(f'supervisor state unreadable ({exc})') from exc
    names = _names(msg)
    return _StatusEv(t, names, _arr(msg, 'assistance_effort', len(names), allow_empty=True))


# --- per-trial state ----------------------------------------------------------------------

class _Signals:
    """Effort, power, assistance and task-space error of one scope (a trial, the session).

    Every scored sample adds its applied effort and measured interaction; its mechanical
    power effort x velocity when the state reports a velocity; the controller's assistance
    effort when a controller/status for all joints has arrived; the hand's distance to a
    task-space target when the target is in task space.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.effort = SignalAccumulator(2 * n)      # [effort | interaction]
        self.power = SignalAccumulator(n)
        self.assistance = SignalAccumulator(n)
        self.task_names: tuple[str, ...] = ()
        self.task: SignalAccumulator | None = None  # [|e| | e per task coordinate]

    def clone(self) -> _Signals:
        out = copy.copy(self)
        out.effort, out.power = self.effort.clone(), self.power.clone()
        out.assistance = self.assistance.clone()
        out.task = self.task.clone() if self.task is not None else None
        return out

    def update(self, effort: FloatArray, power: FloatArray | None,
               assistance: FloatArray | None) -> None:
        """One sample: [effort | interaction], effort x velocity and assistance (None when
        the sample has no velocity / no controller status)."""
        self.effort.update(effort)
        if power is not None:
            self.power.update(power)
        if assistance is not None:
            self.assistance.update(assistance)

    def update_task(self, names: tuple[str, ...], error: FloatArray) -> None:
        if self.task is None:
            self.task_names = names
            self.task = SignalAccumulator(1 + len(names))
        elif names != self.task_names:
            return      # other task coordinates than the scope began with: not comparable
        dist = math.sqrt(float(np.dot(error, error)))
        self.task.update(np.concatenate(([dist], error)))


class _Trial:
    def __init__(self, index: int, t0: float, names: tuple[str, ...],
                 channels: tuple[str, ...], judge: NoteJudge) -> None:
        self.index = index
        self.start = t0
        self.end = t0
        self.names = names
        self.channels = channels
        self.tracking = TrackingAccumulator(len(names))
        self.signals = _Signals(len(names))
        # Target.segment -> [target - position | cycle torque] of its joint-space samples
        self.segments: dict[int, SignalAccumulator] = {}
        self.last_error: FloatArray | None = None
        self.sensor_max = [-math.inf] * len(channels)
        self.sensor_work = [0.0] * len(channels)
        self.prev_theta0: float | None = None
        self.t: list[float] = []
        self.pos: list[FloatArray] = []
        self.ref: list[FloatArray] = []
        self.torque: list[FloatArray] = []
        self.seg: list[int] = []
        self.torque_kinds: set[str] = set()
        self.judge = judge
        self.notes_seen = False
        self.cycle_start = 0

    def clone(self) -> _Trial:
        """Independent copy; the per-sample arrays are shared (they are never mutated)."""
        out = copy.copy(self)
        out.tracking = self.tracking.clone()
        out.signals = self.signals.clone()
        out.segments = {k: a.clone() for k, a in self.segments.items()}
        out.sensor_max = list(self.sensor_max)
        out.sensor_work = list(self.sensor_work)
        out.t, out.pos, out.ref = list(self.t), list(self.pos), list(self.ref)
        out.torque, out.seg = list(self.torque), list(self.seg)
        out.torque_kinds = set(self.torque_kinds)
        out.judge = copy.deepcopy(self.judge)
        return out


class SessionAnalyzer:
    """Streaming analysis of one session.

    ``feed(topic, time_s, msg)`` returns the records completed by that event (cycle, note,
    trial ends); ``finish()`` flushes and closes everything and returns the last records;
    ``summary()`` is the JSON-ready dict of the whole session as ``finish`` would leave it,
    computed on a copy so the live stream is not disturbed; ``snapshot()`` is a PERIODIC
    record of the open trial (or of the session when no trial is open).
    """

    def __init__(self, config: AnalyzerConfig | None = None,
                 judge_config: JudgeConfig | None = None) -> None:
        self.config = config or AnalyzerConfig()
        self.judge_config = judge_config or JudgeConfig()
        self._heap: list[tuple[float, int, int, Any]] = []
        self._kinds: dict[str, tuple[Kind | None, str]] = {}
        self._seq = 0
        self._newest = -math.inf
        # Both per-tick streams are always waited for: without targets nothing is scored,
        # so holding states back (at most max_wait) costs nothing.
        self._newest_tick: dict[Kind, float] = {Kind.ROBOT_STATE: -math.inf,
                                                Kind.TARGET: -math.inf}
        self._released = -math.inf
        self.received: dict[str, int] = {}
        self.rejected: dict[str, int] = {}
        self.reject_examples: list[str] = []
        self.skipped: dict[str, int] = {}
        self.late = 0
        self.untracked = 0
        self.unpaired = 0
        self.missing_ticks = 0
        self.duplicates = 0
        self._last_tick: tuple[int, float] | None = None
        self.robot = ''
        self.names: tuple[str, ...] = ()
        self.channels: tuple[str, ...] = ()
        self._target: _TargetEv | None = None
        self._status: _StatusEv | None = None
        self._sup: _SupEv | None = None
        self.assistance = AssistanceTracker()
        self._trial: _Trial | None = None
        self._pending_notes: list[_NotesEv] = []
        self.trials: list[dict[str, Any]] = []
        self.records: list[Record] = []
        self.outcomes: list[NoteOutcome] = []
        self._session: TrackingAccumulator | None = None
        self._session_signals: _Signals | None = None
        # controller/status assistance in joint order, for the status it was taken from
        self._aligned: tuple[_StatusEv | None, FloatArray | None] = (None, None)
        self._session_sensor_max: list[float] = []
        self._session_sensor_work: list[float] = []
        self._session_prev0: float | None = None
        self._series: dict[str, list[Any]] = {'t': [], 'trial': [], 'position': [],
                                              'target': [], 'effort': [], 'assistance': [],
                                              'interaction': []}
        self._series_next = -math.inf
        self.first_time = math.nan
        self.last_time = math.nan
        self.finished = False

    # --- input ----------------------------------------------------------------------------
    def feed(self, topic: str, time_s: float, msg: Any) -> list[Record]:
        """Take one event. ``time_s`` is its receive / log time (s); it is not used for the
        metrics (stamps order everything) and only kept in the API for the callers' sake."""
        if self.finished:
            raise RuntimeError('the analyzer has finished; build a new one for more data')
        cached = self._kinds.get(topic)
        if cached is None:
            k = classify_topic(topic)
            cached = self._kinds[topic] = (k, k.name.lower() if k is not None else '')
        kind, key = cached
        if kind is None:
            if not is_derived_topic(topic):
                self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return []
        self.received[key] = self.received.get(key, 0) + 1
        try:
            ev = _parse(kind, msg)
        except (MalformedMessageError, MetricInputError) as exc:
            self.rejected[key] = self.rejected.get(key, 0) + 1
            if len(self.reject_examples) < 20:
                self.reject_examples.append(f'{topic}: {exc}')
            return []
        if ev.t < self._released:
            self.late += 1
            return []
        heapq.heappush(self._heap, (ev.t, int(kind), self._seq, ev))
        self._seq += 1
        self._newest = max(self._newest, ev.t)
        if kind is _RS or kind is _TG:
            self._newest_tick[kind] = max(self._newest_tick[kind], ev.t)
        # Watermark: both per-tick streams must have reached a stamp before
        # it is processed (a burst of states must wait for its targets), but a stream that
        # stalls holds the others back at most ``max_wait``.
        upto = min([self._newest, *self._newest_tick.values()]) - self.config.reorder_horizon
        upto = max(upto, self._newest - self.config.max_wait)
        return self._release(upto)

    def feed_all(self, events: Iterable[tuple[str, float, Any]]) -> list[Record]:
        out: list[Record] = []
        for topic, t, msg in events:
            out += self.feed(topic, t, msg)
        return out

    def _release(self, upto: float) -> list[Record]:
        out: list[Record] = []
        while self._heap and self._heap[0][0] <= upto:
            t, _, _, ev = heapq.heappop(self._heap)
            self._released = t
            out += self._process(ev)
        return out

    # --- processing -----------------------------------------------------------------------
    def _process(self, ev: Any) -> list[Record]:
        if math.isnan(self.first_time):
            self.first_time = ev.t
        self.last_time = ev.t
        if isinstance(ev, _SupEv):
            self._sup = ev
            self.assistance.update(ev.t, ev.state == STATE_ASSISTING)
            if ev.state == STATE_DONE and self._trial is not None:
                return self._close_trial()   # the exercise ended: the trial is complete
            return []
        if isinstance(ev, _TargetEv):
            self._target = ev
            return []
        if isinstance(ev, _StatusEv):
            self._status = ev
            return []
        if isinstance(ev, _NotesEv):
            self._add_notes(ev)
            return []
        return self._sample(ev)

    def _add_notes(self, ev: _NotesEv) -> None:
        trial = self._trial
        if trial is None:
            self._pending_notes.append(ev)
            return
        trial.notes_seen = True
        origin = trial.start if self.config.note_time_origin == 'trial_start' else 0.0
        for nid, time, lane, target, hold, blocked in ev.notes:
            trial.judge.add(NoteSpec(nid, origin + time, lane_of(lane), target, hold, blocked))

    def _sample(self, ev: _StateEv) -> list[Record]:
        out: list[Record] = []
        # Tick bookkeeping: a re-published state (same tick and stamp) counts once; a jump
        # in the tick means states were lost before they reached us.
        last = self._last_tick
        if last is not None:
            if ev.tick == last[0] and ev.t == last[1]:
                self.duplicates += 1
                return out
            if ev.tick > last[0] + 1:
                self.missing_ticks += ev.tick - last[0] - 1
        self._last_tick = (ev.tick, ev.t)
        if not self.names:
            self.names = ev.names
            self.robot = ev.robot
            sensor_names = tuple(n for n, _ in ev.sensors)
            wanted = tuple(c.strip() for c in self.config.force_channels.split(',')
                           if c.strip())
            chosen = wanted or sensor_names
            self.channels = tuple(c for c in chosen if c in sensor_names)
            self._session = TrackingAccumulator(len(self.names))
            self._session_signals = _Signals(len(self.names))
            self._session_sensor_max = [-math.inf] * len(self.channels)
            self._session_sensor_work = [0.0] * len(self.channels)
        elif ev.names != self.names:
            self._count_reject('robot_state', f'joint names changed from {self.names} to '
                               f'{ev.names}')
            return out
        tgt = self._target
        if tgt is None or not tgt.active:
            return out
        if ev.t - tgt.t > self.config.max_target_age:
            # The targets of the ticks in between never arrived (a reader that fell behind
            # its writer's history): pairing with this old one would score a phantom error.
            self.unpaired += 1
            return out
        ref = self._match_target(tgt)
        task_error = self._task_error(tgt, ev) if ref is None else None
        if ref is None and task_error is None:
            self.untracked += 1
            return out
        if self._trial is None or self._trial.index != tgt.trial:
            if self._trial is not None:
                out += self._close_trial()
            self._open_trial(tgt.trial, ev.t)
        trial = self._trial
        assert trial is not None
        trial.end = ev.t
        assistance = self._assistance()
        effort = np.concatenate((ev.effort, ev.interaction))
        power = ev.effort * ev.velocity if ev.velocity.size else None
        assert self._session_signals is not None
        trial.signals.update(effort, power, assistance)
        self._session_signals.update(effort, power, assistance)
        if ref is None:
            # Task-space target: the hand's error and the efforts; no joint tracking.
            assert task_error is not None
            trial.signals.update_task(tgt.names, task_error)
            self._session_signals.update_task(tgt.names, task_error)
            return out
        torque, kind = (assistance, 'assistance') if (
            assistance is not None and self.config.torque_source == 'assistance') \
            else (ev.effort, 'effort')
        trial.torque_kinds.add(kind)
        # Cycle boundary (segment index or known period) before storing the new sample.
        seg = (tgt.segment if self.config.cycle_period <= 0.0
               else int(math.floor((ev.t - trial.start) / self.config.cycle_period + 1e-9)))
        if trial.seg and seg != trial.seg[-1]:
            out.append(self._cycle_record(trial, ev.t))
            trial.cycle_start = len(trial.t)
        trial.t.append(ev.t)
        trial.pos.append(ev.position)
        trial.ref.append(ref)
        trial.torque.append(torque)
        trial.seg.append(seg)
        trial.tracking.update(ref, ev.position, ev.interaction)
        error = ref - ev.position
        trial.last_error = error
        seg_acc = trial.segments.get(tgt.segment)
        if seg_acc is None:
            seg_acc = trial.segments[tgt.segment] = SignalAccumulator(2 * len(self.names))
        seg_acc.update(np.concatenate((error, torque)))
        assert self._session is not None
        self._session.update(ref, ev.position, ev.interaction)
        sensors = dict(ev.sensors)
        theta0 = float(ev.position[0])
        for i, ch in enumerate(self.channels):
            f = sensors.get(ch, math.nan)
            if math.isnan(f):
                continue
            trial.sensor_max[i] = max(trial.sensor_max[i], f)
            self._session_sensor_max[i] = max(self._session_sensor_max[i], f)
            if trial.prev_theta0 is not None:
                trial.sensor_work[i] += f * (theta0 - trial.prev_theta0)
            if self._session_prev0 is not None:
                self._session_sensor_work[i] += f * (theta0 - self._session_prev0)
        trial.prev_theta0 = theta0
        self._session_prev0 = theta0
        if trial.notes_seen and len(self.names) > max(self.config.finger_joints):
            fj = self.config.finger_joints
            pos = np.array([ev.position[j] for j in fj])
            force = np.array([ev.interaction[j] for j in fj])
            for o in trial.judge.update(ev.t, pos, force):
                out.append(self._note_record(o))
        self._add_series(ev, ref, trial.index)
        return out

    def _count_reject(self, key: str, why: str) -> None:
        self.rejected[key] = self.rejected.get(key, 0) + 1
        if len(self.reject_examples) < 20:
            self.reject_examples.append(f'{key}: {why}')

    def _match_target(self, tgt: _TargetEv) -> FloatArray | None:
        if not tgt.joint_space:
            return None
        if tgt.names == self.names:
            return tgt.position
        lookup = dict(zip(tgt.names, tgt.position, strict=True))
        if not all(n in lookup for n in self.names):
            return None
        return np.array([lookup[n] for n in self.names])

    def _task_error(self, tgt: _TargetEv, ev: _StateEv) -> FloatArray | None:
        """target - hand position over the target's task coordinates, None without them."""
        if tgt.joint_space or not tgt.names or not ev.task_names:
            return None
        if tgt.names == ev.task_names:
            return tgt.position - ev.task_position
        lookup = dict(zip(ev.task_names, ev.task_position, strict=True))
        if not all(n in lookup for n in tgt.names):
            return None
        hand: FloatArray = np.array([lookup[n] for n in tgt.names], dtype=np.float64)
        return tgt.position - hand

    def _assistance(self) -> FloatArray | None:
        """The last controller/status assistance effort in joint order (None until a status
        with every joint arrives); aligned once per status message."""
        st = self._status
        if st is None:
            return None
        cached_for, aligned = self._aligned
        if cached_for is st:
            return aligned
        aligned = None
        if st.assistance.size:
            if st.names == self.names:
                aligned = st.assistance
            else:
                lookup = dict(zip(st.names, st.assistance, strict=True))
                if all(n in lookup for n in self.names):
                    aligned = np.array([lookup[n] for n in self.names])
        self._aligned = (st, aligned)
        return aligned

    def _add_series(self, ev: _StateEv, ref: FloatArray, trial: int) -> None:
        if ev.t < self._series_next:
            return
        self._series_next = ev.t + self.config.series_dt
        s = self._series
        s['t'].append(ev.t)
        s['trial'].append(trial)
        s['position'].append(ev.position.tolist())
        s['target'].append(ref.tolist())
        s['effort'].append(ev.effort.tolist())
        st = self._status
        if st is not None and st.assistance.size == len(st.names):
            lookup = dict(zip(st.names, st.assistance, strict=True))
            s['assistance'].append([float(lookup.get(n, math.nan)) for n in self.names])
        else:
            s['assistance'].append([math.nan] * len(self.names))
        s['interaction'].append(ev.interaction.tolist())

    def _open_trial(self, index: int, t0: float) -> None:
        # Session work is the sum of the trials' work: no increment across the pause.
        self._session_prev0 = None
        if self._session is not None:
            self._session.break_path()
        self._trial = _Trial(index, t0, self.names, self.channels, NoteJudge(self.judge_config))
        pending, self._pending_notes = self._pending_notes, []
        for ev in pending:
            self._add_notes(ev)

    def _note_record(self, o: NoteOutcome) -> Record:
        self.outcomes.append(o)
        v = _Values()
        v.add('note.hit', 1.0 if o.hit else 0.0, '1')
        v.add('note.blocked', 1.0 if o.blocked else 0.0, '1')
        v.add('note.timing_error', o.timing_error, 's')
        v.add('note.position_error', o.position_error, 'm')
        v.add('note.peak_force.index', o.peak_force[0], 'N')
        v.add('note.peak_force.middle', o.peak_force[1], 'N')
        v.add('note.effort', o.effort, '1')
        v.add('note.individuation', o.individuation, '1')
        v.add('success_rate', o.success_rate, '1')
        rec = v.record(Scope.NOTE, o.id, o.judged_at, o)
        self.records.append(rec)
        return rec

    def _cycle_record(self, trial: _Trial, t_end: float) -> Record:
        lo = trial.cycle_start
        pos = np.array(trial.pos[lo:])
        ref = np.array(trial.ref[lo:])
        tq = np.array(trial.torque[lo:])
        e = ref - pos
        v = _Values()
        v.add('cycle.duration', t_end - trial.t[lo], 's')
        ju, _ = self._units()
        for j, n in enumerate(self.names):
            v.add(f'cycle.error_rms.{n}', float(np.sqrt(np.mean(e[:, j] ** 2))), ju)
            v.add(f'cycle.torque_peak.{n}', float(np.max(np.abs(tq[:, j]))), self._eu())
        rec = v.record(Scope.CYCLE, trial.seg[-1], t_end)
        self.records.append(rec)
        return rec

    def _units(self) -> tuple[str, bool]:
        linear = self.robot in LINEAR_ROBOTS
        return ('m' if linear else 'rad'), linear

    def _eu(self) -> str:
        return 'N' if self.robot in LINEAR_ROBOTS else 'N*m'

    def _tracking_values(self, v: _Values, acc: TrackingAccumulator,
                         sensor_max: Sequence[float], sensor_work: Sequence[float]) -> None:
        ju, linear = self._units()
        eu = self._eu()
        cols = {
            'motor_function_index': (acc.motor_function_index(), '1'),
            'rom_max': (acc.rom_max(), ju),
            'rom_min': (acc.rom_min(), ju),
            'strength': (acc.strength(), eu),
            'work': (acc.work(), 'J'),
            'position_error_rms': (acc.error_rms(), ju),
            'position_error_max': (acc.error_max(), ju),
            'position_error_mean_abs': (acc.error_mean_abs(), ju),
        }
        for key, (vals, unit) in cols.items():
            for n, x in zip(self.names, vals, strict=True):
                v.add(f'{key}.{n}', x, unit)
        if not linear:
            for key in ('position_error_rms', 'position_error_max', 'rom_max'):
                vals, _ = cols[key]
                for n, x in zip(self.names, vals, strict=True):
                    v.add(f'{key}_deg.{n}', x * RAD2DEG, 'deg')
        for ch, smax, w in zip(self.channels, sensor_max, sensor_work, strict=True):
            v.add(f'strength_index.{ch}', smax if math.isfinite(smax) else math.nan, 'N')
            v.add(f'work_index.{ch}', w, 'N*rad' if not linear else 'J')

    def _signal_values(self, v: _Values, sig: _Signals) -> None:
        """Effort, power, assistance and task-space error of a scope, at the full rate."""
        eu, n = self._eu(), len(self.names)
        if sig.effort.count:
            rms, peak, mean = sig.effort.rms(), sig.effort.max_abs(), sig.effort.mean()
            for j, name in enumerate(self.names):
                v.add(f'effort_rms.{name}', rms[j], eu)
                v.add(f'effort_max.{name}', peak[j], eu)
            for j, name in enumerate(self.names):
                v.add(f'interaction_mean.{name}', mean[n + j], eu)
                v.add(f'interaction_rms.{name}', rms[n + j], eu)
        if sig.power.count:
            for name, p in zip(self.names, sig.power.mean_abs(), strict=True):
                v.add(f'motor_power.{name}', p, 'W')
        if sig.assistance.count:
            for name, a in zip(self.names, sig.assistance.rms(), strict=True):
                v.add(f'assistance_rms.{name}', a, eu)
        task = sig.task
        if task is not None and task.count:
            # Coordinates are m except orientation (yaw, ...) in rad; the distance is meant
            # for position coordinates (the project's task spaces: x, y[, z]).
            rms, peak = task.rms(), task.max_abs()
            v.add('task_samples', task.count, '1')
            v.add('task_error_rms', rms[0], 'm')
            v.add('task_error_max', peak[0], 'm')
            for k, c in enumerate(sig.task_names):
                unit = 'rad' if c in ('roll', 'pitch', 'yaw') else 'm'
                v.add(f'task_error_rms.{c}', rms[1 + k], unit)
                v.add(f'task_error_max.{c}', peak[1 + k], unit)

    def _segment_values(self, v: _Values, trial: _Trial) -> None:
        """Per Target.segment error and torque peak, and the error at the trial's end."""
        ju, _ = self._units()
        eu, n = self._eu(), len(self.names)
        for k in sorted(trial.segments):
            acc = trial.segments[k]
            rms, peak = acc.rms(), acc.max_abs()
            for j, name in enumerate(self.names):
                v.add(f'segment{k}.error_rms.{name}', rms[j], ju)
                v.add(f'segment{k}.torque_peak.{name}', peak[n + j], eu)
        if trial.last_error is not None:
            for name, e in zip(self.names, trial.last_error, strict=True):
                v.add(f'final_error.{name}', abs(float(e)), ju)

    def _note_values(self, v: _Values, outcomes: Sequence[NoteOutcome]) -> None:
        if not outcomes:
            return
        units = {'success_rate': '1', 'success_rate_overall': '1', 'effort_mean': '1'}
        for k, x in note_summary(outcomes, self.judge_config).items():
            v.add(k, x, units.get(k, '1' if k.startswith('individuation.') else 'notes'))

    def _trial_values(self, trial: _Trial, now: float, with_cycles: bool
                      ) -> tuple[_Values, dict[str, Any]]:
        v = _Values()
        v.add('samples', trial.tracking.count, '1')
        v.add('duration', trial.end - trial.start, 's')
        self._tracking_values(v, trial.tracking, trial.sensor_max, trial.sensor_work)
        self._signal_values(v, trial.signals)
        self._segment_values(v, trial)
        t1 = math.inf if trial is self._trial else trial.end
        v.add('assistance_count', self.assistance.count(trial.start, t1), '1')
        v.add('assistance_time', self.assistance.duration(now, trial.start, t1), 's')
        self._note_values(v, trial.judge.outcomes)
        cycles: dict[str, Any] = {}
        if with_cycles:
            cycles = self._cycle_stats(trial, v)
        return v, cycles

    def _cycle_stats(self, trial: _Trial, v: _Values) -> dict[str, Any]:
        if len(trial.t) < 2:
            return {}
        t = np.asarray(trial.t)
        if self.config.cycle_period > 0.0:
            ranges = segment_by_period(t, self.config.cycle_period, trial.start)
        else:
            ranges = segment_by_index(np.asarray(trial.seg))
        if len(ranges) < 2:
            return {}
        ends = [float(t[stop]) if stop < t.size else None for _, stop in ranges]
        durations = [(e if e is not None else float(t[stop - 1])) - float(t[start])
                     for (start, stop), e in zip(ranges, ends, strict=True)]
        med = float(np.median(durations))
        keep = [i for i, (r, d) in enumerate(zip(ranges, durations, strict=True))
                if d >= self.config.min_cycle_fraction * med and r[1] - r[0] >= 2]
        if len(keep) < 2:
            return {}
        pos, ref, tq = np.asarray(trial.pos), np.asarray(trial.ref), np.asarray(trial.torque)
        ju, _ = self._units()
        out: dict[str, Any] = {'torque_source': '+'.join(sorted(trial.torque_kinds)),
                               'joints': {}}
        v.add('cycles', len(keep), '1')
        for j, n in enumerate(self.names):
            # 0 % is a cycle's first sample, 100 % its last (seed 004: k = 1 .. N of the
            # cycle's own data), the same for every cycle including the last one.
            cyc = [Cycle(t[a:b], pos[a:b, j], ref[a:b, j], tq[a:b, j])
                   for a, b in (ranges[i] for i in keep)]
            stats = cycle_statistics(cyc)
            out['joints'][n] = stats.as_dict()
            v.add(f'cycle_rms_ref_vs_mean.{n}', stats.rms_ref_vs_mean, ju)
            v.add(f'cycle_mean_rms.{n}', stats.mean_cycle_rms, ju)
            v.add(f'cycle_sd_rms.{n}', stats.sd_cycle_rms, ju)
            v.add(f'cycle_torque_rms.{n}', stats.torque_rms, self._eu())
        return out

    def _close_trial(self) -> list[Record]:
        trial = self._trial
        assert trial is not None
        out: list[Record] = []
        for o in trial.judge.finish():
            out.append(self._note_record(o))
        if len(trial.t) > trial.cycle_start and self.config.cycle_period <= 0.0 and \
                len(set(trial.seg)) > 1:
            out.append(self._cycle_record(trial, trial.end))
        v, cycles = self._trial_values(trial, trial.end, with_cycles=True)
        rec = v.record(Scope.TRIAL, trial.index, trial.end)
        self.records.append(rec)
        out.append(rec)
        self.trials.append({'index': trial.index, 'start': trial.start, 'end': trial.end,
                            'metrics': v.metrics(), 'units': v.units(), 'cycles': cycles})
        self._trial = None
        return out

    # --- output ---------------------------------------------------------------------------
    def finish(self) -> list[Record]:
        """Process everything buffered, close the open trial, emit the SESSION record."""
        if self.finished:
            return []
        out = self._release(math.inf)
        if self._trial is not None:
            out += self._close_trial()
        out.append(self._session_record())
        self.finished = True
        return out

    def _session_values(self) -> _Values:
        v = _Values()
        now = self.last_time if not math.isnan(self.last_time) else 0.0
        v.add('trials', len(self.trials) + (1 if self._trial is not None else 0), '1')
        if self._session is not None:
            v.add('samples', self._session.count, '1')
            self._tracking_values(v, self._session, self._session_sensor_max,
                                  self._session_sensor_work)
        if self._session_signals is not None:
            self._signal_values(v, self._session_signals)
        v.add('assistance_count', self.assistance.count(), '1')
        v.add('assistance_time', self.assistance.duration(now), 's')
        if self._sup is not None:
            v.add('assistance_count_reported', self._sup.assistance_count, '1')
            v.add('assistance_time_reported', self._sup.assistance_time, 's')
        self._note_values(v, self.outcomes)
        return v

    def _session_record(self) -> Record:
        rec = self._session_values().record(Scope.SESSION, 0, self.last_time)
        self.records.append(rec)
        return rec

    def snapshot(self) -> Record:
        """PERIODIC record: the open trial so far, or the session when none is open."""
        now = self.last_time if not math.isnan(self.last_time) else 0.0
        if self._trial is not None:
            v, _ = self._trial_values(self._trial, now, with_cycles=False)
            return v.record(Scope.PERIODIC, self._trial.index, now)
        return self._session_values().record(Scope.PERIODIC, 0, now)

    def summary(self) -> dict[str, Any]:
        """The whole session as JSON-ready data (NaN -> None), as if the stream ended now."""
        done = self
        if not self.finished:
            done = self._clone()
            done.finish()
        out: dict[str, Any] = json_safe(done._summary_dict())
        return out

    def _clone(self) -> SessionAnalyzer:
        """A copy that can be finished without touching this one. Cheap: containers are
        copied, the immutable events, records and sample arrays inside them are shared."""
        out = copy.copy(self)
        out._heap = list(self._heap)
        out._newest_tick = dict(self._newest_tick)
        out.received, out.rejected = dict(self.received), dict(self.rejected)
        out.reject_examples, out.skipped = list(self.reject_examples), dict(self.skipped)
        out.assistance = copy.deepcopy(self.assistance)
        out._trial = self._trial.clone() if self._trial is not None else None
        out._pending_notes = list(self._pending_notes)
        out.trials, out.records, out.outcomes = (list(self.trials), list(self.records),
                                                 list(self.outcomes))
        out._session = self._session.clone() if self._session is not None else None
        out._session_signals = (self._session_signals.clone()
                                if self._session_signals is not None else None)
        out._session_sensor_max = list(self._session_sensor_max)
        out._session_sensor_work = list(self._session_sensor_work)
        out._series = {k: list(v) for k, v in self._series.items()}
        return out

    def _summary_dict(self) -> dict[str, Any]:
        session = self.records[-1] if self.records and \
            self.records[-1].scope is Scope.SESSION else self._session_record()
        ju, _ = self._units()
        dists: dict[str, Any] = {}
        if len(self.trials) >= 1:
            keys = [k for k in self.trials[0]['metrics']]
            for k in keys:
                vals = [tr['metrics'].get(k, math.nan) for tr in self.trials]
                finite = [x for x in vals if x is not None and math.isfinite(x)]
                if finite:
                    dists[k] = box_stats(finite).as_dict()
        sup = self._sup
        eps = [[e.start, e.end if e.end is not None else self.last_time]
               for e in self.assistance.episodes]
        return {
            'format': FORMAT,
            'robot': self.robot,
            'joints': list(self.names),
            'joint_unit': ju,
            'effort_unit': self._eu(),
            'force_channels': list(self.channels),
            'session_id': sup.session_id if sup else '',
            'protocol': sup.protocol if sup else '',
            'subject_id': sup.subject_id if sup else '',
            'time': {'first': self.first_time, 'last': self.last_time},
            'session': {'metrics': dict(zip(session.names, session.values, strict=True)),
                        'units': dict(zip(session.names, session.units, strict=True))},
            'trials': self.trials,
            'distributions': dists,
            'notes': [o.as_dict() for o in self.outcomes],
            'success_curve': [[o.time, o.success_rate] for o in self.outcomes
                              if not o.blocked],
            'assistance_episodes': eps,
            'series': self._series,
            'records': [r.as_dict() for r in self.records],
            'input': {'received': self.received, 'rejected': self.rejected,
                      'reject_examples': self.reject_examples, 'skipped_topics': self.skipped,
                      'late': self.late, 'untracked_samples': self.untracked,
                      'unpaired_samples': self.unpaired,
                      'missing_ticks': self.missing_ticks,
                      'duplicate_states': self.duplicates,
                      # Newest stamp received per per-tick stream (s; None: none yet): how
                      # far the input reached when this summary was taken.
                      'newest': {k.name.lower(): (v if math.isfinite(v) else None)
                                 for k, v in self._newest_tick.items()}},
            'config': {'analyzer': _config_dict(self.config),
                       'notes': _config_dict(self.judge_config)},
        }


def _config_dict(cfg: Any) -> dict[str, Any]:
    from dataclasses import asdict
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()}


def json_safe(obj: Any) -> Any:
    """Copy of ``obj`` with NaN/inf floats as None and numpy values as Python ones."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
