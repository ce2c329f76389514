"""Core results <-> rehab_interfaces messages: the only place both worlds meet."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time

from rehab_interfaces.msg import Metrics, NoteResult
from rehab_metrics.core.notes_judge import NoteOutcome
from rehab_metrics.core.session import Record

__all__ = ['outcome_to_note_result', 'record_to_metrics', 'stamp']


def stamp(t: float) -> Time:
    """builtin_interfaces/Time of ``t`` seconds (t >= 0; NaN or negative -> 0)."""
    if not math.isfinite(t) or t < 0.0:
        return Time()
    sec = int(math.floor(t))
    nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return Time(sec=sec, nanosec=nanosec)


def record_to_metrics(record: Record, frame_id: str = '') -> Metrics:
    """A scope record as a Metrics message; the stamp is the record's data time."""
    msg = Metrics()
    msg.header.stamp = stamp(record.t)
    msg.header.frame_id = frame_id
    msg.scope = int(record.scope)
    msg.index = max(0, min(int(record.index), 2**32 - 1))
    msg.name = list(record.names)
    msg.value = [float(v) for v in record.values]
    msg.unit = list(record.units)
    return msg


def outcome_to_note_result(o: NoteOutcome) -> NoteResult:
    """A judged note as the NoteResult the success-rate controller consumes."""
    msg = NoteResult()
    msg.header.stamp = stamp(o.judged_at)
    msg.id = max(0, min(int(o.id), 2**32 - 1))
    msg.lane = int(o.lane)
    msg.hit = bool(o.hit)
    msg.blocked = bool(o.blocked)
    msg.timing_error = float(o.timing_error)
    msg.position_error = float(o.position_error)
    msg.peak_force = [float(o.peak_force[0]), float(o.peak_force[1])]
    msg.effort = float(o.effort)
    msg.individuation = float(o.individuation)
    msg.success_rate = float(o.success_rate)
    msg.count = int(o.count)
    return msg
