"""A patient's progress over sessions: trends of the seed metrics and the therapy dose.

For each session of the subject (oldest first) every trend is computed from the subject's
finished trials of that session: levels (P, ROM, S, W, success rate, RMS error, cycle
errors) are the mean over those trials, counts and times (assistance count and time,
dose minutes and repetitions) their sum. A metric with a joint or channel suffix
(``position_error_rms.elbow``) is its own series. The change from the first session is
last minus first (and relative to first when first is not zero).

:func:`render_progress_html` makes the self-contained page (matplotlib PNGs embedded,
the numbers as a table and as a JSON block ``#rehab-progress-data`` for scripts).
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from rehab_records.core.schema import plain
from rehab_records.core.store import StoredSession

__all__ = ['TRENDS', 'Change', 'Progress', 'SessionPoint', 'Trend', 'compute_progress',
           'render_progress_html']


@dataclass(frozen=True)
class Trend:
    key: str        # short label (P, ROM, ...)
    family: str     # metric family ('' for the dose trends computed from trial fields)
    how: str        # mean | sum
    label: str


TRENDS: tuple[Trend, ...] = (
    Trend('P', 'motor_function_index', 'mean', 'motor function index P (seed 000)'),
    Trend('ROM', 'rom_max', 'mean', 'range of motion ROM (seed 000)'),
    Trend('S', 'strength', 'mean', 'strength S (seed 000)'),
    Trend('S sensor', 'strength_index', 'mean', 'strength index from the force sensor'),
    Trend('W', 'work', 'mean', 'work W (seed 000)'),
    Trend('W sensor', 'work_index', 'mean', 'work index from the force sensor'),
    Trend('success rate', 'success_rate', 'mean', 'note game success rate (seed 003)'),
    Trend('RMS error', 'position_error_rms', 'mean', 'RMS joint tracking error'),
    Trend('task RMS error', 'task_error_rms', 'mean', 'RMS hand (task-space) error'),
    Trend('assistance count', 'assistance_count', 'sum', 'assistance episodes (seed 002)'),
    Trend('assistance time', 'assistance_time', 'sum', 'time assisted (seed 002)'),
    Trend('cycle error', 'cycle_rms_ref_vs_mean', 'mean',
          'RMS of the reference vs the mean cycle (seed 004)'),
    Trend('cycle RMS', 'cycle_mean_rms', 'mean', 'mean RMS error per cycle (seed 004)'),
    Trend('dose minutes', '', 'sum', 'therapy dose: exercise minutes'),
    Trend('dose repetitions', '', 'sum', 'therapy dose: movement repetitions'),
)


def _members(trend: Trend, name: str) -> bool:
    return bool(trend.family) and (name == trend.family or name.startswith(trend.family + '.'))


@dataclass(frozen=True)
class SessionPoint:
    uid: str
    started_at: str
    protocol: str
    trials: int                         # the subject's finished trials in this session
    values: dict[str, float]            # series -> value


@dataclass(frozen=True)
class Change:
    first: float
    last: float
    delta: float
    relative: float | None


@dataclass(frozen=True)
class Progress:
    subject: str
    points: Sequence[SessionPoint]
    #: series -> (trend key, unit)
    series: dict[str, tuple[str, str]]
    changes: dict[str, Change] = field(default_factory=dict)

    def values(self, series: str) -> list[float]:
        """The series over the sessions (NaN where a session has no value)."""
        return [p.values.get(series, math.nan) for p in self.points]


def _mean(xs: Sequence[float]) -> float:
    good = [x for x in xs if not math.isnan(x)]
    return sum(good) / len(good) if good else math.nan


def compute_progress(subject: str, history: Sequence[StoredSession]) -> Progress:
    """Trends of ``subject`` over ``history`` (its sessions, oldest first)."""
    points: list[SessionPoint] = []
    series: dict[str, tuple[str, str]] = {}
    for s in history:
        trials = [t for t in s.trials if t.subject == subject and t.status == 'done']
        values: dict[str, float] = {}
        for trend in TRENDS:
            if trend.key == 'dose minutes':
                values['dose.minutes'] = sum(t.exercise_time or 0.0 for t in trials) / 60.0
                series.setdefault('dose.minutes', (trend.key, 'min'))
                continue
            if trend.key == 'dose repetitions':
                values['dose.repetitions'] = float(sum(t.repetitions or 0 for t in trials))
                series.setdefault('dose.repetitions', (trend.key, '1'))
                continue
            names = sorted({n for t in trials for n in t.metrics if _members(trend, n)})
            for name in names:
                xs = [t.metrics[name] for t in trials if name in t.metrics]
                values[name] = sum(xs) if trend.how == 'sum' else _mean(xs)
                unit = next((t.units.get(name) for t in trials if t.units.get(name)), '')
                series.setdefault(name, (trend.key, unit or ''))
        points.append(SessionPoint(s.uid, s.started_at, s.protocol, len(trials), values))
    changes: dict[str, Change] = {}
    for name in series:
        xs = [(p.values[name]) for p in points if name in p.values
              and not math.isnan(p.values[name])]
        if len(xs) >= 1:
            first, last = xs[0], xs[-1]
            rel = (last - first) / abs(first) if first != 0.0 and math.isfinite(first) else None
            changes[name] = Change(first, last, last - first, rel)
    order = {t.key: i for i, t in enumerate(TRENDS)}
    ordered = dict(sorted(series.items(), key=lambda kv: (order[kv[1][0]], kv[0])))
    return Progress(subject, points, ordered, changes)


def _fmt(x: float) -> str:
    if math.isnan(x):
        return '–'
    return f'{x:.4g}'


def _plots(progress: Progress) -> list[tuple[str, str]]:
    """(trend key, data URL) per trend with data."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out: list[tuple[str, str]] = []
    x = list(range(1, len(progress.points) + 1))
    labels = [p.started_at[:10] for p in progress.points]
    by_trend: dict[str, list[str]] = {}
    for name, (key, _) in progress.series.items():
        by_trend.setdefault(key, []).append(name)
    for trend in TRENDS:
        names = by_trend.get(trend.key)
        if not names:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 3.0), dpi=90)
        for name in names:
            ax.plot(x, progress.values(name), marker='o', label=name)
        unit = progress.series[names[0]][1]
        ax.set_title(f'{trend.key}: {trend.label}', fontsize=10)
        ax.set_xlabel('session')
        ax.set_ylabel(unit or '-')
        ax.set_xticks(x)
        ax.set_xticklabels([f'{i}\n{d}' for i, d in zip(x, labels, strict=True)], fontsize=7)
        ax.grid(alpha=0.3)
        if len(names) > 1:
            ax.legend(fontsize=7)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format='png')
        plt.close(fig)
        out.append((trend.key, 'data:image/png;base64,' +
                    base64.b64encode(buf.getvalue()).decode('ascii')))
    return out


