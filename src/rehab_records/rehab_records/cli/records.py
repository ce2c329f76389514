"""``rehab-records``: the records store from the command line.

    rehab-records import sessions/...           add session folders (idempotent)
    rehab-records list [--subject S]            sessions, oldest first
    rehab-records patients                      the pseudonyms in the store
    rehab-records show SESSION [--json]         one session: trials, metrics, verdicts, states
    rehab-records export SESSION --fhir --csv   FHIR R4 Bundle / CSV per trial, owner-only
    rehab-records info                          schema version and counts

Exit status: 0 done, 1 something was not imported or exported, 2 bad arguments or store.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from rehab_records.cli.common import add_store_option, describe, open_store
from rehab_records.core.export import private_dir, write_csv, write_fhir
from rehab_records.core.folder import read_session_folder, started_at_of
from rehab_records.core.schema import LATEST_VERSION, plain
from rehab_records.core.store import StoredSession
from rehab_records.errors import (
    ExportError,
    PseudonymError,
    RecordsError,
    SessionFolderError,
)
from rehab_records.runner import utc_now

#: Metrics ``show`` prints per trial (when present), in this order.
HEADLINE = ('motor_function_index', 'rom_max', 'strength', 'work', 'success_rate',
            'position_error_rms', 'assistance_count', 'assistance_time',
            'cycle_rms_ref_vs_mean', 'duration')


def session_folders(paths: Sequence[str]) -> list[Path]:
    """Session folders named by ``paths``: a folder holding metrics.json, or any folder
    below that does (a lab's ``sessions/``), in name (= time) order."""
    found: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if (p / 'metrics.json').is_file():
            found.append(p)
            continue
        if not p.is_dir():
            raise SessionFolderError(f'{p}: no such session folder')
        found += sorted(m.parent for m in p.rglob('metrics.json')
                        if started_at_of(m.parent.name) is not None)
    return list(dict.fromkeys(found))


def cmd_import(args: argparse.Namespace) -> int:
    folders = session_folders(args.paths)
    if not folders:
        print('rehab-records: no session folders found', file=sys.stderr)
        return 1
    failed = 0
    with open_store(args.records, create=True) as store:
        for folder in folders:
            try:
                rec = read_session_folder(folder)
                outcome = store.record(rec, recorded_at=utc_now(), recorded_by='import',
                                       replace=args.replace)
            except (SessionFolderError, PseudonymError, RecordsError) as exc:
                failed += 1
                print(f'failed     {folder}: {exc}')
                continue
            print(f'{outcome:10s} {rec.uid} ({len(rec.trials)} trial(s), subjects '
                  f'{", ".join(rec.subjects)})')
    print(f'rehab-records: {len(folders) - failed} of {len(folders)} session(s) in '
          f'{describe(args.records)}')
    return 1 if failed else 0


def cmd_list(args: argparse.Namespace) -> int:
    with open_store(args.records, create=False) as store:
        rows = store.sessions(args.subject)
    for s in rows:
        print(f'{s.uid:48s} {s.started_at}  {s.robot:10s} trials {s.trials_done}/{s.trials}  '
              f'verdicts {s.verdicts_passed}/{s.verdicts}  {", ".join(s.subjects)}')
    print(f'{len(rows)} session(s)', file=sys.stderr)
    return 0


def cmd_patients(args: argparse.Namespace) -> int:
    with open_store(args.records, create=False) as store:
        for p in store.patients():
            print(p)
    return 0


def _headline(metrics: dict[str, float] | Any) -> list[str]:
    out = []
    for fam in HEADLINE:
        for name in sorted(metrics):
            if name == fam or name.startswith(fam + '.'):
                out.append(f'{name}={metrics[name]:.6g}')
    return out


def _session_json(s: StoredSession) -> dict[str, Any]:
    return plain({
        'uid': s.uid, 'protocol': s.protocol, 'title': s.title, 'started_at': s.started_at,
        'wall_time': s.wall_time, 'short': s.short, 'aborted': s.aborted, 'clock': s.clock,
        'device': vars(s.device), 'software': dict(s.software), 'verdicts': list(s.verdicts),
        'recorded_at': s.recorded_at, 'recorded_by': s.recorded_by,
        'source_path': s.source_path,
        'trials': [{'index': t.index, 'label': t.label, 'condition': t.condition,
                    'subject': t.subject, 'controller': t.controller, 'status': t.status,
                    'end_reason': t.end_reason, 'repetitions': t.repetitions,
                    'exercise_time': t.exercise_time, 'assistance': vars(t.assistance),
                    'metrics': dict(t.metrics), 'units': dict(t.units)} for t in s.trials],
        'adaptation': [{'id': a.id, 'subject': a.subject, 'robot': a.robot,
                        'controller': a.controller, 'trial': a.trial_index,
                        'loaded_id': a.loaded_id, 'state': dict(a.state)}
                       for a in s.adaptation],
    })  # type: ignore[return-value]


def cmd_show(args: argparse.Namespace) -> int:
    with open_store(args.records, create=False) as store:
        s = store.session(args.session)
    if args.json:
        print(json.dumps(_session_json(s), indent=1, sort_keys=True))
        return 0
    d = s.device
    print(f'session   {s.uid}  ({s.protocol}: {s.title})')
    print(f'started   {s.started_at}  wall {s.wall_time or math.nan:.1f} s  {s.clock}'
          f'{"  SHORT" if s.short else ""}{"  ABORTED" if s.aborted else ""}')
    print(f'device    {d.robot} ({d.kind}) at {d.station or "?"}: {d.model}')
    if s.software:
        print('software  ' + ', '.join(f'{k} {v}' for k, v in sorted(s.software.items())))
    print(f'recorded  {s.recorded_at} by {s.recorded_by} from {s.source_path}')
    for t in s.trials:
        a = t.assistance
        print(f'trial {t.index:3d} {t.label}: {t.status}, {t.subject}, {t.controller}, '
              f'{t.exercise_time or 0.0:.1f} s, {t.repetitions} repetition(s), assistance '
              f'{a.count} / {a.time:.2f} s')
        line = _headline(dict(t.metrics))
        if line:
            print('          ' + '  '.join(line))
    for v in s.verdicts:
        print(f'{"PASS" if v["passed"] else "FAIL"}  {v["assertion"]}: value {v["value"]}, '
              f'expected {v["expected"]}')
    for ad in s.adaptation:
        src = f'from state {ad.loaded_id}' if ad.loaded_id is not None else 'from a fresh model'
        print(f'adaptation state {ad.id}: {ad.subject} {ad.controller} on {ad.robot}, trial '
              f'{ad.trial_index}, started {src}')
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    if not (args.fhir or args.csv):
        print('rehab-records export: give --fhir and/or --csv', file=sys.stderr)
        return 2
    with open_store(args.records, create=False) as store:
        s = store.session(args.session)
        samples = [store.samples(s.uid, t.index) for t in s.trials] if args.csv else []
    out = Path(args.out) if args.out else Path('exports') / s.uid
    private_dir(out)
    try:
        files: list[Path] = []
        if args.fhir:
            files += write_fhir(s, out / 'fhir' if args.csv else out, utc_now()).files
        if args.csv:
            files += write_csv(s, samples, out / 'csv' if args.fhir else out).files
    except ExportError as exc:
        print(f'rehab-records export: {exc}', file=sys.stderr)
        return 1
    for f in files:
        print(f)
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    with open_store(args.records, create=False) as store:
        print(f'store           {describe(args.records)}')
        print(f'schema version  {store.version} (this software: {LATEST_VERSION})')
        with store.engine.connect() as conn:
            for name in ('patients', 'sessions', 'trials', 'metrics', 'adaptation_states',
                         'samples'):
                n = conn.execute(sa.select(sa.func.count()).select_from(
                    getattr(store.t, name))).scalar_one()
                print(f'{name:15s} {n}')
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='rehab-records', description=(
        'The pseudonymous patient records store of rehab-ros (SQLite file or PostgreSQL): '
        'import session folders, list and show sessions, export FHIR R4 or CSV.'),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Exit status: 0 done, 1 something not imported/exported, 2 bad arguments or '
               'store.\nSee docs/records.md.')
    sub = p.add_subparsers(dest='command', required=True)
    s = sub.add_parser('import', help='add session folders (idempotent)')
    s.add_argument('paths', nargs='+', help='session folders, or folders holding them')
    s.add_argument('--replace', action='store_true',
                   help='overwrite a stored session of the same name whose content differs')
    s.set_defaults(func=cmd_import)
    s = sub.add_parser('list', help='sessions, oldest first')
    s.add_argument('--subject', help='only the sessions of this pseudonym')
    s.set_defaults(func=cmd_list)
    s = sub.add_parser('patients', help='the pseudonyms in the store')
    s.set_defaults(func=cmd_patients)
    s = sub.add_parser('show', help='one session')
    s.add_argument('session', help='session name (folder name) or a unique prefix of it')
    s.add_argument('--json', action='store_true', help='everything, as JSON')
    s.set_defaults(func=cmd_show)
    s = sub.add_parser('export', help='FHIR R4 Bundle and/or CSV per trial (owner-only files)')
    s.add_argument('session', help='session name or a unique prefix of it')
    s.add_argument('--fhir', action='store_true', help='a FHIR R4 Bundle (validated)')
    s.add_argument('--csv', action='store_true', help='CSV per trial: samples and metrics')
    s.add_argument('--out', help='output folder (default exports/<session>; with both '
                   'formats, fhir/ and csv/ below it)')
    s.set_defaults(func=cmd_export)
    s = sub.add_parser('info', help='schema version and row counts')
    s.set_defaults(func=cmd_info)
    for sp in sub.choices.values():
        add_store_option(sp)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (RecordsError, SessionFolderError, PseudonymError) as exc:
        print(f'rehab-records: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
