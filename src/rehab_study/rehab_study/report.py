"""report.html of a study: verdicts on the population, per-condition distributions with box
and violin plots, effect sizes with their bootstrap intervals.

One self-contained page (plots as embedded PNG, the report style of rehab_metrics). The
summary document it shows is embedded too, as ``<script type="application/json"
id="study-summary">``, so a test or a script reads the same numbers the tables print.
"""

from __future__ import annotations

import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rehab_metrics.core.report import STYLE, Figure

__all__ = ['render_report']


def _fmt(x: Any) -> str:
    if x is None:
        return '-'
    if isinstance(x, float):
        return f'{x:.4g}' if math.isfinite(x) else '-'
    return html.escape(str(x))


def _values(records: Sequence[Mapping[str, Any]], cond: str, metric: str) -> list[float]:
    out = []
    for r in records:
        if r.get('status') == 'done' and r.get('condition') == cond:
            v = (r.get('metrics') or {}).get(metric)
            if isinstance(v, (int, float)) and math.isfinite(float(v)):
                out.append(float(v))
    return out


def _figure(records: Sequence[Mapping[str, Any]], conditions: Sequence[str], metric: str
            ) -> Figure | None:
    data = [_values(records, c, metric) for c in conditions]
    if not any(data):
        return None
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_box, ax_violin) = plt.subplots(1, 2, figsize=(9.0, 3.2), sharey=True)
    pos = np.arange(1, len(conditions) + 1)
    ax_box.boxplot([d or [math.nan] for d in data], positions=pos, widths=0.5,
                   showmeans=True)
    ax_box.set_title('box (mean: triangle)')
    shown = [(p, d) for p, d in zip(pos, data, strict=True) if len(d) >= 2]
    if shown:
        ax_violin.violinplot([d for _, d in shown], positions=[p for p, _ in shown],
                             showmeans=True, showmedians=False)
    ax_violin.set_title('violin')
    for ax in (ax_box, ax_violin):
        ax.set_xticks(pos, list(conditions))
        ax.grid(axis='y', alpha=0.3)
    ax_box.set_ylabel(metric)
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=80, bbox_inches='tight')
    plt.close(fig)
    n = ', '.join(f'{c}: n={len(d)}' for c, d in zip(conditions, data, strict=True))
    return Figure('Distributions', metric, buf.getvalue(), n)


def render_report(summary: Mapping[str, Any], records: Sequence[Mapping[str, Any]],
                  title: str) -> str:
    """The study page of ``summary`` (aggregate.summarize) over ``records``."""
    conds: list[str] = list(summary['conditions'])
    keys: list[str] = list(summary['key_metrics'])
    dist: Mapping[str, Mapping[str, Any]] = summary['distributions']
    t = summary['trials']
    parts = [f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>{html.escape(title)}'
             f'</title><style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>',
             f'<p>{summary["subjects"]} virtual subjects, {t["planned"]} trials planned: '
             f'{t["done"]} done, {t["not_done"]} not done, {t["missing"]} not run. '
             f'Conditions: {html.escape(", ".join(conds))}.</p>']
    rows = ''.join(
        f'<tr><td>{html.escape(v["assertion"])}</td><td>{html.escape(str(v["expected"]))}</td>'
        f'<td>{_fmt(v.get("value"))}</td><td>{"pass" if v["passed"] else "<b>FAIL</b>"}'
        f'</td></tr>' for v in summary['verdicts'])
    parts.append('<h2>Expected outcome, on the population</h2><table><tr><th>assertion</th>'
                 f'<th>expected</th><th>value</th><th>verdict</th></tr>{rows}</table>')
    parts.append('<h2>Per condition</h2>')
    for m in keys:
        head = '<tr><th>condition</th><th>n</th><th>mean</th><th>SD</th><th>median</th>' \
               '<th>IQR</th><th>Q1</th><th>Q3</th><th>min</th><th>max</th></tr>'
        body = ''
        for c in conds:
            d = dist.get(c, {}).get(m)
            if d is None:
                continue
            body += (f'<tr><td>{html.escape(c)}</td><td>{d["n"]}</td>'
                     + ''.join(f'<td>{_fmt(d[k])}</td>' for k in
                               ('mean', 'sd', 'median', 'iqr', 'q1', 'q3', 'min', 'max'))
                     + '</tr>')
        parts.append(f'<h3>{html.escape(m)}</h3><table>{head}{body}</table>')
        fig = _figure(records, conds, m)
        if fig is not None:
            parts.append(f'<figure><img alt="{html.escape(fig.title)}" src="{fig.data_uri()}">'
                         f'<figcaption><b>{html.escape(fig.title)}</b>: box and violin plots '
                         f'per condition ({html.escape(fig.caption)}).</figcaption></figure>')
    eff = [e for e in summary['effects'] if e['metric'] in keys]
    if eff:
        rows = ''.join(
            f'<tr><td>{html.escape(e["metric"])}</td><td>{html.escape(e["b"])} vs '
            f'{html.escape(e["a"])}</td><td>{e["design"]}</td><td>{e["n_a"]}</td>'
            f'<td>{_fmt(e["d"])}</td><td>{_fmt(e["g"])}</td>'
            f'<td>[{_fmt(e["ci_low"])}, {_fmt(e["ci_high"])}]</td></tr>' for e in eff)
        parts.append('<h2>Effect sizes</h2><p>Hedges&#39; g of the second condition minus the '
                     'first: g_z over paired subjects (the same virtual person and noise seed '
                     'in both), g_s for independent groups; 95 % percentile bootstrap '
                     'interval (2000 resamples). Every metric: summary.json.</p>'
                     '<table><tr><th>metric</th><th>contrast</th><th>design</th><th>n</th>'
                     f'<th>d</th><th>g</th><th>95 % CI of g</th></tr>{rows}</table>')
    doc = json.dumps(summary, allow_nan=False).replace('</', '<\\/')
    parts.append(f'<script type="application/json" id="study-summary">{doc}</script>')
    parts.append('</body></html>')
    return '\n'.join(parts)
