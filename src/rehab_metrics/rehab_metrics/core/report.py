"""A self-contained HTML report of one or several analysed sessions (ROS-free).

Input: summaries as written by rehab-analyze (``metrics.json``, one per bag). Output: one HTML
page with every plot embedded as a base64 PNG (matplotlib, Agg backend, no files beside it):

* desired vs actual trajectory per joint, assistance episodes shaded;
* assistance torque (controller/status, else the applied effort), episodes shaded;
* the session and per-trial metrics tables (seed 000 P/ROM/S/W, seed 002 errors in degrees
  and assistances);
* the success-rate curve of the note game (seed 003 Fig. 2.13 style);
* cycle-averaged angle and torque with +-1 SD bands against the reference (seed 004
  Fig. 9-12 style);
* box plots of P, ROM, S, W over trials, one box per subject when several subjects are
  present (seed 000 Fig. 13-16 style: median, quartiles, whiskers, + outliers);
* the quality of the commanded effort per joint (share at the effort limit, sign changes
  per second, share of variance above the movement's bandwidth), a joint whose command
  chatters (more than 20 sign changes a second or 5 % of the time at the limit) flagged.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rehab_metrics.core.metrics import CHATTER_SATURATED, CHATTER_SIGN_CHANGES, box_stats

__all__ = ['Figure', 'build_figures', 'chattering_joints', 'effort_quality_table',
           'render_html']

Progress = Callable[[str], None]


class Figure:
    """One embedded plot: title, caption and the PNG bytes."""

    def __init__(self, section: str, title: str, png: bytes, caption: str = '') -> None:
        self.section = section
        self.title = title
        self.png = png
        self.caption = caption

    def data_uri(self) -> str:
        return 'data:image/png;base64,' + base64.b64encode(self.png).decode('ascii')


def _plt() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=90, bbox_inches='tight')
    _plt().close(fig)
    return buf.getvalue()


def _arr(rows: Sequence[Any]) -> np.ndarray:
    """List of lists with None (JSON NaN) -> float array."""
    return np.array([[math.nan if v is None else float(v) for v in r] for r in rows],
                    dtype=np.float64)


def _shade(ax: Any, episodes: Sequence[Sequence[float | None]], label: bool) -> None:
    for i, (a, b) in enumerate(episodes):
        if a is None or b is None:
            continue
        ax.axvspan(a, b, color='tab:orange', alpha=0.2,
                   label='assistance' if label and i == 0 else None)


def _label(s: dict[str, Any]) -> str:
    return str(s.get('subject_id') or s.get('source', {}).get('bag', '') or 'session')


def trajectory_figures(s: dict[str, Any], tag: str) -> list[Figure]:
    """Desired vs actual per joint and the assistance torque, episodes shaded."""
    plt = _plt()
    series = s.get('series') or {}
    t = np.array([math.nan if v is None else v for v in series.get('t', [])], dtype=float)
    if t.size < 2:
        return []
    joints = s.get('joints') or []
    ju = s.get('joint_unit', 'rad')
    eu = s.get('effort_unit', 'N*m')
    pos, ref = _arr(series['position']), _arr(series['target'])
    # Break the lines between trials (no data is drawn across the pause between them).
    trial = np.asarray(series.get('trial', [0] * t.size), dtype=float)
    gaps = np.flatnonzero(np.diff(trial) != 0) + 1
    t = np.insert(t, gaps, math.nan)
    pos, ref = np.insert(pos, gaps, math.nan, axis=0), np.insert(ref, gaps, math.nan, axis=0)
    eps = s.get('assistance_episodes') or []
    out = []
    n = len(joints)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n + 0.6), sharex=True, squeeze=False)
    for j, name in enumerate(joints):
        ax = axes[j, 0]
        _shade(ax, eps, j == 0)
        ax.plot(t, ref[:, j], 'k--', lw=1.2, label='desired')
        ax.plot(t, pos[:, j], 'tab:blue', lw=1.0, label='actual')
        ax.set_ylabel(f'{name} [{ju}]')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc='upper right', fontsize=8)
    axes[-1, 0].set_xlabel('time [s]')
    out.append(Figure('Trajectories', f'{tag}: desired vs actual', _png(fig),
                      'Dashed: the target of the trajectory generator; solid: the measured '
                      'joint position; orange: the supervisor assisting (position control).'))
    assist = _arr(series.get('assistance', []))
    use = assist if assist.size and np.isfinite(assist).any() else _arr(series['effort'])
    use = np.insert(use, gaps, math.nan, axis=0)
    what = ('assistance effort (controller)' if assist.size and np.isfinite(assist).any()
            else 'applied effort')
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.0 * n + 0.6), sharex=True, squeeze=False)
    for j, name in enumerate(joints):
        ax = axes[j, 0]
        _shade(ax, eps, j == 0)
        ax.plot(t, use[:, j], 'tab:red', lw=1.0, label=what)
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set_ylabel(f'{name} [{eu}]')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc='upper right', fontsize=8)
    axes[-1, 0].set_xlabel('time [s]')
    out.append(Figure('Assistance', f'{tag}: {what}', _png(fig),
                      f'{len(eps)} assistance episode(s) shaded.'))
    return out


def success_figure(summaries: Sequence[dict[str, Any]]) -> list[Figure]:
    plt = _plt()
    curves = [(s, s.get('success_curve') or []) for s in summaries]
    curves = [(s, c) for s, c in curves if c]
    if not curves:
        return []
    fig, ax = plt.subplots(figsize=(9, 3.2))
    for s, c in curves:
        a = _arr(c)
        ax.plot(a[:, 0] - a[0, 0], 100.0 * a[:, 1], marker='.', lw=1.0, label=_label(s))
    ax.set_ylim(0, 105)
    ax.set_xlabel('time since the first note [s]')
    ax.set_ylabel('success rate [%]')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return [Figure('Note game', 'Success rate over the 25 preceding notes', _png(fig),
                   'Blocked notes are not counted (they measure effort).')]


def cycle_figures(s: dict[str, Any], tag: str) -> list[Figure]:
    """Cycle-averaged angle and torque with +-1 SD bands (seed 004 Fig. 9-12 style)."""
    plt = _plt()
    out = []
    ju = s.get('joint_unit', 'rad')
    eu = s.get('effort_unit', 'N*m')
    for tr in s.get('trials', []):
        joints = (tr.get('cycles') or {}).get('joints') or {}
        if not joints:
            continue
        n = len(joints)
        fig, axes = plt.subplots(2, n, figsize=(4.2 * n + 0.5, 6), squeeze=False)
        for j, (name, st) in enumerate(joints.items()):
            pct = np.asarray(st['percent'], dtype=float)
            mean, sd = _arr([st['mean_angle']])[0], _arr([st['sd_angle']])[0]
            ax = axes[0, j]
            ax.fill_between(pct, mean - sd, mean + sd, color='tab:blue', alpha=0.25,
                            label='+-1 SD')
            ax.plot(pct, _arr([st['reference']])[0], 'k--', label='reference')
            ax.plot(pct, mean, 'tab:blue', label=f'mean of {st["n_cycles"]} cycles')
            ax.set_title(f'{name}: e_rms(ref-mean) {st["rms_ref_vs_mean"]:.4f} {ju}', fontsize=9)
            ax.set_ylabel(f'angle [{ju}]')
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            tq, tsd = _arr([st['mean_torque']])[0], _arr([st['sd_torque']])[0]
            ax = axes[1, j]
            ax.fill_between(pct, tq - tsd, tq + tsd, color='tab:red', alpha=0.25)
            ax.plot(pct, tq, 'tab:red')
            ax.axhline(0.0, color='k', lw=0.5)
            ax.set_title(f'mean torque, RMS {st["torque_rms"]:.3f} {eu}', fontsize=9)
            ax.set_xlabel('movement cycle [%]')
            ax.set_ylabel(f'torque [{eu}]')
            ax.grid(alpha=0.3)
        out.append(Figure('Cycles', f'{tag}, trial {tr["index"]}: cycle-averaged profiles',
                          _png(fig), 'Seed 004 eq. 9-15: each cycle time-normalised to '
                          '0-100 %, mean and SD over the cycles.'))
    return out


BOX_METRICS = (
    ('motor_function_index.', 'P, motor function index (seed 000 eq. 24)'),
    ('rom_max.', 'maximum ROM (seed 000 eq. 25)'),
    ('strength_index.', 'S, strength index (seed 000 eq. 26)'),
    ('work_index.', 'W, work index (seed 000 eq. 27)'),
    ('position_error_rms_deg.', 'position error RMS (seed 002 Table 4.2)'),
    ('assistance_count', 'number of assistances (seed 002 Table 4.3)'),
)


def _box_keys(trials: Sequence[dict[str, Any]], prefix: str) -> list[str]:
    keys: list[str] = []
    for tr in trials:
        keys += [k for k in tr['metrics'] if k.startswith(prefix) and k not in keys
                 and not k.endswith('_deg')]
    return keys


def box_figures(summaries: Sequence[dict[str, Any]]) -> list[Figure]:
    """Box plots of P, ROM, S, W over trials, grouped by subject (seed 000 Fig. 13-16).

    One figure per metric, one panel per joint (or force channel), one box per subject.
    """
    plt = _plt()
    groups: dict[str, list[dict[str, Any]]] = {}
    for s in summaries:
        groups.setdefault(_label(s), []).extend(s.get('trials', []))
    all_trials = [tr for g in groups.values() for tr in g]
    if len(all_trials) < 2:
        return []
    out = []
    for prefix, title in BOX_METRICS:
        panels = []
        for key in _box_keys(all_trials, prefix):
            data, labels = [], []
            for label, trials in groups.items():
                vals = [tr['metrics'].get(key) for tr in trials]
                vals = [v for v in vals if v is not None and math.isfinite(v)]
                if vals:
                    data.append(vals)
                    labels.append(label)
            if data and sum(len(d) for d in data) >= 2:
                panels.append((key, data, labels))
        if not panels:
            continue
        n = len(panels)
        width = max(4.0, 0.7 * max(len(p[1]) for p in panels) + 2.5)
        fig, axes = plt.subplots(1, n, figsize=(width * n, 3.4), squeeze=False)
        caps = []
        for ax, (key, data, labels) in zip(axes[0], panels, strict=True):
            unit = next((tr.get('units', {}).get(key) for tr in all_trials
                         if key in tr.get('units', {})), '')
            ax.boxplot(data, whis=1.5, sym='r+')
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha='right',
                          fontsize=8)
            ax.set_ylabel(f'{key} [{unit}]')
            ax.grid(alpha=0.3, axis='y')
            for lab, d in zip(labels, data, strict=True):
                b = box_stats(d)
                caps.append(f'{key} {lab}: median {b.median:.4g}, quartiles {b.q1:.4g} / '
                            f'{b.q3:.4g}, n = {b.n}')
        fig.suptitle(title, fontsize=10)
        out.append(Figure('Distributions', f'{title} over trials', _png(fig),
                          'Box: quartiles, line: median, whiskers: data within 1.5 IQR, '
                          '+: outliers. ' + '; '.join(caps)))
    return out


def build_figures(summaries: Sequence[dict[str, Any]],
                  progress: Progress | None = None) -> list[Figure]:
    """Every figure of the report, in page order."""
    figs: list[Figure] = []
    step = progress or (lambda _what: None)
    for i, s in enumerate(summaries):
        tag = _label(s) if len(summaries) == 1 else f'{i + 1}. {_label(s)}'
        step(f'trajectories {tag}')
        figs += trajectory_figures(s, tag)
        step(f'cycles {tag}')
        figs += cycle_figures(s, tag)
    step('note game')
    figs += success_figure(summaries)
    step('distributions')
    figs += box_figures(summaries)
    return figs


def _fmt(v: Any) -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        return f'{v:.4g}' if math.isfinite(v) else '-'
    return html.escape(str(v))


def _metrics_table(metrics: dict[str, Any], units: dict[str, str]) -> str:
    rows = ''.join(f'<tr><td>{html.escape(k)}</td><td class="n">{_fmt(v)}</td>'
                   f'<td>{html.escape(units.get(k, ""))}</td></tr>' for k, v in metrics.items())
    return f'<table><tr><th>metric</th><th>value</th><th>unit</th></tr>{rows}</table>'


def _trials_table(s: dict[str, Any]) -> str:
    trials = s.get('trials') or []
    if not trials:
        return '<p>No scored trial (no active target with robot states).</p>'
    keys: list[str] = []
    for tr in trials:
        keys += [k for k in tr['metrics'] if k not in keys]
    units = trials[0].get('units') or {}
    head = ''.join(f'<th>{html.escape(k)}<br><small>{html.escape(units.get(k, ""))}</small></th>'
                   for k in keys)
    body = ''.join('<tr><td>' + str(tr['index']) + '</td>'
                   + ''.join(f'<td class="n">{_fmt(tr["metrics"].get(k))}</td>' for k in keys)
                   + '</tr>' for tr in trials)
    return f'<div class="wide"><table><tr><th>trial</th>{head}</tr>{body}</table></div>'


def _source_note(s: dict[str, Any]) -> str:
    src = s.get('source') or {}
    inp = s.get('input') or {}
    parts = []
    if src and not src.get('complete', True):
        parts.append('<p class="warn">The bag was damaged: '
                     + html.escape('; '.join(src.get('errors', [])[:5]))
                     + f' ({src.get("lost_bytes", 0)} bytes lost). The numbers cover only the '
                     'readable part.</p>')
    rejected = sum((inp.get('rejected') or {}).values())
    if rejected:
        parts.append(f'<p class="warn">{rejected} malformed message(s) were rejected.</p>')
    return ''.join(parts)


EFFORT_KEYS = (
    ('effort_saturated_share.', 'at the limit', 100.0, '%'),
    ('effort_sign_changes_per_s.', 'sign changes', 1.0, '/s'),
    ('effort_hf_power_share.', 'variance above the band', 100.0, '%'),
)


def _effort_joints(metrics: dict[str, Any]) -> list[str]:
    pre = 'effort_sign_changes_per_s.'
    return [k[len(pre):] for k in metrics if k.startswith(pre)]


def _chatters(metrics: dict[str, Any], joint: str) -> bool:
    flips = metrics.get(f'effort_sign_changes_per_s.{joint}')
    sat = metrics.get(f'effort_saturated_share.{joint}')
    return bool((flips is not None and flips > CHATTER_SIGN_CHANGES)
                or (sat is not None and sat > CHATTER_SATURATED))


def chattering_joints(metrics: dict[str, Any]) -> list[str]:
    """Joints of a metrics dict whose commanded effort chatters (issue 16's bounds: more
    than 20 sign changes a second or more than 5 % of the samples at the limit)."""
    return [j for j in _effort_joints(metrics) if _chatters(metrics, j)]


def effort_quality_table(s: dict[str, Any]) -> str:
    """Per joint and scope (session, each trial): share of the commanded effort at the
    robot's limit, its sign changes per second and its variance above the movement's
    bandwidth; a chattering joint's row is flagged."""
    scopes = [('session', (s.get('session') or {}).get('metrics') or {})]
    scopes += [(f'trial {tr["index"]}', tr.get('metrics') or {}) for tr in s.get('trials') or []]
    rows = []
    for label, m in scopes:
        for joint in _effort_joints(m):
            flag = _chatters(m, joint)
            cells = ''.join(
                f'<td class="n">{_fmt(None if m.get(key + joint) is None else m[key + joint] * k)}'
                f'</td>' for key, _, k, _unit in EFFORT_KEYS)
            verdict = ('<td class="warn"><b>chatters</b></td>' if flag else '<td>smooth</td>')
            rows.append(f'<tr><td>{html.escape(label)}</td><td>{html.escape(joint)}</td>{cells}'
                        f'{verdict}</tr>')
    if not rows:
        return "<p>No effort_command recorded: the command's quality is not known.</p>"
    head = ''.join(f'<th>{html.escape(name)} [{unit}]</th>' for _, name, _, unit in EFFORT_KEYS)
    return (f'<table><tr><th>scope</th><th>joint</th>{head}<th>command</th></tr>'
            + ''.join(rows) + '</table><p><small>Commanded effort (effort_command) against the '
            f"robot's effort limit; a joint chatters above {CHATTER_SIGN_CHANGES:g} sign "
            f'changes/s or {100 * CHATTER_SATURATED:g} % of the samples at the limit. Sign '
            'changes count swings above a tenth of the peak.</small></p>')