STYLE = ('body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:'
         'collapse;font-size:13px;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 6px;'
         'text-align:right}th{background:#eee}td.l,th.l{text-align:left}'
         'img{max-width:100%}.note{color:#555;font-size:13px}')


def progress_data(progress: Progress) -> dict[str, Any]:
    """The numbers of the report as JSON-ready data (also embedded in the page)."""
    return {
        'format': 'rehab-progress/1', 'subject': progress.subject,
        'sessions': [{'uid': p.uid, 'started_at': p.started_at, 'protocol': p.protocol,
                      'trials': p.trials} for p in progress.points],
        'series': {name: {'trend': key, 'unit': unit, 'values': progress.values(name)}
                   for name, (key, unit) in progress.series.items()},
        'change_from_first': {name: {'first': c.first, 'last': c.last, 'delta': c.delta,
                                     'relative': c.relative}
                              for name, c in progress.changes.items()},
    }


def render_progress_html(progress: Progress, *, source: str, generated_at: str,
                         plots: bool = True) -> str:
    e = html.escape
    n = len(progress.points)
    parts = [f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>Progress of '
             f'{e(progress.subject)}</title><style>{STYLE}</style></head><body>',
             f'<h1>Progress of {e(progress.subject)}</h1>',
             f'<p class="note">{n} session(s) from the records store {e(source)}; generated '
             f"{e(generated_at)} (UTC). Per session: the mean over the subject's finished "
             'trials for levels, the sum for counts, times and dose. Pseudonym only: this '
             'page holds no name or other identity.</p>']
    parts.append('<h2>Sessions</h2><table><tr><th>#</th><th class="l">session</th>'
                 '<th class="l">started (UTC)</th><th class="l">protocol</th>'
                 '<th>finished trials</th></tr>')
    for i, p in enumerate(progress.points, 1):
        parts.append(f'<tr><td>{i}</td><td class="l">{e(p.uid)}</td><td class="l">'
                     f'{e(p.started_at)}</td><td class="l">{e(p.protocol)}</td>'
                     f'<td>{p.trials}</td></tr>')
    parts.append('</table><h2>Trends and change from the first session</h2><table><tr>'
                 '<th class="l">trend</th><th class="l">series</th><th class="l">unit</th>' +
                 ''.join(f'<th>{i}</th>' for i in range(1, n + 1)) +
                 '<th>change</th><th>change %</th></tr>')
    for name, (key, unit) in progress.series.items():
        c = progress.changes.get(name)
        rel = '–' if c is None or c.relative is None else f'{100.0 * c.relative:+.1f} %'
        delta = '–' if c is None else f'{c.delta:+.4g}'
        parts.append(f'<tr><td class="l">{e(key)}</td><td class="l">{e(name)}</td>'
                     f'<td class="l">{e(unit)}</td>' +
                     ''.join(f'<td>{_fmt(v)}</td>' for v in progress.values(name)) +
                     f'<td>{delta}</td><td>{rel}</td></tr>')
    parts.append('</table>')
    if plots and n:
        parts.append('<h2>Plots</h2>')
        for key, url in _plots(progress):
            parts.append(f'<figure><img alt="{e(key)}" src="{url}"></figure>')
    data = json.dumps(plain(progress_data(progress)), sort_keys=True).replace('</', '<\\/')
    parts.append(f'<script type="application/json" id="rehab-progress-data">{data}</script>')
    parts.append('</body></html>')
    return '\n'.join(parts)
