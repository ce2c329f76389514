"""A writer process for the concurrency test (importable by a spawned interpreter)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from rehab_records.core.folder import read_session_folder
from rehab_records.core.store import RecordsStore


def record_copies(url: str, folder: str, worker: int, count: int, barrier: Any) -> None:
    """Record ``count`` copies of one real session under new names, all for one new
    patient that the other worker creates at the same time."""
    rec = read_session_folder(Path(folder))
    trials = [dataclasses.replace(t, subject='site2-p017') for t in rec.trials]
    store = RecordsStore.open(url)
    try:
        barrier.wait(60)
        for i in range(count):
            copy = dataclasses.replace(
                rec, uid=f'{rec.uid}-w{worker}-{i:02d}', trials=trials,
                content_hash=f'{rec.content_hash[:50]}{worker}{i:02d}')
            assert store.record(copy, recorded_at='2026-12-17T12:00:00Z',
                                recorded_by='runner') == 'added'
    finally:
        store.close()