STYLE = """
body { font-family: sans-serif; margin: 2em; max-width: 1200px; color: #222; }
h1 { font-size: 1.5em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; }
table { border-collapse: collapse; font-size: .85em; margin: .5em 0; }
td, th { border: 1px solid #ccc; padding: .2em .5em; } td.n { text-align: right; }
.wide { overflow-x: auto; } .warn { color: #a00; } figure { margin: 1em 0; }
figcaption { font-size: .85em; color: #555; } img { max-width: 100%; }
"""


def render_html(summaries: Sequence[dict[str, Any]], figures: Sequence[Figure],
                title: str = 'Therapy session report') -> str:
    """The report page: header, metrics tables per session, then the figures by section."""
    parts = [f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>{html.escape(title)}'
             f'</title><style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>']
    for i, s in enumerate(summaries):
        sess = s.get('session') or {'metrics': {}, 'units': {}}
        parts.append(f'<h2>Session {i + 1}: {html.escape(_label(s))}</h2>')
        parts.append('<p>'
                     f'robot <b>{html.escape(str(s.get("robot", "")))}</b>, '
                     f'protocol <b>{html.escape(str(s.get("protocol", "") or "-"))}</b>, '
                     f'subject <b>{html.escape(str(s.get("subject_id", "") or "-"))}</b>, '
                     f'joints {html.escape(", ".join(s.get("joints", [])))}</p>')
        parts.append(_source_note(s))
        bad = chattering_joints((s.get('session') or {}).get('metrics') or {})
        if bad:
            parts.append('<p class="warn">The commanded effort chatters on '
                         + html.escape(', '.join(bad)) + ' (see Effort quality).</p>')
        parts.append('<h3>Session metrics</h3>')
        parts.append(_metrics_table(sess['metrics'], sess['units']))
        parts.append('<h3>Per trial</h3>')
        parts.append(_trials_table(s))
        parts.append('<h3>Effort quality</h3>')
        parts.append(effort_quality_table(s))
    section = None
    for f in figures:
        if f.section != section:
            section = f.section
            parts.append(f'<h2>{html.escape(section)}</h2>')
        parts.append(f'<figure><img alt="{html.escape(f.title)}" src="{f.data_uri()}">'
                     f'<figcaption><b>{html.escape(f.title)}</b>. {html.escape(f.caption)}'
                     '</figcaption></figure>')
    parts.append('<p><small>Metric definitions: seed 000 eq. 24-27 (P, ROM, S, W; work index in '
                 'N*rad of the tip force), seed 002 Table 4.2-4.3 (position error, assistances), '
                 'seed 003 ch. 2 (success rate, effort, individuation), seed 004 eq. 9-15 '
                 '(cycle statistics).</small></p></body></html>')
    return '\n'.join(parts)
