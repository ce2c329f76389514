"""SessionAnalyzer: every metric of a session from a stream of (topic, time, message) events.

The live ``metrics_node`` and the offline ``rehab-analyze`` feed the same analyzer, so a live
summary equals the offline one by construction. Messages are duck-typed on the attribute
names of the rehab_interfaces messages (rclpy messages and rosbags dataclasses both work).

Ordering. Live, the node sees each topic in publication order but topics interleave by
arrival; a bag interleaves them by the recorder's receive time. So that both give the same
answer, events are processed in the order of their *header stamps* (ties: supervisor state,
notes, controller status, target, robot state, effort command, then arrival): each event
waits in a reorder buffer until the newest stamp seen, and the newest stamp of each per-tick
stream (robot_state, target, and effort_command once one has come), are
``reorder_horizon`` seconds later (a stalled stream holds the rest back at most
``max_wait``). An event that comes later than that is dropped and counted
as ``late``. Stamps are taken as they are (the event time given with a message is not used
for ordering: live it is the node clock, offline the recorder's wall clock).

Pairing. A robot_state sample at stamp t is paired with the latest target (and controller
status, of the same trial) stamped at or before t; in lock-step the trajectory answers the
state of tick k with a target of the same stamp, so the pairing is exact. Only samples whose
target is ``active`` count, and only against a target at most ``max_target_age`` older (a
reader that lost the targets in between must not score the old one: counted as
``unpaired``).
``Target.trial`` changes open a new trial, the supervisor's DONE closes it;
``Target.segment`` changes (or the known ``cycle_period``) delimit movement cycles.

Every scored sample also feeds, at the full rate, the effort figures of its scope (trial and
session): applied actuator effort RMS / max, mean |effort x velocity|, interaction, the
controller's assistance effort; joint-space samples the per-segment error and torque peak
and the final error. A task-space target (``Target.space`` TASK) is scored against the
state's ``task_position`` (``task_error_*``) and feeds no joint tracking metric; a target
that matches neither the joints nor the task coordinates counts as ``untracked``.

Force channels (seed 000 S and W) each do work along their own joint or task coordinate
(:mod:`rehab_metrics.core.channels`). The ``effort_command`` messages of an open trial give
the commanded effort's quality per joint (:func:`rehab_metrics.core.metrics.effort_quality`)
at the trial's end and in the summary. Blocked notes are normalised by the subject's
isometric maximum: the judge configuration's, else one given with
:meth:`SessionAnalyzer.use_isometric_max` (session metadata), else the peak push measured in
a trial of ``Target.kind`` 'isometric'; unknown, the effort is NaN.

Validation. The rules that make a message malformed live in the row validators
(:func:`state_events`, :func:`target_events`, ...), applied to one message by :meth:`feed`
and to many at once by the offline bulk path (:meth:`feed_parsed`), so both reject the same
messages with the same reason.
"""

from __future__ import annotations

