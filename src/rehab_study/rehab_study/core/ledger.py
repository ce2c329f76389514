"""The study folder's results file: one JSON line per finished trial, appended as it arrives.

``<out>/study.json`` names the study (protocol, short, subjects, seed, trial labels); a
rerun with the same ``--out`` must be the same study and then skips every trial that has a
line in ``<out>/trials.jsonl`` whose status is not ``error`` (a task that raised is run
again; a trial the loop ended early, e.g. by an e-stop, is a result and is kept). A line cut
short by a killed process is dropped when the file is opened again.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rehab_study.core.plan import StudyKey
from rehab_study.errors import StudyError, StudyMismatch

__all__ = ['Ledger', 'jsonable']

STUDY_FILE = 'study.json'
TRIALS_FILE = 'trials.jsonl'


def jsonable(value: Any) -> Any:
    """``value`` with non-finite floats as None and tuples as lists (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


class Ledger:
    """The results of one study folder; :meth:`append` writes and syncs one trial."""

    def __init__(self, out: Path, key: StudyKey, labels: Sequence[str]) -> None:
        self.out = out
        self.key = key
        self.labels = list(labels)
        self.path = out / TRIALS_FILE
        out.mkdir(parents=True, exist_ok=True)
        ident = {'study': key.to_json(), 'trials': len(self.labels), 'labels': self.labels}
        study_file = out / STUDY_FILE
        if study_file.exists():
            try:
                old = json.loads(study_file.read_text())
            except json.JSONDecodeError as exc:
                raise StudyError(f'{study_file}: not a study file ({exc})') from exc
            if old.get('study') != ident['study'] or old.get('labels') != ident['labels']:
                raise StudyMismatch(
                    f'{out} holds another study ({old.get("study")}), not {key.to_json()}; '
                    'choose another --out or the same protocol, --short, --subjects and --seed')
        else:
            study_file.write_text(json.dumps(ident, indent=1))
        self._records: dict[str, dict[str, Any]] = {}
        self._repair_and_load()

    def _repair_and_load(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        good = data.rfind(b'\n') + 1
        if good < len(data):   # a line cut short by a killed writer
            with self.path.open('r+b') as f:
                f.truncate(good)
        for n, line in enumerate(data[:good].decode('utf-8').splitlines(), 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as exc:
                raise StudyError(f'{self.path}:{n}: not a JSON line ({exc})') from exc
            self._records[str(rec['label'])] = rec

    @property
    def records(self) -> list[dict[str, Any]]:
        """The latest record of every trial that has one, in plan order."""
        return [self._records[lb] for lb in self.labels if lb in self._records]

    def finished(self) -> set[str]:
        return {lb for lb, r in self._records.items() if r.get('status') != 'error'}

    def append(self, record: Mapping[str, Any]) -> None:
        line = json.dumps(jsonable(record), allow_nan=False, sort_keys=True) + '\n'
        with self.path.open('a', encoding='utf-8') as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        self._records[str(record['label'])] = json.loads(line)
