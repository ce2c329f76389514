"""rehab-report: a self-contained HTML report of a session folder.

Usage::

    rehab-report SESSION_DIR [--out FILE] [--quiet]

SESSION_DIR holds ``bag/`` (one or several rosbag2 directories; each is analysed afresh by
the same code as rehab-analyze) and/or ``metrics.json`` (used when there is no bag), or
sub-folders that are themselves session folders (several subjects or sessions: one box per
subject in the distribution plots). The report is written to ``SESSION_DIR/report.html``
unless ``--out`` says otherwise; every plot is embedded, so the file can be mailed alone.

Exit codes: 0 written; 1 written but a bag was damaged (the report says what was lost);
2 nothing to report (no bag and no metrics.json) or the output is not writable.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rehab_metrics.cli.analyze import ProgressBar, analyze_bag, bag_dirs
from rehab_metrics.core.report import build_figures, render_html
from rehab_metrics.errors import AnalysisError, ReportError


def _from_folder(folder: Path, progress: bool) -> list[dict[str, Any]]:
    bag_root = folder / 'bag'
    if bag_root.is_dir():
        bags = bag_dirs(bag_root)
        if bags:
            return [analyze_bag(b, progress=progress) for b in bags]
    metrics = folder / 'metrics.json'
    if metrics.is_file():
        try:
            data = json.loads(metrics.read_text(encoding='utf-8'))
        except (OSError, ValueError) as exc:
            raise ReportError(f'{metrics}: not readable JSON: {exc}') from exc
        if not isinstance(data, dict) or 'session' not in data or 'trials' not in data:
            raise ReportError(f'{metrics}: not a rehab-analyze metrics.json (no "session" / '
                              '"trials")')
        return [data]
    return []


def load_summaries(folder: Path, progress: bool = True) -> list[dict[str, Any]]:
    """Summaries of every session in ``folder`` (itself, else its sub-folders)."""
    if not folder.is_dir():
        raise ReportError(f'{folder}: no such session folder')
    found = _from_folder(folder, progress)
    if not found:
        for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
            found += _from_folder(sub, progress)
    if not found:
        raise ReportError(f'{folder}: nothing to report: no bag/ with a rosbag2 directory and '
                          'no metrics.json (here or in a sub-folder)')
    return found


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='rehab-report', description=(
        'Write a self-contained HTML report (plots embedded) of a session folder.'))
    p.add_argument('session', type=Path, help='session folder (bag/ and/or metrics.json)')
    p.add_argument('--out', type=Path, default=None, help='HTML file (default: '
                   'SESSION_DIR/report.html)')
    p.add_argument('--title', default='', help='page title')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        summaries = load_summaries(args.session, progress=not args.quiet)
        steps = 2 * len(summaries) + 2
        bar = ProgressBar(steps, 'report', sys.stderr, enabled=not args.quiet)
        figures = build_figures(summaries, progress=lambda _what: bar.update())
        bar.close()
        title = args.title or f'Therapy session report: {args.session.resolve().name}'
        page = render_html(summaries, figures, title)
        out = args.out if args.out is not None else args.session / 'report.html'
        try:
            out.write_text(page, encoding='utf-8')
        except OSError as exc:
            raise ReportError(f'{out}: cannot write the report: {exc}') from exc
    except (ReportError, AnalysisError, ValueError) as exc:
        print(f'rehab-report: error: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {out} ({len(figures)} plot(s))', file=sys.stderr)
    damaged = [s['source']['bag'] for s in summaries
               if not (s.get('source') or {}).get('complete', True)]
    if damaged:
        print('rehab-report: warning: damaged bag(s), partial data: ' + ', '.join(damaged),
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
