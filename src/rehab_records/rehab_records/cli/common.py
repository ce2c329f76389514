"""What the records command lines share: the store option and opening a store."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from rehab_records.core.store import RecordsStore, normalize_url, safe_url
from rehab_records.errors import RecordsError
from rehab_records.runner import DEFAULT_STORE_NAME

ENV = 'REHAB_RECORDS'


def default_url() -> str:
    """``$REHAB_RECORDS``, else ``./sessions/records.sqlite`` (where ``rehab-session`` run
    from the same folder with its default ``--out sessions`` records)."""
    return os.environ.get(ENV) or str(Path('sessions') / DEFAULT_STORE_NAME)


def add_store_option(p: argparse.ArgumentParser) -> None:
    p.add_argument('--records', metavar='URL', default=None,
                   help=f'records store: a file path, sqlite:///PATH or postgresql://... '
                   f'(default ${ENV}, else ./sessions/{DEFAULT_STORE_NAME})')


def open_store(url: str | None, *, create: bool) -> RecordsStore:
    """Open the store; without ``create`` a missing SQLite file is an error instead of a
    new empty store."""
    url = url or default_url()
    u = normalize_url(url)
    if not create and u.get_backend_name() == 'sqlite' and u.database and \
            not Path(u.database).exists():
        raise RecordsError(f'no records store at {u.database} (give --records URL, set '
                           f'${ENV}, or record a session first)')
    return RecordsStore.open(url)


def describe(url: str | None) -> str:
    return safe_url(url or default_url())
