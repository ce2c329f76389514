"""``rehab-study <protocol> --subjects N``: a virtual clinical study of a protocol.

Draws N virtual subjects from the protocol's population, runs every trial (conditions x
subjects x repetitions) through the in-process loop, one Dask task per trial, and writes
``<out>/trials.jsonl`` as results arrive, then ``summary.json``, ``verdicts.json`` and
``report.html``. A rerun with the same ``--out`` resumes: finished trials are skipped.
Exit status: 0 every verdict passes, 1 a verdict failed or trials are missing, 2 bad
arguments or configuration, 130 interrupted (what finished is kept).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rehab_study.core.ledger import Ledger, jsonable
from rehab_study.core.plan import StudyKey, TrialSpec, study_protocol, trial_specs
from rehab_study.errors import StudyError

__all__ = ['build_parser', 'main', 'run_study']


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='rehab-study', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Run a protocol over a population of virtual subjects (in-process loop, '
                    'one task per trial, on Dask distributed) and aggregate the metrics.',
        epilog='Outputs in --out: study.json, trials.jsonl (one line per trial, as they '
               'finish), summary.json, verdicts.json, report.html.\n'
               'Examples:\n'
               '  rehab-study finger-game --short --subjects 20\n'
               '  rehab-study finger-game --short --subjects 200 --scheduler tcp://lab:8786\n'
               '  rehab-study elbow-metrics --subjects 5 --engine local --out studies/e5')
    p.add_argument('protocol', help='protocol id (rehab-session --list) or a protocol file')
    p.add_argument('--subjects', type=int, required=True, metavar='N',
                   help='virtual subjects drawn from the protocol population (1..1000)')
    p.add_argument('--short', action='store_true', help="the protocol's short (CI) variant")
    p.add_argument('--engine', choices=('dask', 'local'), default='dask',
                   help='dask (default: a LocalCluster, or --scheduler) or local (a plain '
                   'loop in this process)')
    p.add_argument('--scheduler', metavar='ADDRESS', help='an existing Dask scheduler, e.g. '
                   'tcp://10.0.0.5:8786 (its workers need this project installed)')
    p.add_argument('--workers', type=int, metavar='K', default=os.cpu_count() or 1,
                   help='LocalCluster worker processes, one thread each (default: the cores)')
    p.add_argument('--seed', type=int, metavar='S', help="population and noise seed "
                   "(default: the protocol's patient.seed)")
    p.add_argument('--out', metavar='DIR', help='study folder (default: '
                   'studies/<protocol>[-short]-n<N>-s<seed>); the same folder resumes')
    p.add_argument('--retries', type=int, default=2, metavar='R',
                   help='re-runs of a trial that raised (default 2)')
    p.add_argument('--max-trials', type=int, metavar='K', help='run at most K trials now and '
                   'stop (the rest on the next run with the same --out)')
    p.add_argument('--trial', default='inprocess', metavar='FN', help='trial function: '
                   'inprocess (default) or synthetic[:delay_s] (no simulation: checks a '
                   'cluster and the study machinery)')
    p.add_argument('--bootstrap', type=int, default=2000, metavar='B',
                   help='bootstrap resamples of each effect size (default 2000)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p


def run_study(args: argparse.Namespace) -> int:
    from rehab_bringup.core.protocol import load_protocol
    from rehab_bringup.errors import ConfigError
    from rehab_study import engine

    try:
        seed = int(args.seed) if args.seed is not None else int(load_protocol(
            args.protocol, short=args.short, subjects=args.subjects).data['patient']['seed'])
    except ConfigError as exc:
        print(f'rehab-study: error: {exc}', file=sys.stderr)
        return 2
    key = StudyKey(args.protocol, bool(args.short), int(args.subjects), seed)
    try:
        protocol = study_protocol(key)
    except ConfigError as exc:
        print(f'rehab-study: error: {exc}', file=sys.stderr)
        return 2
    slug = Path(args.protocol).stem
    out = Path(args.out or f'studies/{slug}{"-short" if args.short else ""}-n{args.subjects}'
               f'-s{seed}').resolve()
    os.umask(0o077)   # a study folder holds person-like records (issue 15)
    specs = trial_specs(key, protocol, args.trial)
    ledger = Ledger(out, key, [s.label for s in specs])
    done = ledger.finished()
    todo = [s for s in specs if s.label not in done]
    if args.max_trials is not None:
        todo = todo[:max(0, args.max_trials)]
    say = (lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    say(f'rehab-study: {protocol.id}{" (short)" if args.short else ""}: {args.subjects} '
        f'subjects, {len(specs)} trials, seed {seed}; {len(done)} done already, '
        f'{len(todo)} to run on {args.engine} -> {out}')
    progress = engine.Progress(len(specs), len(done), enabled=not args.quiet)
    run_id = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())

    def on_result(spec: TrialSpec, res: dict[str, Any]) -> None:
        ledger.append({'label': spec.label, 'index': spec.index, 'condition': spec.condition,
                       'subject': spec.subject, 'repetition': spec.repetition,
                       'vars': dict(protocol.trials[spec.index].variables),
                       'patient_seed': protocol.trials[spec.index].patient_seed,
                       'run': run_id, **res})
        progress.update(res.get('status') != 'error')

    t0 = time.monotonic()
    interrupted = False
    info: dict[str, Any] = {'engine': args.engine}
    try:
        if not todo:
            pass
        elif args.engine == 'local':
            engine.run_local(todo, on_result, args.retries)
        else:
            info |= engine.run_dask(todo, on_result, args.retries, args.scheduler,
                                    args.workers)
    except KeyboardInterrupt:
        interrupted = True
        say('rehab-study: interrupted; the finished trials are kept, rerun to resume')
    except StudyError as exc:
        print(f'rehab-study: error: {exc}', file=sys.stderr)
        return 2
    wall = time.monotonic() - t0
    with (out / 'runs.jsonl').open('a', encoding='utf-8') as f:
        f.write(json.dumps(jsonable({'run': run_id, 'trials_run': len(todo), 'wall_time': wall,
                                     'interrupted': interrupted, 'trial_fn': args.trial,
                                     'workers': args.workers if args.engine == 'dask'
                                     and not args.scheduler else None, **info})) + '\n')
    passed = write_outputs(out, protocol, ledger.records, seed, args.bootstrap)
    say(f'rehab-study: {len(todo)} trial(s) run in {wall:.1f} s; '
        f'{len(ledger.finished())}/{len(specs)} finished; verdicts '
        f'{"pass" if passed else "FAIL"}; report: {out / "report.html"}')
    print(out, flush=True)
    if interrupted:
        return 130
    return 0 if passed else 1


def write_outputs(out: Path, protocol: Any, records: Sequence[dict[str, Any]], seed: int,
                  resamples: int = 2000) -> bool:
    """summary.json, verdicts.json and report.html of the records so far."""
    from rehab_bringup.session import evaluate_verdicts
    from rehab_study.core.aggregate import summarize
    from rehab_study.report import render_report

    # the session runner's verdicts, evaluated on the whole population
    verdicts = evaluate_verdicts(protocol, records)
    summary = jsonable(summarize(protocol, records, verdicts, seed, resamples))
    summary['seed'] = seed
    (out / 'summary.json').write_text(json.dumps(summary, indent=1, allow_nan=False))
    (out / 'verdicts.json').write_text(json.dumps(summary['verdicts'], indent=1))
    title = f'{protocol.id}: {protocol.title} (study of {summary["subjects"]} virtual subjects)'
    (out / 'report.html').write_text(render_report(summary, records, title), encoding='utf-8')
    return bool(summary['passed'])


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 1 <= args.subjects <= 1000:
        print('rehab-study: error: --subjects must be 1..1000', file=sys.stderr)
        return 2
    if args.workers < 1 or args.retries < 0:
        print('rehab-study: error: --workers >= 1 and --retries >= 0', file=sys.stderr)
        return 2
    try:
        return run_study(args)
    except StudyError as exc:
        print(f'rehab-study: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
