"""rehab-report renders a self-contained HTML page with non-empty embedded plots."""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from rehab_metrics.cli import analyze, report
from tests.metrics.test_analyze import write_bag
from tests.metrics.test_session import elbow_events, sup


def _subject_events(subject: str, lag: float) -> list:
    ev = (elbow_events(t0=0.25, cycles=3, offset=lag)
          + elbow_events(trial=1, t0=7.0, cycles=3, offset=lag + 0.05))
    for t, st in ((0.1, 3), (1.0, 4), (2.0, 3)):
        m = sup(t, st)
        m.subject_id = subject
        ev.append(('supervisor/state', t, m))
    return sorted(ev, key=lambda e: e[1])


def _images(page: str) -> list[np.ndarray]:
    out = []
    for b64 in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page):
        out.append(mpimg.imread(io.BytesIO(base64.b64decode(b64)), format='png'))
    return out


def test_report_from_a_folder_of_bags(tmp_path: Path) -> None:
    session = tmp_path / 'session'
    write_bag(session / 'bag' / 'subject_a', _subject_events('A', 0.1), extra_topic=False)
    write_bag(session / 'bag' / 'subject_b', _subject_events('B', 0.3), extra_topic=False)
    assert report.main([str(session), '--quiet']) == 0
    page = (session / 'report.html').read_text()
    for section in ('Trajectories', 'Assistance', 'Cycles', 'Distributions'):
        assert f'<h2>{section}</h2>' in page
    images = _images(page)
    # per bag: trajectories, assistance, 2 trials of cycle profiles; then P, ROM, S, W,
    # position error and assistance-count box plots over the 4 trials of 2 subjects
    assert len(images) == 2 * 4 + 6
    for img in images:
        assert img.shape[0] > 100 and img.shape[1] > 100
        assert float(np.std(img[..., :3])) > 0.01   # not a blank canvas
    assert 'src="http' not in page and '<script' not in page  # self-contained
    assert 'motor_function_index.elbow' in page


def test_report_from_metrics_json_only(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'raw' / 'bag' / 'run', _subject_events('C', 0.1),
                    extra_topic=False)
    out = tmp_path / 'session'
    assert analyze.main([str(bag), '--quiet', '--out', str(out)]) == 0
    assert report.main([str(out), '--quiet']) == 0
    page = (out / 'report.html').read_text()
    assert len(_images(page)) >= 4
    data = json.loads((out / 'metrics.json').read_text())
    assert data['subject_id'] == 'C'


def test_report_with_nothing_to_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    assert report.main([str(tmp_path), '--quiet']) == 2
    assert 'nothing to report' in capsys.readouterr().err
