"""elbow-follow through canopen_driver_node and emulated drives: the verdicts hold (slow).

Lock-step (deterministic: the emulated plant waits for each SYNC) and the protocol's short
form; the session runner unchanged, the ``sim`` role replaced as tests/canopen/
protocol_driver.py does.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import timeouts

pytestmark = [pytest.mark.slow, pytest.mark.graph, pytest.mark.timeout(1200)]

ROOT = Path(__file__).resolve().parents[2]


def test_elbow_follow_verdicts_hold_through_the_driver(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, '-m', 'tests.canopen.protocol_driver', 'elbow-follow', '--short',
         '--out', str(tmp_path), '--quiet'],
        cwd=ROOT, capture_output=True, text=True, timeout=4 * timeouts.SESSION)
    sessions = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    assert sessions, proc.stdout + proc.stderr
    verdicts = json.loads((sessions[-1] / 'verdicts.json').read_text())
    assert verdicts and all(v['passed'] for v in verdicts), (verdicts, proc.stdout[-2000:])
    metrics = json.loads((sessions[-1] / 'metrics.json').read_text())
    assert all(t['status'] == 'done' for t in metrics['trials'])
    logs = list((sessions[-1] / 'logs').rglob('canopen_driver.log'))
    assert len(logs) == 2 and all('CiA 402 drive configured' in p.read_text() for p in logs)
