"""The real in-process loop in a study: one trial re-run alone gives the numbers it gave in
the study, and (slow) real trials survive a worker killed on a Dask cluster."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from rehab_study.core.plan import StudyKey, study_protocol
from rehab_study.trial import run_plan

from rehab_study import cli
from tests.study._support import (
    REAL_STUDY_RUN,
    Cluster,
    by_label,
    kill_a_worker_mid_study,
    read_trials,
)


def test_one_real_trial_alone_equals_the_same_trial_in_the_study(tmp_path: Path,
                                                                 tiny_protocol: Path) -> None:
    """The real in-process loop: the first 2 trials (of 2 s) of a study of 2 subjects, then
    trial 1 (a drawn subject) rebuilt from (protocol, subjects, seed, index) alone gives the
    same numbers."""
    out = tmp_path / 's'
    code = cli.main([str(tiny_protocol), '--short', '--subjects', '2', '--engine', 'local',
                     '--seed', '11', '--max-trials', '2', '--quiet', '--out', str(out)])
    assert code == 1          # 2 of 4 trials run: the study is not complete
    rows = read_trials(out)
    assert [r['status'] for r in rows] == ['done'] * 2
    assert rows[1]['subject'] == 'moderate-s01' and rows[1]['patient_seed'] == 12
    proto = study_protocol(StudyKey(str(tiny_protocol), True, 2, 11))
    alone = run_plan(proto, proto.trials[1])
    assert alone['status'] == 'done'
    stored = rows[1]['metrics']
    assert isinstance(stored, dict) and len(stored) > 20
    assert {k: v for k, v in alone['metrics'].items() if math.isfinite(v)} == stored


@pytest.mark.slow
@pytest.mark.timeout(int(3 * REAL_STUDY_RUN))   # the cluster run, then the same 8 trials here
def test_real_trials_survive_a_killed_worker(dask_cluster: Cluster, tmp_path: Path,
                                             tiny_protocol: Path) -> None:
    """The same with the real in-process loop (2 s trials of finger-game, 4 subjects)."""
    args = [str(tiny_protocol), '--short', '--subjects', '4', '--seed', '9', '--quiet']
    rows = kill_a_worker_mid_study(dask_cluster, tmp_path / 'dask', args, after=2, total=8,
                                   bound=REAL_STUDY_RUN)
    assert len(rows) == 8 and all(r['status'] == 'done' for r in rows)
    assert cli.main([*args, '--engine', 'local', '--out', str(tmp_path / 'local')]) in (0, 1)
    assert by_label(rows) == by_label(read_trials(tmp_path / 'local'))
