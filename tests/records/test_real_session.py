"""Two real rehab-session runs of one virtual subject into one records store: each session
is recorded, and the second one's RBF model starts where the first one's ended.

Marked slow: two lock-step graphs, 25-60 s each on this machine (`pytest -m slow
tests/records`)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rehab_records.cli import progress as progress_cli
from rehab_records.core.store import RecordsStore
from rosbags.highlevel import AnyReader

from tests.support import timeouts

from . import _golden

EXE = str(Path(sys.executable).parent / 'rehab-session')
LABEL = '000-field-healthy-s00-r0'
N_RBF = 15   # the protocol's n_rbf: b of the flexion half is a_hat[j][n_rbf]


def _run(out: Path, store: str) -> Path:
    proc = subprocess.run([EXE, str(_golden.DATA / 'records-finger-aan.yaml'), '--quiet',
                           '--jobs', '1', '--out', str(out), '--records', store,
                           '--carry-adaptation'],
                          capture_output=True, text=True, timeout=timeouts.SESSION)
    assert proc.returncode in (0, 1), proc.stderr[-3000:]   # 1: a verdict, not a crash
    assert 'records: ' in proc.stderr and ' added in ' in proc.stderr, proc.stderr[-3000:]
    return Path(proc.stdout.strip().splitlines()[-1])


def _first_estimate(folder: Path) -> float:
    """b_alpha[0] of the first controller/status that reports the estimates."""
    bag = folder / 'bag' / LABEL
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic.endswith('controller/status')]
        for c, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            values = dict(zip(msg.parameter_name, msg.parameter_value, strict=True))
            if 'b_alpha[0]' in values:
                return float(values['b_alpha[0]'])
    raise AssertionError(f'no controller/status with b_alpha[0] in {bag}')


@pytest.mark.slow
def test_two_real_sessions_record_and_carry_the_model(tmp_path: Path) -> None:
    store = str(tmp_path / 'lab' / 'records.sqlite')
    first = _run(tmp_path / 'sessions', store)
    end = json.loads((first / 'adaptation' / f'{LABEL}.json').read_text())
    assert 'records_state_id' not in end            # saved by the controller node
    second = _run(tmp_path / 'sessions', store)
    start = json.loads((second / 'adaptation' / f'{LABEL}.start.json').read_text())
    assert start['from_session'] == first.name and start['state'] == end['state']
    log = (second / 'logs' / LABEL / 'controller.log').read_text()
    assert 'adaptation state loaded' in log
    b_end = end['state']['a_hat'][0][N_RBF]
    assert abs(b_end) > 1e-3                        # session 1 learned something
    # The estimate starts where it ended (the first report comes a few ticks in).
    assert abs(_first_estimate(second) - b_end) < 1e-6 * max(1.0, abs(b_end))
    assert abs(_first_estimate(first)) < 1e-3      # session 1 started from zero
    with RecordsStore.open(store) as s:
        assert [x.uid for x in s.sessions()] == [first.name, second.name]
        chain = s.adaptation_history(_golden.SUBJECT, 'finger', 'rbf_aan')
        assert [a.loaded_id for a in chain] == [None, chain[0].id]
        assert dict(chain[0].state) == end['state']
        metrics = json.loads((second / 'metrics.json').read_text())['trials'][0]['metrics']
        stored = s.session(second.name).trials[0].metrics
        assert all(stored[k] == v for k, v in metrics.items())
        assert s.session(second.name).software['rehab_records']
    page = tmp_path / 'progress.html'
    assert progress_cli.main([_golden.SUBJECT, '--records', store, '--out', str(page)]) == 0
    assert first.name in page.read_text() and second.name in page.read_text()
