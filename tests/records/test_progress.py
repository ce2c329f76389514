"""Three real sessions of one virtual subject give a progress report whose trends are the
per-session metrics, with plots and the change from the first session."""

from __future__ import annotations

import json
import math
import re
import stat
from pathlib import Path

import pytest
from rehab_records.cli import progress as progress_cli
from rehab_records.core.folder import read_session_folder
from rehab_records.core.progress import TRENDS, compute_progress
from rehab_records.core.store import RecordsStore

from . import _golden

NOW = '2026-12-17T12:00:00Z'


def _expected(family: str, how: str) -> dict[str, list[float]]:
    """Straight from the metrics.json files: series -> value per session."""
    out: dict[str, list[float]] = {}
    docs = [_golden.metrics_doc(f) for f in _golden.folders()]
    names = sorted({k for d in docs for t in d['trials'] for k in t['metrics']
                    if k == family or k.startswith(family + '.')})
    for name in names:
        vals = []
        for d in docs:
            xs = [float(t['metrics'][name]) for t in d['trials']
                  if t['subject'] == _golden.SUBJECT and t['status'] == 'done']
            vals.append(sum(xs) if how == 'sum' else sum(xs) / len(xs))
        out[name] = vals
    return out


@pytest.fixture
def filled(store_url: str) -> str:
    with RecordsStore.open(store_url) as store:
        for f in _golden.folders():
            store.record(read_session_folder(f), recorded_at=NOW, recorded_by='import')
    return store_url


def test_trends_equal_the_per_session_metrics(filled: str) -> None:
    with RecordsStore.open(filled) as store:
        progress = compute_progress(_golden.SUBJECT, store.history(_golden.SUBJECT))
    assert [p.uid for p in progress.points] == [f.name for f in _golden.folders()]
    checked = 0
    for trend in TRENDS:
        if not trend.family:
            continue
        for name, values in _expected(trend.family, trend.how).items():
            assert progress.values(name) == values, name
            c = progress.changes[name]
            assert (c.first, c.last, c.delta) == (values[0], values[-1],
                                                  values[-1] - values[0])
            checked += 1
    # P, ROM, S, W, RMS error and cycle errors per finger, assistance count and time:
    assert checked >= 2 * 9 + 2
    for name in ('motor_function_index.index', 'rom_max.middle', 'strength.index',
                 'work.index', 'position_error_rms.index', 'assistance_count',
                 'assistance_time', 'cycle_rms_ref_vs_mean.index'):
        assert name in progress.series, name
    # the sessions differ: each started from the model the previous one ended with
    err = progress.values('position_error_rms.index')
    assert len(set(err)) == 3
    docs = [_golden.metrics_doc(f) for f in _golden.folders()]
    minutes = [d['trials'][0]['metrics']['duration'] / 60.0 for d in docs]
    assert progress.values('dose.minutes') == minutes
    assert progress.values('dose.repetitions') == [d['trials'][0]['metrics']['cycles']
                                                   for d in docs]


def test_rehab_progress_writes_an_owner_only_page_with_plots(tmp_path: Path) -> None:
    # The page does not depend on the back end (the trends test above runs on both).
    filled = str(tmp_path / 'records.sqlite')
    with RecordsStore.open(filled) as store:
        for f in _golden.folders():
            store.record(read_session_folder(f), recorded_at=NOW, recorded_by='import')
    out = tmp_path / 'report' / 'p.html'
    assert progress_cli.main([_golden.SUBJECT, '--records', filled, '--out', str(out)]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    page = out.read_text()
    assert page.count('<img alt=') >= 8            # one plot per trend with data
    m = re.search(r'<script type="application/json" id="rehab-progress-data">(.*?)</script>',
                  page, re.S)
    assert m is not None
    data = json.loads(m.group(1).replace('<\\/', '</'))
    assert data['subject'] == _golden.SUBJECT and len(data['sessions']) == 3
    for trend in TRENDS:
        if trend.family:
            for name, values in _expected(trend.family, trend.how).items():
                got = [math.nan if v is None else v for v in data['series'][name]['values']]
                assert got == values, name
    change = data['change_from_first']['position_error_rms.index']
    err = data['series']['position_error_rms.index']['values']
    assert change['delta'] == err[-1] - err[0]
    assert 'change from the first session' in page.lower()
    assert progress_cli.main(['nobody-p1', '--records', filled, '--out',
                              str(tmp_path / 'x.html')]) == 1
    assert progress_cli.main(['Jane.Doe-1950-03-14', '--records', filled]) == 2