import copy
import enum
import heapq
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from rehab_metrics.core.channels import (
    ANGULAR_TASK,
    ChannelSpec,
    parse_overrides,
    resolve_channels,
    work_unit,
)
from rehab_metrics.core.cycles import Cycle, cycle_statistics, segment_by_index, segment_by_period
from rehab_metrics.core.metrics import (
    AssistanceTracker,
    FloatArray,
    SignalAccumulator,
    TrackingAccumulator,
    box_stats,
    effort_quality,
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
from rehab_sim.core.robots import UnknownRobotError, get_robot

__all__ = [
    'AnalyzerConfig',
    'Kind',
    'Record',
    'Scope',
    'SessionAnalyzer',
    'classify_topic',
    'effort_events',
    'json_safe',
    'parse_message',
    'state_events',
    'stamps',
    'status_events',
    'supervisor_events',
    'target_events',
]

FORMAT = 'rehab-metrics/1'
RAD2DEG = 180.0 / math.pi
STATE_ASSISTING = 4   # rehab_interfaces/SessionState.STATE_ASSISTING
STATE_DONE = 7        # rehab_interfaces/SessionState.STATE_DONE
SPACE_JOINT = 0       # rehab_interfaces/Target.SPACE_JOINT
LINEAR_ROBOTS = ('finger', 'parallel4')
STAGE_ROWS = 4096     # scored samples staged before they are added to the accumulators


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
    EFFORT_COMMAND = 5


# Plain module constants: Enum attribute access is slow on a 1 kHz path.
_RS, _TG, _NT, _SV, _ST, _EC = (Kind.ROBOT_STATE, Kind.TARGET, Kind.NOTES, Kind.SUPERVISOR,
                                Kind.STATUS, Kind.EFFORT_COMMAND)

_KEYS = {k: k.name.lower() for k in Kind}

_TOPICS = {
    'robot_state': Kind.ROBOT_STATE,
    'target': Kind.TARGET,
    'notes': Kind.NOTES,
    'supervisor/state': Kind.SUPERVISOR,
    'controller/status': Kind.STATUS,
    'effort_command': Kind.EFFORT_COMMAND,
}
# Topics of a session that the analyzer knows but does not need (outputs it recomputes,
# tool topics). They are skipped without a notice.
DERIVED_TOPICS = ('metrics', 'note_result', 'joint_states', 'interaction_wrench',
                  'disturbance', '/clock', '/diagnostics', '/rosout', '/parameter_events',
                  'session/metadata')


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
    force_coordinates: str = _p('', "which joint or task coordinate each force channel does "
                                "work along, 'channel:coordinate[:N|N*m], ...'; channels not "
                                'listed follow rehab_metrics.core.channels.SENSOR_CHANNELS, '
                                'then their name (<joint>_force, <joint>_torque)', '')
    effort_bandwidth: float = _p(10.0, 'effort quality: command variance above this '
                                 'frequency is not the movement (effort_hf_power_share)', 'Hz',
                                 (0.0, 1e6))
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
        parse_overrides(self.force_coordinates)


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
# NamedTuples: the offline path builds one per message of a long bag, and a tuple is the
# cheapest immutable record Python builds.

class _StateEv(NamedTuple):
    t: float
    tick: int
    names: tuple[str, ...]
    robot: str
    position: FloatArray
    velocity: FloatArray          # empty when the driver does not report it
    effort: FloatArray
    interaction: FloatArray
    sensor_names: tuple[str, ...]
    sensor_values: FloatArray     # indexed like sensor_names
    task_names: tuple[str, ...]
    task_position: FloatArray     # indexed like task_names (empty without task space)


class _TargetEv(NamedTuple):
    t: float
    names: tuple[str, ...]
    position: FloatArray
    active: bool
    segment: int
    trial: int
    joint_space: bool
    kind: str = ''                # generator: sinusoid, ..., 'isometric' (a measurement)


class _EffortEv(NamedTuple):
    t: float
    names: tuple[str, ...]
    effort: FloatArray


class _NotesEv(NamedTuple):
    t: float
    notes: tuple[tuple[int, float, int, float, float, bool], ...]


class _SupEv(NamedTuple):
    t: float
    state: int
    assistance_count: int
    assistance_time: float
    session_id: str
    protocol: str
    subject_id: str


class _StatusEv(NamedTuple):
    t: float
    names: tuple[str, ...]
    assistance: FloatArray


Rows = NDArray[np.float64]   # (messages, values): one field of many messages
_EMPTY: FloatArray = np.zeros(0)
_EMPTY.flags.writeable = False


def _stamp(msg: Any) -> float:
    try:
        st = msg.header.stamp
        t = float(st.sec) + float(st.nanosec) * 1e-9
    except AttributeError as exc:
        raise MalformedMessageError(f'no header.stamp ({exc})') from exc
    # The stamp is used as is, even 0 (tick 0 of a sim clock): falling back to the receive
    # time would mix clocks (sim stamps, wall-clock bag log times) and differ live/offline.
    return t


def stamps(sec: NDArray[Any], nanosec: NDArray[Any]) -> list[float]:
    """Stamp times (s) of many messages, computed as :func:`_stamp` does for one."""
    out: list[float] = (sec.astype(np.float64) + nanosec.astype(np.float64) * 1e-9).tolist()
    return out


def _field(msg: Any, name: str) -> Rows:
    """One message's float field as a 1-row matrix for the row validators below."""
    try:
        a = np.asarray(getattr(msg, name), dtype=np.float64).ravel()
    except (AttributeError, TypeError, ValueError) as exc:
        raise MalformedMessageError(f'field {name!r} unreadable ({exc})') from exc
    return a[None, :]


def _optional_field(msg: Any, name: str) -> Rows:
    try:
        a = np.asarray(getattr(msg, name, ()), dtype=np.float64).ravel()
    except (TypeError, ValueError):
        a = np.zeros(0)
    return a[None, :]


def _names(msg: Any, attr: str = 'name') -> tuple[str, ...]:
    try:
        return tuple(str(s) for s in getattr(msg, attr))
    except (AttributeError, TypeError) as exc:
        raise MalformedMessageError(f'field {attr!r} unreadable ({exc})') from exc


# Row validators: the one home of the rules that make a message malformed. The live path
# applies them to one message (a 1-row matrix), the offline bulk path to every message of a
# layout at once; both give the same verdict and the same reason.

def _finite_rows(a: Rows) -> NDArray[np.bool_]:
    """Rows whose sum is finite: no NaN or inf (the one-message rule sums a field and
    checks the sum). Rows near the float limit are summed alone, exactly as one message."""
    if a.shape[1] == 0:
        return np.ones(a.shape[0], dtype=bool)
    ok: NDArray[np.bool_] = np.isfinite(a.sum(axis=1))
    for i in np.flatnonzero(ok & (np.abs(a).max(axis=1) > 1e300)).tolist():
        ok[i] = math.isfinite(float(a[i].sum()))
    return ok


class _Reasons:
    """First reason each row is malformed (None: not malformed)."""

    def __init__(self, n: int) -> None:
        self.why: list[str | None] = [None] * n
        self.bad = np.zeros(n, dtype=bool)

    def all(self, why: str) -> None:
        self.mark(np.ones(len(self.why), dtype=bool), why)

    def mark(self, rows: NDArray[np.bool_], why: str) -> None:
        for i in np.flatnonzero(rows & ~self.bad).tolist():
            self.why[i] = why
        self.bad |= rows

    def required(self, name: str, a: Rows, n: int, allow_empty: bool = False) -> Rows:
        """A field that must hold ``n`` finite values (or none, with ``allow_empty``)."""
        if allow_empty and a.shape[1] == 0:
            return a
        if a.shape[1] != n:
            self.all(f'field {name!r} has {a.shape[1]} values for {n} names')
        else:
            self.mark(~_finite_rows(a), f'field {name!r} holds NaN or inf')
        return a


def _optional_rows(a: Rows, n: int) -> NDArray[np.bool_]:
    """Rows where a field the metrics can do without is usable (n finite values)."""
    if a.shape[1] != n:
        return np.zeros(a.shape[0], dtype=bool)
    return _finite_rows(a)


def state_events(t: Sequence[float], tick: Sequence[int], robot: str, names: tuple[str, ...],
                 position: Rows, velocity: Rows, effort: Rows, interaction: Rows,
                 sensor_names: tuple[str, ...], sensor_values: Rows,
                 task_names: tuple[str, ...], task_position: Rows) -> list[Any]:
    """robot_state events of many messages sharing names and array lengths: per message the
    event, or the reason (str) it is malformed."""
    rows = len(t)
    r = _Reasons(rows)
    n = len(names)
    if not names:
        r.all('robot_state has no joint names')
    r.required('position', position, n)
    r.required('effort', effort, n, allow_empty=True)
    r.required('interaction', interaction, n, allow_empty=True)
    r.required('sensor_value', sensor_values, len(sensor_names))
    if r.bad.all():
        return list(r.why)
    vel_ok = _optional_rows(velocity, n).tolist()
    task_ok = (_optional_rows(task_position, len(task_names)).tolist() if task_names
               else [False] * rows)
    eff = effort if effort.shape[1] else np.zeros((rows, n))
    inter = interaction if interaction.shape[1] else np.zeros((rows, n))
    out: list[Any] = list(r.why)
    for i in np.flatnonzero(~r.bad).tolist():
        task = task_ok[i]
        out[i] = _StateEv(t[i], tick[i], names, robot, position[i],
                          velocity[i] if vel_ok[i] else _EMPTY, eff[i], inter[i],
                          sensor_names, sensor_values[i], task_names if task else (),
                          task_position[i] if task else _EMPTY)
    return out


def target_events(t: Sequence[float], names: tuple[str, ...], position: Rows,
                  active: Sequence[bool], segment: Sequence[int], trial: Sequence[int],
                  space: Sequence[int], kind: str = '') -> list[Any]:
    """target events (or reasons) of many messages sharing names, lengths and kind."""
    r = _Reasons(len(t))
    r.required('position', position, len(names))
    out: list[Any] = list(r.why)
    for i in np.flatnonzero(~r.bad).tolist():
        out[i] = _TargetEv(t[i], names, position[i], bool(active[i]), int(segment[i]),
                           int(trial[i]), int(space[i]) == SPACE_JOINT, kind)
    return out


def effort_events(t: Sequence[float], names: tuple[str, ...], effort: Rows) -> list[Any]:
    """effort_command events (or reasons) of many messages sharing names and lengths."""
    r = _Reasons(len(t))
    r.required('effort', effort, len(names))
    out: list[Any] = list(r.why)
    for i in np.flatnonzero(~r.bad).tolist():
        out[i] = _EffortEv(t[i], names, effort[i])
    return out


def status_events(t: Sequence[float], names: tuple[str, ...], assistance: Rows) -> list[Any]:
    """controller/status events (or reasons) of many messages sharing names and lengths."""
    r = _Reasons(len(t))
    r.required('assistance_effort', assistance, len(names), allow_empty=True)
    out: list[Any] = list(r.why)
    for i in np.flatnonzero(~r.bad).tolist():
        out[i] = _StatusEv(t[i], names, assistance[i])
    return out


def supervisor_events(t: Sequence[float], state: Sequence[int], assistance_count: Sequence[int],
                      assistance_time: Sequence[float], session_id: str, protocol: str,
                      subject_id: str) -> list[Any]:
    """supervisor/state events of many messages sharing their strings."""
    return [_SupEv(t[i], int(state[i]), int(assistance_count[i]), float(assistance_time[i]),
                   session_id, protocol, subject_id) for i in range(len(t))]


def _one(events: list[Any]) -> Any:
    ev = events[0]
    if isinstance(ev, str):
        raise MalformedMessageError(ev)
    return ev


def parse_message(kind: Kind, msg: Any) -> Any:
    """The validated event of one message of ``kind`` (raises MalformedMessageError)."""
    t = [_stamp(msg)]
    if kind is _RS:
        names = _names(msg)
        if not names:
            raise MalformedMessageError('robot_state has no joint names')
        pos = _field(msg, 'position')
        eff = _field(msg, 'effort')
        inter = _field(msg, 'interaction')
        snames = _names(msg, 'sensor_name')
        svals = _field(msg, 'sensor_value')
        tnames = tuple(str(s) for s in getattr(msg, 'task_name', ()) or ())
        tpos = _optional_field(msg, 'task_position') if tnames else np.zeros((1, 0))
        return _one(state_events(t, [int(getattr(msg, 'tick', 0))],
                                 str(getattr(msg, 'robot', '')), names, pos,
                                 _optional_field(msg, 'velocity'), eff, inter, snames, svals,
                                 tnames, tpos))
    if kind is _TG:
        names = _names(msg)
        pos = _field(msg, 'position')
        check = _Reasons(1)
        check.required('position', pos, len(names))
        if check.why[0] is not None:
            raise MalformedMessageError(check.why[0])
        try:
            fields = ([bool(msg.active)], [int(msg.segment)], [int(msg.trial)],
                      [int(msg.space)])
        except (AttributeError, TypeError, ValueError) as exc:
            raise MalformedMessageError(f'target fields unreadable ({exc})') from exc
        return _one(target_events(t, names, pos, *fields, kind=str(getattr(msg, 'kind', ''))))
    if kind is _EC:
        return _one(effort_events(t, _names(msg), _field(msg, 'effort')))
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
            if isinstance(exc, MalformedMessageError):
                raise
            raise MalformedMessageError(f'notes unreadable ({exc})') from exc
        return _NotesEv(t[0], tuple(notes))
    if kind is _SV:
        try:
            return supervisor_events(t, [int(msg.state)], [int(msg.assistance_count)],
                                     [float(msg.assistance_time)], str(msg.session_id),
                                     str(msg.protocol), str(msg.subject_id))[0]
        except (AttributeError, TypeError, ValueError) as exc:
            raise MalformedMessageError(f'supervisor state unreadable ({exc})') from exc
    names = _names(msg)
    return _one(status_events(t, names, _field(msg, 'assistance_effort')))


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

    def update_many(self, effort: FloatArray, power: FloatArray | None,
                    assistance: FloatArray | None) -> None:
        """Many samples: [effort | interaction] rows, effort x velocity rows of those with a
        velocity and assistance rows of those with a controller status (None: no row)."""
        self.effort.update_many(effort)
        if power is not None:
            self.power.update_many(power)
        if assistance is not None:
            self.assistance.update_many(assistance)

    def update_task(self, names: tuple[str, ...], error: FloatArray) -> None:
        if self.task is None:
            self.task_names = names
            self.task = SignalAccumulator(1 + len(names))
        elif names != self.task_names:
            return      # other task coordinates than the scope began with: not comparable
        dist = math.sqrt(float(np.dot(error, error)))
        self.task.update(np.concatenate(([dist], error)))


class _Stage:
    """Scored samples of the open trial not yet added to the accumulators.

    A sample only appends its arrays here; :meth:`SessionAnalyzer._flush` stacks them and
    adds them to the trial's and the session's accumulators at once, in sample order, before
    anything reads those (the accumulators fold in fixed batches, so when the stage is
    flushed never changes a number).
    """

    def __init__(self) -> None:
        self.effort: list[FloatArray] = []          # every scored sample
        self.inter: list[FloatArray] = []
        self.vel: list[FloatArray | None] = []      # None: the state has no velocity
        self.assist: list[FloatArray | None] = []   # None: no controller status yet
        self.ref: list[FloatArray] = []             # joint-space samples
        self.pos: list[FloatArray] = []
        self.jinter: list[FloatArray] = []
        self.torque: list[FloatArray] = []
        self.seg: list[int] = []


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
        self.last: tuple[FloatArray, FloatArray] | None = None   # (target, position)
        self.sensor_max = [-math.inf] * len(channels)
        self.sensor_work = [0.0] * len(channels)
        # per channel, the last value of the coordinate it does work along
        self.prev_coord: list[float | None] = [None] * len(channels)
        self.cmd_t: list[float] = []          # effort_command stamps (s) while open
        self.cmd: list[FloatArray] = []       # and their efforts, in command joint order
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
        out.prev_coord = list(self.prev_coord)
        out.cmd_t, out.cmd = list(self.cmd_t), list(self.cmd)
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
        # so holding states back (at most max_wait) costs nothing. The effort commands (the
        # third per-tick stream) are waited for once one has come: a robot without a
        # controller on the graph must not hold the analysis back.
        self._newest_tick: dict[Kind, float] = {Kind.ROBOT_STATE: -math.inf,
                                                Kind.TARGET: -math.inf,
                                                Kind.EFFORT_COMMAND: -math.inf}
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
        self._sidx: tuple[tuple[str, ...] | None, tuple[int, ...]] = (None, ())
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
        self._stage = _Stage()
        # controller/status assistance in joint order, for the status it was taken from
        self._aligned: tuple[_StatusEv | None, FloatArray | None] = (None, None)
        self._session_sensor_max: list[float] = []
        self._session_sensor_work: list[float] = []
        self._session_prev: list[float | None] = []
        self.channel_specs: tuple[ChannelSpec, ...] = ()
        # per channel: ('joint', index) | ('task', name) | ('', -1) = no coordinate
        self._coord_src: tuple[tuple[str, Any], ...] = ()
        self._tidx: tuple[tuple[str, ...] | None, tuple[int, ...]] = (None, ())
        # effort_command: the joints of the first command; stamps and efforts of those
        # that came while a trial was open (the session's figures are over the trials)
        self._cmd_names: tuple[str, ...] | None = None
        self._cmd_t: list[float] = []
        self._cmd: list[FloatArray] = []
        # the subject's isometric maximum [index, middle]: given from outside (session
        # metadata) or measured in an 'isometric' phase of the stream
        self._iso_given: tuple[tuple[float, ...], str] = ((), '')
        self._iso_measured = [-math.inf, -math.inf]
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
            ev = parse_message(kind, msg)
        except (MalformedMessageError, MetricInputError) as exc:
            self.rejected[key] = self.rejected.get(key, 0) + 1
            if len(self.reject_examples) < 20:
                self.reject_examples.append(f'{topic}: {exc}')
            return []
        return self._accept(kind, ev)

    def feed_parsed(self, items: Iterable[tuple[str, Kind, Any]]) -> list[Record]:
        """Take events already parsed from their messages, in arrival order: per item the
        topic, its kind and the event, or the reason (str) the message is malformed.

        The offline bulk path: the messages of a bag are decoded and validated many at a
        time (:func:`state_events` and its siblings, the same rules as :meth:`feed`), then
        fed here; the result is what :meth:`feed` of each message would give. The reorder
        buffer's work (which event is released after which arrival, in which order) is
        computed for the whole batch at once (:meth:`_batch_order`); a batch with an event
        that may come late goes event by event instead.
        """
        if self.finished:
            raise RuntimeError('the analyzer has finished; build a new one for more data')
        items = list(items)
        received = self.received
        for _topic, kind, _ev in items:
            key = _KEYS[kind]
            received[key] = received.get(key, 0) + 1
        order = self._batch_order(items)
        out: list[Record] = []
        if order is None:
            for topic, kind, ev in items:
                if isinstance(ev, str):
                    self._arrival_reject(topic, kind, ev)
                    continue
                recs = self._accept(kind, ev)
                if recs:
                    out += recs
            return out
        process = self._process
        for topic, kind, ev in order:
            if isinstance(ev, str):
                self._arrival_reject(topic, kind, ev)
            else:
                recs = process(kind, ev)
                if recs:
                    out += recs
        return out

    def _arrival_reject(self, topic: str, kind: Kind, why: str) -> None:
        key = _KEYS[kind]
        self.rejected[key] = self.rejected.get(key, 0) + 1
        if len(self.reject_examples) < 20:
            self.reject_examples.append(f'{topic}: {why}')

    def _batch_order(self, items: list[tuple[str, Kind, Any]]
                     ) -> list[tuple[str, Kind, Any]] | None:
        """The order :meth:`_accept` would process a batch in, without the heap, or None
        when an event of the batch may be late (then the caller goes event by event).

        With no late event, arrival step j (the j-th accepted event) raises the watermark to
        ``upto[j]`` (running maxima of the stamps, the same arithmetic as :meth:`_accept`),
        and an event is released at the first step whose watermark reaches its stamp (not
        before its own arrival); within a step the heap pops by (stamp, kind, arrival). So
        the processing order is the sort by (step, stamp, kind, arrival), arrival rejects
        counted before the releases of the step they arrive at. No event is late when each
        stamp is at least the largest stamp released before it arrives; this is checked,
        and the state (newest stamps, released stamp, what stays buffered) is set as the
        event-by-event path would leave it.
        """
        acc = [(k, ev) for _topic, k, ev in items if not isinstance(ev, str)]
        n = len(acc)
        if n == 0:
            return [it for it in items]
        t = np.array([ev.t for _, ev in acc], dtype=np.float64)
        kinds = np.array([int(k) for k, _ in acc], dtype=np.int64)
        nt = self._newest_tick
        ninf = -math.inf

        def running(x: FloatArray, start: float) -> FloatArray:
            out: FloatArray = np.maximum.accumulate(np.concatenate(([start], x)))[1:]
            return out

        newest = running(t, self._newest)
        n_rs = running(np.where(kinds == int(_RS), t, ninf), nt[_RS])
        n_tg = running(np.where(kinds == int(_TG), t, ninf), nt[_TG])
        n_ec = running(np.where(kinds == int(_EC), t, ninf), nt[_EC])
        low = np.minimum(np.minimum(newest, n_rs), n_tg)
        low = np.where(n_ec > ninf, np.minimum(low, n_ec), low)   # commands once seen
        upto = np.maximum(low - self.config.reorder_horizon, newest - self.config.max_wait)
        step = np.maximum(np.arange(n), np.searchsorted(upto, t, side='left'))
        heap = self._heap
        h_t = np.array([e[0] for e in heap], dtype=np.float64)
        h_step = np.searchsorted(upto, h_t, side='left')
        # largest stamp released up to each step (released stamps never decrease)
        top = np.full(n, ninf)
        for st, tt in ((step, t), (h_step, h_t)):
            sel = st < n
            np.maximum.at(top, st[sel], tt[sel])
        released = running(top, self._released)
        before = np.concatenate(([self._released], released[:-1]))
        if np.any(t < before):
            return None
        # (step, phase, stamp, kind, seq): arrival rejects (phase 0) before the releases
        seq0 = self._seq
        rows: list[tuple[int, int, float, int, int, tuple[str, Kind, Any]]] = []
        j = 0
        step_l = step.tolist()
        for item in items:
            if isinstance(item[2], str):
                rows.append((j, 0, 0.0, 0, 0, item))
            else:
                if step_l[j] < n:
                    rows.append((step_l[j], 1, item[2].t, int(item[1]), seq0 + j, item))
                j += 1
        keep = []
        for (ht, hk, hs, hev), st in zip(heap, h_step.tolist(), strict=True):
            if st < n:
                rows.append((st, 1, ht, hk, hs, ('', Kind(hk), hev)))
            else:
                keep.append((ht, hk, hs, hev))
        for (k, ev), st, sq in zip(acc, step_l, range(seq0, seq0 + n), strict=True):
            if st >= n:
                keep.append((ev.t, int(k), sq, ev))
        rows.sort(key=lambda r: r[:5])
        heapq.heapify(keep)
        self._heap = keep
        self._seq = seq0 + n
        self._newest = float(newest[-1])
        nt[_RS], nt[_TG], nt[_EC] = float(n_rs[-1]), float(n_tg[-1]), float(n_ec[-1])
        self._released = float(released[-1])
        return [r[5] for r in rows]

    def _accept(self, kind: Kind, ev: Any) -> list[Record]:
        """A valid event: into the reorder buffer, then release what the watermark allows."""
        if ev.t < self._released:
            self.late += 1
            if kind is _EC and ev.t > self._newest_tick[_EC]:
                # the command stream exists (and lags): wait for it from now on
                self._newest_tick[_EC] = ev.t
            return []
        heapq.heappush(self._heap, (ev.t, int(kind), self._seq, ev))
        self._seq += 1
        if ev.t > self._newest:
            self._newest = ev.t
        if kind is _RS or kind is _TG or kind is _EC:
            if ev.t > self._newest_tick[kind]:
                self._newest_tick[kind] = ev.t
        # Watermark: the per-tick streams must have reached a stamp before it is processed
        # (a burst of states must wait for its targets and commands), but a stream that
        # stalls holds the others back at most ``max_wait``.
        nt = self._newest_tick
        low = min(self._newest, nt[_RS], nt[_TG])
        if nt[_EC] > -math.inf:
            low = min(low, nt[_EC])
        upto = low - self.config.reorder_horizon
        upto = max(upto, self._newest - self.config.max_wait)
        if not self._heap or self._heap[0][0] > upto:
            return []
        return self._release(upto)

    def feed_all(self, events: Iterable[tuple[str, float, Any]]) -> list[Record]:
        out: list[Record] = []
        for topic, t, msg in events:
            out += self.feed(topic, t, msg)
        return out

    def _release(self, upto: float) -> list[Record]:
        out: list[Record] = []
        while self._heap and self._heap[0][0] <= upto:
            t, kind, _, ev = heapq.heappop(self._heap)
            self._released = t
            out += self._process(kind, ev)
        return out

    # --- processing -----------------------------------------------------------------------
    def _process(self, kind: int, ev: Any) -> list[Record]:
        """One released event of ``kind`` (a Kind value)."""
        if self.last_time != self.last_time:     # NaN: the first event
            self.first_time = ev.t
        self.last_time = ev.t
        if kind == _RS:
            return self._sample(ev)
        if kind == _TG:
            self._target = ev
        elif kind == _EC:
            self._command(ev)
        elif kind == _ST:
            self._status = ev
        elif kind == _SV:
            self._sup = ev
            self.assistance.update(ev.t, ev.state == STATE_ASSISTING)
            if ev.state == STATE_DONE and self._trial is not None:
                return self._close_trial()   # the exercise ended: the trial is complete
        else:
            self._add_notes(ev)
        return []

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
            sensor_names = ev.sensor_names
            wanted = tuple(c.strip() for c in self.config.force_channels.split(',')
                           if c.strip())
            chosen = wanted or sensor_names
            self.channels = tuple(c for c in chosen if c in sensor_names)
            self._setup_channels(ev)
            self._session = TrackingAccumulator(len(self.names))
            self._session_signals = _Signals(len(self.names))
            self._session_sensor_max = [-math.inf] * len(self.channels)
            self._session_sensor_work = [0.0] * len(self.channels)
            self._session_prev = [None] * len(self.channels)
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
        stage = self._stage
        stage.effort.append(ev.effort)
        stage.inter.append(ev.interaction)
        stage.vel.append(ev.velocity if ev.velocity.size else None)
        stage.assist.append(assistance)
        if len(stage.effort) >= STAGE_ROWS:
            self._flush()
            # This sample's effort rows went with that stage; its tracking rows (below) go
            # to the new one (they were appended to the flushed stage and lost: one sample
            # of P, ROM, S, W and the error per STAGE_ROWS when nothing read the analyzer).
            stage = self._stage
        if ref is None:
            # Task-space target: the hand's error and the efforts; no joint tracking.
            assert task_error is not None and self._session_signals is not None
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
        trial.last = (ref, ev.position)
        stage.ref.append(ref)
        stage.pos.append(ev.position)
        stage.jinter.append(ev.interaction)
        stage.torque.append(torque)
        stage.seg.append(tgt.segment)
        # Seed 000 S and W per force channel, each along its own coordinate (its joint, or
        # the task coordinate of its axis): W += f(k) * (c(k) - c(k-1)).
        svals = ev.sensor_values
        coords = self._coordinates(ev)
        prev_t, prev_s = trial.prev_coord, self._session_prev
        smax_t, smax_s = trial.sensor_max, self._session_sensor_max
        for i, j in enumerate(self._sensor_index(ev.sensor_names)):
            c = coords[i]
            f = float(svals[j]) if j >= 0 else math.nan
            if not math.isnan(f):
                if f > smax_t[i]:
                    smax_t[i] = f
                if f > smax_s[i]:
                    smax_s[i] = f
                p = prev_t[i]
                if p is not None and not math.isnan(w := f * (c - p)):
                    trial.sensor_work[i] += w
                p = prev_s[i]
                if p is not None and not math.isnan(w := f * (c - p)):
                    self._session_sensor_work[i] += w
            prev_t[i] = c
            prev_s[i] = c
        if tgt.kind == 'isometric' and len(self.names) > max(self.config.finger_joints):
            # the measurement phase before the game: each finger's maximal push
            iso = self._iso_measured
            for finger, j in enumerate(self.config.finger_joints):
                iso[finger] = max(iso[finger], float(ev.interaction[j]))
        if trial.notes_seen and len(self.names) > max(self.config.finger_joints):
            fj = self.config.finger_joints
            pos = np.array([ev.position[j] for j in fj])
            force = np.array([ev.interaction[j] for j in fj])
            for o in trial.judge.update(ev.t, pos, force):
                out.append(self._note_record(o))
        self._add_series(ev, ref, trial.index)
        return out

    def _flush(self) -> None:
        """Add the staged samples to the open trial's and the session's accumulators."""
        st = self._stage
        if not st.effort:
            return
        trial, session, sig = self._trial, self._session, self._session_signals
        assert trial is not None and session is not None and sig is not None
        self._stage = _Stage()
        eff = np.array(st.effort)
        rows = np.concatenate((eff, np.array(st.inter)), axis=1)   # [effort | interaction]
        moving = [i for i, v in enumerate(st.vel) if v is not None]
        power = (eff[moving] * np.array([st.vel[i] for i in moving])) if moving else None
        helped = [a for a in st.assist if a is not None]
        assist = np.array(helped) if helped else None
        for signals in (trial.signals, sig):
            signals.update_many(rows, power, assist)
        if not st.ref:
            return
        ref, pos, inter = np.array(st.ref), np.array(st.pos), np.array(st.jinter)
        trial.tracking.update_many(ref, pos, inter)
        session.update_many(ref, pos, inter)
        err_tq = np.concatenate((ref - pos, np.array(st.torque)), axis=1)
        segs = st.seg
        n2 = 2 * len(self.names)
        for k in dict.fromkeys(segs):
            acc = trial.segments.get(k)
            if acc is None:
                acc = trial.segments[k] = SignalAccumulator(n2)
            acc.update_many(err_tq if len(segs) == 1 or all(x == k for x in segs)
                            else err_tq[[i for i, x in enumerate(segs) if x == k]])

    def _setup_channels(self, ev: _StateEv) -> None:
        """Which coordinate each force channel does work along (core.channels)."""
        self.channel_specs = resolve_channels(self.robot, self.channels, self.names,
                                              ev.task_names, self.config.force_coordinates)
        src: list[tuple[str, Any]] = []
        for spec in self.channel_specs:
            if spec.coordinate in self.names:
                src.append(('joint', self.names.index(spec.coordinate)))
            elif spec.coordinate:
                src.append(('task', spec.coordinate))
            else:
                src.append(('', -1))
        self._coord_src = tuple(src)

    def _coordinates(self, ev: _StateEv) -> list[float]:
        """Per force channel, the value of its coordinate in this state (NaN: absent)."""
        key, tidx = self._tidx
        if ev.task_names is not key and ev.task_names != key:
            last = {n: k for k, n in enumerate(ev.task_names)}
            tidx = tuple(last.get(c, -1) if w == 'task' else -1 for w, c in self._coord_src)
            self._tidx = (ev.task_names, tidx)
        out = []
        for (where, c), k in zip(self._coord_src, tidx, strict=True):
            if where == 'joint':
                out.append(float(ev.position[c]))
            elif k >= 0:
                out.append(float(ev.task_position[k]))
            else:
                out.append(math.nan)
        return out

    def _coordinate_angular(self, coordinate: str) -> bool:
        """True when a joint or task coordinate is an angle (rad), False for a length."""
        if coordinate in self.names:
            kind = self._joint_kinds().get(coordinate)
            if kind is not None:
                return kind == 'revolute'
            return self.robot not in LINEAR_ROBOTS
        return coordinate in ANGULAR_TASK

    def _joint_kinds(self) -> dict[str, str]:
        try:
            spec = get_robot(self.robot)
        except UnknownRobotError:
            return {}
        return {j.name: j.kind for j in spec.joints}

    def effort_limits(self) -> dict[str, float]:
        """Effort limit per commanded joint (N*m | N) from the robot's specification
        (rehab_sim.core.robots); NaN for a joint or robot it does not know."""
        names = self._cmd_names or self.names
        try:
            spec = {j.name: j.effort_limit for j in get_robot(self.robot).joints}
        except UnknownRobotError:
            spec = {}
        return {n: float(spec.get(n, math.nan)) for n in names}

    def _command(self, ev: _EffortEv) -> None:
        if self._cmd_names is None:
            self._cmd_names = ev.names
        elif ev.names != self._cmd_names:
            self._count_reject('effort_command', f'joint names changed from '
                               f'{self._cmd_names} to {ev.names}')
            return
        trial = self._trial
        if trial is None:
            return   # the exercise is the scope: holding before and after it is not scored
        self._cmd_t.append(ev.t)
        self._cmd.append(ev.effort)
        trial.cmd_t.append(ev.t)
        trial.cmd.append(ev.effort)

    def use_isometric_max(self, values: Sequence[float], source: str = 'metadata') -> None:
        """The subject's isometric maximum [index, middle] N (one value: both) from outside
        the stream, e.g. the session metadata of a bag; used for the trials opened from now
        on unless the judge configuration gives one (that wins)."""
        vals = tuple(float(v) for v in values)
        JudgeConfig(isometric_max=vals)     # validates
        self._iso_given = (vals, source)

    def isometric_max(self) -> tuple[tuple[float, ...], str]:
        """The isometric maximum in use for new notes and where it came from: 'parameter'
        (the judge configuration), the given source ('metadata'), 'measured' (an
        'isometric' phase of the stream) or 'none'."""
        if self.judge_config.isometric_max:
            return tuple(self.judge_config.isometric_max), 'parameter'
        if self._iso_given[0]:
            return self._iso_given
        if all(v > 0.0 for v in self._iso_measured):
            return tuple(self._iso_measured), 'measured'
        return (), 'none'

    def _judge_config_now(self) -> JudgeConfig:
        values, source = self.isometric_max()
        if source in ('parameter', 'none'):
            return self.judge_config
        return replace(self.judge_config, isometric_max=values)

    def _sensor_index(self, names: tuple[str, ...]) -> tuple[int, ...]:
        """Per force channel, its index among a state's sensor values (-1: absent)."""
        key, idx = self._sidx
        if names is key or names == key:
            return idx
        last = {n: j for j, n in enumerate(names)}
        idx = tuple(last.get(ch, -1) for ch in self.channels)
        self._sidx = (names, idx)
        return idx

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
        self._session_prev = [None] * len(self.channels)
        self._flush()
        if self._session is not None:
            self._session.break_path()
        self._trial = _Trial(index, t0, self.names, self.channels,
                             NoteJudge(self._judge_config_now()))
        # A trial's assistance is what the controller reported in the trial: a status from
        # before it (which a recorder that joined the topic late never got) pairs with none
        # of its samples, so a live summary and its bag agree.
        if self._status is not None and self._status.t < t0:
            self._status = None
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
        for spec, smax, w in zip(self.channel_specs, sensor_max, sensor_work, strict=True):
            ch = spec.name
            v.add(f'strength_index.{ch}', smax if math.isfinite(smax) else math.nan, spec.unit)
            # W along the channel's own coordinate; NaN when it has none
            angular = self._coordinate_angular(spec.coordinate)
            v.add(f'work_index.{ch}', w if spec.coordinate else math.nan,
                  work_unit(spec.moment, angular))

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
        if trial.last is not None:
            for name, e in zip(self.names, trial.last[0] - trial.last[1], strict=True):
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
            # (whole-trial figures: not in the PERIODIC records, whose cost must stay flat)
            self._effort_values(v, trial.cmd_t, trial.cmd)
            cycles = self._cycle_stats(trial, v)
        return v, cycles

    def _effort_values(self, v: _Values, t: Sequence[float], rows: Sequence[FloatArray]
                       ) -> None:
        """Quality of the commanded effort per joint (issue 16): share of samples at the
        robot's effort limit, sign changes per second, share of variance above the
        movement's bandwidth, peak, and whether the joint chatters."""
        if not rows or self._cmd_names is None:
            return
        tt = np.asarray(t, dtype=np.float64)
        u = np.array(rows, dtype=np.float64)
        limits = self.effort_limits()
        eu = self._eu()
        for j, name in enumerate(self._cmd_names):
            q = effort_quality(tt, u[:, j], limits.get(name, math.nan),
                               self.config.effort_bandwidth)
            v.add(f'effort_saturated_share.{name}', q.saturated_share, '1')
            v.add(f'effort_sign_changes_per_s.{name}', q.sign_changes_per_s, '1/s')
            v.add(f'effort_hf_power_share.{name}', q.hf_power_share, '1')
            v.add(f'effort_command_peak.{name}', q.peak, eu)
            v.add(f'effort_chatter.{name}', 1.0 if q.chatters else 0.0, '1')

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
        self._flush()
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

    def _session_values(self, full: bool = True) -> _Values:
        self._flush()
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
        if full:
            self._effort_values(v, self._cmd_t, self._cmd)
        iso, source = self.isometric_max()
        if source != 'none':
            for f, name in enumerate(('index', 'middle')):
                v.add(f'isometric_max.{name}', iso[f if len(iso) == 2 else 0], 'N')
        return v

    def _session_record(self) -> Record:
        rec = self._session_values().record(Scope.SESSION, 0, self.last_time)
        self.records.append(rec)
        return rec

    def snapshot(self) -> Record:
        """PERIODIC record: the open trial so far, or the session when none is open."""
        now = self.last_time if not math.isnan(self.last_time) else 0.0
        self._flush()
        if self._trial is not None:
            v, _ = self._trial_values(self._trial, now, with_cycles=False)
            return v.record(Scope.PERIODIC, self._trial.index, now)
        return self._session_values(full=False).record(Scope.PERIODIC, 0, now)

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
        self._flush()
        out = copy.copy(self)
        out._stage = _Stage()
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
        out._session_prev = list(self._session_prev)
        out._cmd_t, out._cmd = list(self._cmd_t), list(self._cmd)
        out._iso_measured = list(self._iso_measured)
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
            'force_channel_coordinates': {c.name: c.coordinate for c in self.channel_specs},
            'effort_limits': self.effort_limits() if self._cmd_names is not None else {},
            'isometric_max': {'value': list(self.isometric_max()[0]),
                              'source': self.isometric_max()[1]},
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
        isfinite = math.isfinite
        # plain finite floats (most of a summary: the series) pass as they are
        return [v if type(v) is float and isfinite(v) else json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
