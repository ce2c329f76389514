"""``rehab-progress SUBJECT``: an HTML report of a patient's trends over sessions.

Writes ``progress-<subject>.html`` (owner-only) and prints its path. Exit status: 0 written,
1 no session of the subject, 2 bad arguments or store.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from rehab_records.cli.common import add_store_option, describe, open_store
from rehab_records.core.export import private_dir, write_private
from rehab_records.core.progress import compute_progress, render_progress_html
from rehab_records.errors import PseudonymError, RecordsError
from rehab_records.runner import utc_now
from rehab_sim.core.pseudonym import check_pseudonym


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='rehab-progress', description=(
            "A patient's progress over sessions from the records store: trends of P, ROM, "
            'S, W, success rate, RMS error, assistance count and time, cycle errors and the '
            'therapy dose (minutes, repetitions), with plots and the change from the first '
            'session.'))
    p.add_argument('subject', help='the pseudonym (rehab-records patients)')
    p.add_argument('--out', help='output HTML file (default ./progress-<subject>.html)')
    p.add_argument('--no-plots', action='store_true', help='tables only (faster)')
    add_store_option(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        subject = check_pseudonym(args.subject)
        with open_store(args.records, create=False) as store:
            history = store.history(subject)
    except (PseudonymError, RecordsError) as exc:
        print(f'rehab-progress: {exc}', file=sys.stderr)
        return 2
    if not history:
        print(f'rehab-progress: no session of {subject} in {describe(args.records)}',
              file=sys.stderr)
        return 1
    progress = compute_progress(subject, history)
    page = render_progress_html(progress, source=describe(args.records),
                                generated_at=utc_now(), plots=not args.no_plots)
    out = Path(args.out) if args.out else Path(f'progress-{subject}.html')
    if not out.resolve().parent.exists():
        private_dir(out.resolve().parent)
    write_private(out, page)
    print(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
