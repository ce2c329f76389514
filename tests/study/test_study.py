"""rehab-study in this process: resume, reproducibility, the report's numbers, the plan."""

from __future__ import annotations

import html.parser
import json
import statistics
from pathlib import Path

import pytest
from rehab_study.core.ledger import Ledger
from rehab_study.core.plan import StudyKey, study_protocol
from rehab_study.errors import StudyMismatch

from rehab_study import cli
from tests.study._support import read_trials


def _study(out: Path, *extra: str, subjects: int = 6, protocol: str = 'finger-game') -> int:
    return cli.main([protocol, '--short', '--subjects', str(subjects), '--engine', 'local',
                     '--trial', 'synthetic', '--quiet', '--out', str(out), *extra])


def test_resume_runs_every_trial_once(tmp_path: Path) -> None:
    out = tmp_path / 's'
    assert _study(out, '--max-trials', '5') == 1          # 7 of 12 trials missing: FAIL
    first = read_trials(out)
    assert len(first) == 5
    assert _study(out) == 0
    rows = read_trials(out)
    labels = [r['label'] for r in rows]
    assert len(rows) == 12 and len(set(labels)) == 12      # none run twice
    assert rows[:5] == first                                 # the first run's lines kept
    runs = [json.loads(line) for line in (out / 'runs.jsonl').read_text().splitlines()]
    assert [r['trials_run'] for r in runs] == [5, 7]
    assert _study(out) == 0                                  # nothing left to run
    assert len(read_trials(out)) == 12


def test_a_cut_line_is_dropped_and_another_study_refused(tmp_path: Path) -> None:
    out = tmp_path / 's'
    assert _study(out, '--max-trials', '3') == 1
    with (out / 'trials.jsonl').open('a') as f:
        f.write('{"label": "003-target-50-moder')           # a writer killed mid-line
    assert _study(out) == 0
    rows = read_trials(out)
    assert len(rows) == 12 and len({r['label'] for r in rows}) == 12
    with pytest.raises(StudyMismatch):
        Ledger(out, StudyKey('finger-game', True, 6, 301), [])
    assert _study(out, '--seed', '301') == 2                 # the CLI says so too


class _Summary(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.inside = False
        self.text = ''

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.inside = tag == 'script' and ('id', 'study-summary') in attrs

    def handle_data(self, data: str) -> None:
        if self.inside:
            self.text += data


def test_report_means_equal_the_trial_results(tmp_path: Path) -> None:
    out = tmp_path / 's'
    assert _study(out, subjects=15) == 0
    page = (out / 'report.html').read_text()
    assert page.count('<img') >= 1 and 'violin' in page
    parser = _Summary()
    parser.feed(page)
    summary = json.loads(parser.text)
    assert summary == json.loads((out / 'summary.json').read_text())
    rows = read_trials(out)
    for cond in summary['conditions']:
        for metric, dist in summary['distributions'][cond].items():
            vals = [r['metrics'][metric] for r in rows if r['condition'] == cond]
            assert dist['n'] == len(vals) == 15
            assert dist['mean'] == pytest.approx(statistics.fmean(vals), rel=1e-12)
            assert dist['sd'] == pytest.approx(statistics.stdev(vals), rel=1e-9)
            assert dist['median'] == pytest.approx(statistics.median(vals), rel=1e-12)
            # the tables print the same numbers
            assert f'<td>{dist["mean"]:.4g}</td>' in page or metric not in summary[
                'key_metrics']
    # the protocol's verdicts on the population: the mean success rate per alpha
    v = {x['assertion']: x for x in summary['verdicts']}
    sr1 = statistics.fmean(r['metrics']['success_rate'] for r in rows
                           if r['vars']['alpha'] == 1)
    assert v['success_rate within 0.15 of alpha / (alpha + 1) [alpha=1]']['value'] == \
        pytest.approx(sr1, rel=1e-12)
    eff = [e for e in summary['effects'] if e['metric'] == 'success_rate']
    assert len(eff) == 1 and eff[0]['design'] == 'paired' and eff[0]['n_a'] == 15
    assert eff[0]['ci_low'] < eff[0]['g'] < eff[0]['ci_high']


def test_the_seed_names_the_population(tmp_path: Path) -> None:
    assert _study(tmp_path / 'a', '--seed', '7') == 0
    assert _study(tmp_path / 'b', '--seed', '7') == 0
    assert _study(tmp_path / 'c', '--seed', '8') == 0
    a, b, c = (read_trials(tmp_path / x) for x in 'abc')
    assert [r['metrics'] for r in a] == [r['metrics'] for r in b]
    assert [r['metrics'] for r in a] != [r['metrics'] for r in c]
    proto = study_protocol(StudyKey('finger-game', True, 6, 7))
    # the protocol loader's seed equation under the study seed: S + s + N r
    assert [t.patient_seed for t in proto.trials] == [7 + s for _ in range(2) for s in range(6)]
    assert {t.population_seed for t in proto.trials} == {7}
    default = study_protocol(StudyKey('finger-game', True, 6, 300))
    assert [t.patient_seed for t in default.trials] == [300 + s for _ in range(2)
                                                        for s in range(6)]
