"""Per-trial metric values from the metrics node's summary JSON (ROS-free, pure).

The summary of ``rehab_metrics`` (``Summary`` service, same shape as ``rehab-analyze``'s
metrics.json) holds the session metrics under ``session.metrics`` (names such as
``position_error_rms.elbow``) and per-trial metrics under ``trials[i].metrics`` (cycle and
segment statistics, ``final_error.<joint>``, only appear there). :func:`trial_metrics`
lifts both to one flat mapping. Every metric is computed by the analyzer
(``rehab_metrics.core.session``) at the full sample rate, live and offline alike; nothing
is derived here (see docs/protocols.md "Metric names"). What only the runner knows
(``runner.*``, the controller's last reported parameters) is added by the session runner.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ['trial_metrics']


def _num(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x)


def trial_metrics(summary: Mapping[str, Any]) -> dict[str, float]:
    """Flat ``name -> value`` of one trial's summary (non-numeric and null values dropped).

    A session metric wins over a trial metric of the same name (one trial per summary in a
    protocol run: both are the same samples); ``notes_judged`` counts the judged notes.
    """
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
    notes = summary.get('notes') or []
    if notes:
        out.setdefault('notes_judged', float(len(notes)))
    return out
