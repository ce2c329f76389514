"""rehab-analyze: recompute every metric of a session from its bag, with no ROS graph.

Usage::

    rehab-analyze SESSION_BAG [--out DIR] [--cycle-period S] [--isometric-max N[,N]] [--quiet]

SESSION_BAG is a rosbag2 directory, one ``.mcap`` file, or a session folder whose ``bag/``
holds one rosbag2 directory. The bag's messages go through the same
:class:`~rehab_metrics.core.session.SessionAnalyzer` as the live metrics node, decoded in
bulk (:mod:`rehab_metrics.core.offline`; the same numbers as one message at a time). The
subject's isometric maximum for blocked notes is ``--isometric-max``, else ``isometric_max``
in the session metadata's ``parameters``, else an 'isometric' phase in the bag. Written to
DIR (default: the session folder, i.e. the parent of ``bag/``, else the bag's parent):

* ``metrics.json``: the whole summary, plus ``source`` (bag path, what was lost);
* ``session.csv`` (name, value, unit), ``trials.csv`` (one row per trial: P, ROM, S, W,
  position errors in rad and deg, assistances, game numbers), ``cycles.csv`` (seed 004
  statistics per trial and joint), ``notes.csv`` (one row per judged note),
  ``assistance.csv`` (episodes), ``distributions.csv`` (median, quartiles, whiskers of
  every trial metric over the trials: the seed 000 box-plot numbers).

Exit codes: 0 all read; 1 the bag is damaged (truncated, unreadable records or messages)
but what was readable is analysed and written, the JSON says what was lost; 2 nothing could
be analysed (no such bag, not MCAP, output not writable).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from rehab_metrics.core.notes_judge import JudgeConfig
from rehab_metrics.core.session import (
    AnalyzerConfig,
    SessionAnalyzer,
    classify_topic,
    is_derived_topic,
    json_safe,
)
from rehab_metrics.errors import AnalysisError

EXPECTED_TYPES = {
    'robot_state': 'rehab_interfaces/msg/RobotState',
    'target': 'rehab_interfaces/msg/Target',
    'notes': 'rehab_interfaces/msg/NoteArray',
    'supervisor': 'rehab_interfaces/msg/SessionState',
    'status': 'rehab_interfaces/msg/ControllerStatus',
    'effort_command': 'rehab_interfaces/msg/EffortCommand',
}


class ProgressBar:
    """A plain text progress bar on a stream (stderr), redrawn at most 10 times a second."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None,
                 enabled: bool = True, width: int = 30) -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and self.total > 0
        self.width = width
        self.count = 0
        self._last = 0.0

    def update(self, n: int = 1) -> None:
        self.count += n
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and self.count < self.total:
            return
        self._last = now
        self._draw()

    def _draw(self) -> None:
        frac = min(self.count / self.total, 1.0)
        filled = int(round(frac * self.width))
        self.stream.write(f'\r{self.label} [{"#" * filled}{"." * (self.width - filled)}] '
                          f'{100.0 * frac:5.1f}% ({self.count}/{self.total})')
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw()
            self.stream.write('\n')
            self.stream.flush()


def resolve_bag(path: Path) -> Path:
    """The bag inside a session folder (``bag/`` with one rosbag2 dir), else ``path``."""
    sub = path / 'bag'
    if path.is_dir() and sub.is_dir():
        bags = bag_dirs(sub)
        if len(bags) == 1:
            return bags[0]
        if len(bags) > 1:
            raise AnalysisError(f'{sub} holds {len(bags)} bags; name one of them: '
                                + ', '.join(str(b) for b in bags))
    return path


def bag_dirs(folder: Path) -> list[Path]:
    """rosbag2 directories (metadata.yaml or .mcap files inside) in ``folder``, itself
    included, sorted by name; loose .mcap files count as bags too."""
    if (folder / 'metadata.yaml').is_file() or any(folder.glob('*.mcap')) and not any(
            p.is_dir() for p in folder.iterdir()):
        return [folder]
    out = []
    for p in sorted(folder.iterdir()):
        if p.is_dir() and ((p / 'metadata.yaml').is_file() or any(p.glob('*.mcap'))):
            out.append(p)
        elif p.is_file() and p.suffix == '.mcap':
            out.append(p)
    return out


def _metadata_isometric_max(metadata: dict[str, str], out: TextIO, path: Path
                            ) -> tuple[float, ...]:
    """The subject's isometric maximum from the session metadata: ``isometric_max`` (N, one
    value or [index, middle]) in the ``parameters`` JSON, as a runner that measured it before
    the game records it; () when absent or unusable (with a notice)."""
    try:
        params = json.loads(metadata.get('parameters') or '{}')
    except ValueError:
        return ()
    value = params.get('isometric_max') if isinstance(params, dict) else None
    if value is None:
        return ()
    vals = value if isinstance(value, list) else [value]
    try:
        out_vals = tuple(float(v) for v in vals)
        JudgeConfig(isometric_max=out_vals)
    except (TypeError, ValueError) as exc:
        out.write(f'notice: {path}: session metadata isometric_max {value!r} unusable: '
                  f'{exc}\n')
        return ()
    return out_vals


