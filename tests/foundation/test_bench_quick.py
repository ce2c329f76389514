"""`bench/run.py --quick` as the smoke test of the benchmark suite (issue #8; make test-all).

Every benchmark runs (short durations) and the result file has the documented shape. No
timing is asserted: the quick run never fails on a target, only on a benchmark that
crashes or writes nothing.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ROW_KEYS = {'name', 'value', 'unit', 'limit', 'ratio', 'target', 'met', 'benchmark'}

#: Wall-time bound of the whole quick suite; it takes about 2 minutes on the 2-core machine.
QUICK_TIMEOUT = 420.0


# 2+ minutes of CI for a smoke run of every benchmark (timings never asserted): in
# `make test-all`, not in the CI set (`make bench-quick` runs the same on its own).
@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.timeout(QUICK_TIMEOUT + 60)
def test_quick_bench_runs_every_benchmark(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / 'bench'))
    try:
        from run import SUITE
    finally:
        sys.path.remove(str(ROOT / 'bench'))
    out = tmp_path / 'quick.json'
    proc = subprocess.run([sys.executable, str(ROOT / 'bench' / 'run.py'), '--quick',
                           '--out', str(out)], capture_output=True, text=True,
                          timeout=QUICK_TIMEOUT, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    doc = json.loads(out.read_text())
    assert doc['mode'] == 'quick' and doc['machine']['cores'] >= 1
    assert set(doc['scripts']) == set(SUITE)
    assert all(info['returncode'] == 0 for info in doc['scripts'].values()), doc['scripts']
    rows = doc['results']
    assert rows and all(set(r) == ROW_KEYS for r in rows)
    assert {r['benchmark'] for r in rows} == set(SUITE)
    # Each benchmark measured its limit beside it where it has one.
    with_limit = {r['benchmark'] for r in rows if r['limit'] is not None}
    assert {'sim_rates', 'loop', 'recorder', 'offline'} <= with_limit
    names = {r['name'] for r in rows}
    assert any('fastpath' in n for n in names) and any(' sim ' in n for n in names)
