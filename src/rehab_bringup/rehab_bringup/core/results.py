"""Per-trial metric values from the metrics node's summary JSON (ROS-free, pure).

The summary of ``rehab_metrics`` (``Summary`` service, same shape as ``rehab-analyze``'s
metrics.json) holds the session metrics under ``session.metrics`` (names such as
``position_error_rms.elbow``) and per-trial metrics under ``trials[i].metrics`` (cycle
statistics only appear there). :func:`trial_metrics` lifts both to one flat mapping and adds
the few effort figures the protocols compare that the summary does not name (derived from
its decimated ``series``; see docs/protocols.md "Metric names"):

* ``motor_power.<joint>``: mean |effort x joint velocity|, W (seed 000 Fig. 8 and 11);
* ``effort_rms.<joint>`` / ``effort_max.<joint>``: RMS / max |applied actuator effort|;
* ``segment<k>.error_rms.<joint>`` / ``segment<k>.torque_peak.<joint>``: the metrics
  node's per-segment (cycle) records, segment k of the trajectory;
* ``final_error.<joint>``: |target - position| at the last sample (return to a posture);
* ``assistance_rms.<joint>``: RMS of the controller's assistance effort, N*m | N;
* ``interaction_mean.<joint>`` / ``interaction_rms.<joint>``: the person's measured effort.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ['derived_from_series', 'trial_metrics']


def _num(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x)


def _column(rows: Sequence[Any], j: int) -> list[float]:
    out = []
    for r in rows:
        v = r[j] if isinstance(r, (list, tuple)) and j < len(r) else None
        out.append(float(v) if isinstance(v, (int, float)) and v is not None else math.nan)
    return out


def _rms(v: Sequence[float]) -> float:
    f = [x for x in v if math.isfinite(x)]
    return math.sqrt(sum(x * x for x in f) / len(f)) if f else math.nan


def _mean(v: Sequence[float]) -> float:
    f = [x for x in v if math.isfinite(x)]
    return sum(f) / len(f) if f else math.nan


def derived_from_series(series: Mapping[str, Any], joints: Sequence[str]) -> dict[str, float]:
    """Effort figures of each joint from the summary's decimated series."""
    t = [float(x) for x in series.get('t') or []]
    out: dict[str, float] = {}
    if len(t) < 2:
        return out
    pos = series.get('position') or []
    eff = series.get('effort') or []
    ast = series.get('assistance') or []
    inter = series.get('interaction') or []
    for j, name in enumerate(joints):
        q = _column(pos, j)
        e = _column(eff, j)
        power = []
        for k in range(1, len(t)):
            dt = t[k] - t[k - 1]
            if dt > 0 and math.isfinite(q[k]) and math.isfinite(q[k - 1]):
                v = (q[k] - q[k - 1]) / dt
                power.append(abs(0.5 * (e[k] + e[k - 1]) * v))
        out[f'motor_power.{name}'] = _mean(power)
        out[f'effort_rms.{name}'] = _rms(e)
        finite_e = [abs(x) for x in e if math.isfinite(x)]
        out[f'effort_max.{name}'] = max(finite_e) if finite_e else math.nan
        ref = _column(series.get('target') or [], j)
        if ref and math.isfinite(ref[-1]) and math.isfinite(q[-1]):
            out[f'final_error.{name}'] = abs(ref[-1] - q[-1])
        if ast:
            out[f'assistance_rms.{name}'] = _rms(_column(ast, j))
        if inter:
            col = _column(inter, j)
            out[f'interaction_mean.{name}'] = _mean(col)
            out[f'interaction_rms.{name}'] = _rms(col)
    return out


def trial_metrics(summary: Mapping[str, Any]) -> dict[str, float]:
    """Flat ``name -> value`` of one trial's summary (non-numeric and null values dropped)."""
    out: dict[str, float] = {}
    session = (summary.get('session') or {}).get('metrics') or {}
    for k, v in session.items():
        x = _num(v)
        if x is not None:
            out[str(k)] = x
    for tr in summary.get('trials') or []:
        for k, v in (tr.get('metrics') or {}).items():
            x = _num(v)
            if x is not None and str(k) not in out:
                out[str(k)] = x
    joints = [str(j) for j in summary.get('joints') or []]
    series = summary.get('series') or {}
    if joints and isinstance(series, Mapping):
        for k, v in derived_from_series(series, joints).items():
            out.setdefault(k, v)
    # Per-segment (Target.segment) records of the metrics node: cycle.error_rms.<joint> of
    # segment k becomes segment<k>.error_rms.<joint> (a hold phase, one reach, one cycle).
    for rec in summary.get('records') or []:
        if not isinstance(rec, Mapping) or rec.get('scope') != 'cycle':
            continue
        idx = rec.get('index')
        for k, v in (rec.get('metrics') or {}).items():
            x = _num(v)
            if x is not None and str(k).startswith('cycle.'):
                out[f'segment{idx}.{str(k)[6:]}'] = x
    notes = summary.get('notes') or []
    if notes:
        out.setdefault('notes_judged', float(len(notes)))
    return out