def _feed_messages(reader: Any, analyzer: SessionAnalyzer, wanted: set[str], bar: ProgressBar,
                   undecodable: dict[str, int]) -> None:
    """The per-message path: every message deserialized and fed on its own."""
    for raw in reader.raw_messages():
        bar.update()
        if raw.topic not in wanted:
            continue
        try:
            msg = reader.deserialize(raw.data, raw.msgtype)
        except Exception as exc:  # noqa: BLE001 - one bad message must not stop a read
            undecodable[raw.topic] = undecodable.get(raw.topic, 0) + 1
            if undecodable[raw.topic] == 1:
                reader.report.errors.append(
                    f'{reader.path}: {raw.topic} at {raw.log_time_ns} ns: cannot deserialize: '
                    f'{exc}')
            continue
        analyzer.feed(raw.topic, raw.log_time_ns * 1e-9, msg)


def analyze_bag(path: Path, config: AnalyzerConfig | None = None,
                judge: JudgeConfig | None = None, progress: bool = True,
                notices: TextIO | None = None, bulk: bool = True) -> dict[str, Any]:
    """Summary dict of one bag (see SessionAnalyzer.summary) with a ``source`` section.

    ``bulk`` (default) decodes the messages many at a time
    (:func:`rehab_metrics.core.offline.feed_bag`); False deserializes and feeds them one by
    one. Both give the same summary.

    Raises AnalysisError when the bag cannot be opened at all; damage found while reading
    is reported in ``source`` (``truncated``, ``errors``, ``lost_bytes``) instead.
    """
    from rehab_metrics.core.bag import BagError, BagReader

    out = notices if notices is not None else sys.stderr
    try:
        reader = BagReader(path)
    except (BagError, OSError) as exc:
        raise AnalysisError(str(exc)) from exc
    wanted = []
    skipped: dict[str, str] = {}
    for topic, msgtype in sorted(reader.topics.items()):
        kind = classify_topic(topic)
        if kind is None:
            if not is_derived_topic(topic):
                skipped[topic] = f'type {msgtype or "?"}: not used by the analysis'
            continue
        expected = EXPECTED_TYPES[kind.name.lower()]
        if msgtype != expected:
            skipped[topic] = f'type {msgtype or "?"} is not {expected}'
            continue
        wanted.append(topic)
    for topic, why in skipped.items():
        out.write(f'notice: {path}: skipping topic {topic} ({why})\n')
    # A topic the analysis does not use may lack a type definition: a notice, not damage.
    kept_errors = []
    for err in reader.report.errors:
        if 'no usable ros2msg definition' in err and not any(
                f'topic {t}:' in err for t in wanted):
            out.write(f'notice: {err}\n')
        else:
            kept_errors.append(err)
    reader.report.errors[:] = kept_errors
    analyzer = SessionAnalyzer(config, judge)
    iso = _metadata_isometric_max(reader.metadata, out, path)
    if iso:
        analyzer.use_isometric_max(iso, 'metadata')
    # Raw records of every topic drive the bar (its total is the bag's message count); only
    # the wanted ones are decoded.
    bar = ProgressBar(reader.message_count, f'analysing {path.name}', out,
                      enabled=progress and reader.message_count > 20000)
    undecodable: dict[str, int] = {}
    try:
        if bulk:
            from rehab_metrics.core.offline import feed_bag
            stats = feed_bag(reader, analyzer, wanted, progress=bar.update)
            undecodable = stats.undecodable
        else:
            _feed_messages(reader, analyzer, set(wanted), bar, undecodable)
    except Exception as exc:  # noqa: BLE001 - keep what was analysed, say what stopped it
        reader.report.errors.append(f'{path}: reading stopped: {exc}')
    finally:
        bar.close()
    for topic, n in undecodable.items():
        if n > 1:
            reader.report.errors.append(f'{path}: {topic}: {n} messages could not be '
                                        'deserialized in all')
    analyzer.finish()
    summary = analyzer.summary()
    rep = reader.report
    summary['source'] = json_safe({
        'bag': str(path),
        'metadata': dict(reader.metadata),
        'truncated': bool(rep.truncated),
        'lost_bytes': int(rep.lost_bytes),
        'errors': list(rep.errors),
        'messages_read': int(rep.messages_read),
        'skipped_topics': skipped,
        'complete': not (rep.truncated or rep.errors or rep.lost_bytes),
    })
    if not summary['subject_id'] and reader.metadata.get('subject_id'):
        summary['subject_id'] = reader.metadata['subject_id']
    return summary


# --- CSV tables ---------------------------------------------------------------------------

