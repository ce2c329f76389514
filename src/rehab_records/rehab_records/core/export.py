"""Writing a session export: FHIR R4 Bundle, CSV per trial, and a manifest that says what
the export holds. Every file is created owner-only (0600) in an owner-only folder (0700).

CSV per trial: ``<trial>.samples.csv`` (the metrics node's decimated series: ``t`` in s,
then ``<channel>.<joint>`` for position, target, effort, assistance and interaction, in rad
or m and N*m or N) and ``<trial>.metrics.csv`` (``name,value,unit``; ``nan`` where the
analyzer had no number). Floats are written with Python's shortest exact representation.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rehab_records.core.fhir import (
    bundle_for_session,
    observation_count,
    privacy_findings,
    validate_bundle,
)
from rehab_records.core.folder import TrialSamples
from rehab_records.core.store import StoredSession, StoredTrial
from rehab_records.errors import ExportError

__all__ = ['ExportedFiles', 'csv_metrics', 'csv_samples', 'private_dir', 'write_csv',
           'write_fhir', 'write_private']

_CHANNELS = ('position', 'target', 'effort', 'assistance', 'interaction')


def private_dir(path: Path) -> Path:
    """Create ``path`` (and missing parents) owner-only; tighten it if it exists."""
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(path, 0o700)
    return path


def write_private(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` with mode 0600 (an existing file is tightened first)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, 'w', encoding='utf-8', newline='') as fh:
            fd = -1
            fh.write(text)
    finally:
        if fd >= 0:
            os.close(fd)
    return path


def _num(v: float | None) -> str:
    return '' if v is None else repr(float(v))


def csv_samples(samples: TrialSamples) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator='\n')
    chans = [c for c in _CHANNELS if c in samples.channels]
    w.writerow(['t', *[f'{c}.{j}' for c in chans for j in samples.joints]])
    for k, t in enumerate(samples.t):
        w.writerow([_num(t), *[_num(samples.channels[c][k][j]) for c in chans
                               for j in range(len(samples.joints))]])
    return out.getvalue()


def csv_metrics(trial: StoredTrial) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator='\n')
    w.writerow(['name', 'value', 'unit'])
    for name in sorted(trial.metrics):
        w.writerow([name, repr(float(trial.metrics[name])), trial.units.get(name) or ''])
    return out.getvalue()


@dataclass(frozen=True)
class ExportedFiles:
    folder: Path
    files: Sequence[Path]


def _manifest(session: StoredSession, lines: Sequence[str]) -> str:
    subjects = sorted({t.subject for t in session.trials})
    head = [
        f'rehab-ros export of session {session.uid}',
        f'protocol {session.protocol}, started {session.started_at} (UTC), robot '
        f'{session.device.robot} ({session.device.kind})',
        '',
        'What this export contains:',
        *lines,
        '',
        'Patients appear by pseudonym only: ' + ', '.join(subjects) + '.',
        'It holds no name, birth date, address, contact, gender or free text about a patient.',
        'Files are readable by their owner only (mode 0600).',
    ]
    return '\n'.join(head) + '\n'


def write_fhir(session: StoredSession, out: Path, exported_at: str) -> ExportedFiles:
    """``<out>/<uid>.fhir.json`` (validated, privacy-checked) and ``MANIFEST.txt``."""
    bundle = bundle_for_session(session, exported_at)
    validate_bundle(bundle)
    leaks = privacy_findings(bundle)
    if leaks:
        raise ExportError(f'the Bundle would carry identifying fields: {", ".join(leaks)}')
    folder = private_dir(out)
    path = write_private(folder / f'{session.uid}.fhir.json', json.dumps(bundle, indent=1))
    counts = observation_count(bundle)
    done = sum(t.status == 'done' for t in session.trials)
    lines = [f'- {path.name}: one FHIR R4 (4.0.1) Bundle of type collection, validated with '
             'fhir.resources: ' + ', '.join(f'{n} {k}' for k, n in sorted(counts.items())) +
             f'; Observations for the {done} finished trial(s) of {len(session.trials)}, '
             'one per metric with a component per joint or channel, UCUM units']
    manifest = write_private(folder / 'MANIFEST.txt', _manifest(session, lines))
    return ExportedFiles(folder, [path, manifest])


def write_csv(session: StoredSession, samples: Sequence[TrialSamples | None], out: Path
              ) -> ExportedFiles:
    """Per trial ``<label>.samples.csv`` (when the store has samples) and
    ``<label>.metrics.csv``, plus ``MANIFEST.txt``."""
    folder = private_dir(out)
    files: list[Path] = []
    lines: list[str] = []
    for trial, s in zip(session.trials, samples, strict=True):
        files.append(write_private(folder / f'{trial.label}.metrics.csv', csv_metrics(trial)))
        what = f'- {trial.label} (trial {trial.index}, {trial.status}): metrics.csv ' \
               f'({len(trial.metrics)} metrics: name, value, unit)'
        if s is not None:
            files.append(write_private(folder / f'{trial.label}.samples.csv', csv_samples(s)))
            what += (f', samples.csv ({len(s.t)} samples of the decimated series: t in s, '
                     f'{", ".join(c for c in _CHANNELS if c in s.channels)} per joint '
                     f'{", ".join(s.joints)})')
        else:
            what += ', no samples in the store for this trial'
        lines.append(what)
    files.append(write_private(folder / 'MANIFEST.txt', _manifest(session, lines)))
    return ExportedFiles(folder, files)