def _fmt(v: Any) -> Any:
    if v is None:
        return ''
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ''
    return v


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([_fmt(v) for v in r])


def write_outputs(summary: dict[str, Any], out: Path) -> list[Path]:
    """metrics.json and the CSV tables in ``out``; returns the files written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(f'{out}: cannot create the output folder: {exc}') from exc
    files = []
    j = out / 'metrics.json'
    j.write_text(json.dumps(summary, indent=1, allow_nan=False), encoding='utf-8')
    files.append(j)
    s = summary['session']
    _write_csv(out / 'session.csv', ['name', 'value', 'unit'],
               [(k, v, s['units'].get(k, '')) for k, v in s['metrics'].items()])
    files.append(out / 'session.csv')
    names: list[str] = []
    for tr in summary['trials']:
        names += [k for k in tr['metrics'] if k not in names]
    units = {}
    for tr in summary['trials']:
        units.update(tr['units'])
    _write_csv(out / 'trials.csv',
               ['trial', 'start_s', 'end_s'] + [f'{n} [{units.get(n, "")}]' for n in names],
               [[tr['index'], tr['start'], tr['end']] + [tr['metrics'].get(n) for n in names]
                for tr in summary['trials']])
    files.append(out / 'trials.csv')
    rows = []
    for tr in summary['trials']:
        for joint, st in (tr.get('cycles') or {}).get('joints', {}).items():
            rows.append([tr['index'], joint, st['n_cycles'], st['rms_ref_vs_mean'],
                         st['mean_cycle_rms'], st['sd_cycle_rms'], st['torque_rms']])
    _write_csv(out / 'cycles.csv',
               ['trial', 'joint', 'cycles', 'e_ref_minus_mean_rms', 'mean_cycle_rms',
                'sd_cycle_rms', 'mean_torque_rms'], rows)
    files.append(out / 'cycles.csv')
    keys = ['id', 'lane', 'time', 'judged_at', 'hit', 'blocked', 'timing_error',
            'position_error', 'effort', 'individuation', 'success_rate', 'count']
    _write_csv(out / 'notes.csv', keys + ['peak_force_index', 'peak_force_middle'],
               [[n[k] for k in keys] + list(n['peak_force']) for n in summary['notes']])
    files.append(out / 'notes.csv')
    _write_csv(out / 'assistance.csv', ['start_s', 'end_s'], summary['assistance_episodes'])
    files.append(out / 'assistance.csv')
    keys = ['n', 'mean', 'sd', 'median', 'q1', 'q3', 'whisker_low', 'whisker_high', 'min',
            'max']
    _write_csv(out / 'distributions.csv', ['metric', *keys],
               [[k, *(d[x] for x in keys)] for k, d in summary['distributions'].items()])
    files.append(out / 'distributions.csv')
    return files


def default_out(bag: Path, given: Path) -> Path:
    """The session folder: parent of ``bag/`` when the bag lives there, else its parent."""
    if given.is_dir() and (given / 'bag').is_dir():
        return given
    if bag.parent.name == 'bag':
        return bag.parent.parent
    return bag.parent


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='rehab-analyze', description=(
        'Recompute every metric of a recorded session (same code as the live metrics node) '
        'and write metrics.json plus one CSV per table.'))
    p.add_argument('bag', type=Path, help='rosbag2 directory, .mcap file or session folder')
    p.add_argument('--out', type=Path, default=None,
                   help='output folder (default: the session folder)')
    p.add_argument('--cycle-period', type=float, default=0.0,
                   help='known cycle period in s (default: cut at Target.segment changes)')
    p.add_argument('--isometric-max', type=str, default='',
                   help="the subject's isometric maximum force, N: one value or "
                        "'index,middle' (default: the session metadata's, else an "
                        "'isometric' phase in the bag, else effort is not computed)")
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        bag = resolve_bag(args.bag)
        config = AnalyzerConfig(cycle_period=args.cycle_period)
        iso = tuple(float(x) for x in args.isometric_max.split(',') if x.strip())
        judge = JudgeConfig(isometric_max=iso)
        summary = analyze_bag(bag, config, judge, progress=not args.quiet)
        out = args.out if args.out is not None else default_out(bag, args.bag)
        files = write_outputs(summary, out)
    except (AnalysisError, ValueError) as exc:
        print(f'rehab-analyze: error: {exc}', file=sys.stderr)
        return 2
    src = summary['source']
    print(f'wrote {", ".join(str(f) for f in files)}', file=sys.stderr)
    if not src['complete']:
        what = 'truncated' if src['truncated'] else 'damaged'
        print(f'rehab-analyze: error: {bag} is {what}: '
              + '; '.join(src['errors'][:5])
              + (f' ({src["lost_bytes"]} bytes lost)' if src['lost_bytes'] else '')
              + f'; analysed the {src["messages_read"]} readable messages', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
