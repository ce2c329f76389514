"""rehab-study on a real Dask cluster: a scheduler and two workers, each its own process on
localhost; one worker is killed while the study runs, and the study still completes with
exactly the results of a ``--engine local`` run of the same seed."""

from __future__ import annotations

from pathlib import Path

from rehab_study import cli
from tests.study._support import (
    STUDY_RUN,
    Cluster,
    by_label,
    kill_a_worker_mid_study,
    read_trials,
)


def test_a_killed_worker_loses_no_trial(dask_cluster: Cluster, tmp_path: Path) -> None:
    args = ['finger-game', '--short', '--subjects', '8', '--seed', '5', '--quiet']
    rows = kill_a_worker_mid_study(dask_cluster, tmp_path / 'dask',
                                   [*args, '--trial', 'synthetic:0.4'], after=3, total=16,
                                   bound=STUDY_RUN)
    assert len(rows) == 16 and len({r['label'] for r in rows}) == 16
    assert all(r['status'] == 'done' for r in rows)
    assert len({r['host'] for r in rows}) <= 2
    assert cli.main([*args, '--engine', 'local', '--trial', 'synthetic',
                     '--out', str(tmp_path / 'local')]) == 0
    assert by_label(rows) == by_label(read_trials(tmp_path / 'local'))
    summary = (tmp_path / 'dask' / 'summary.json').read_text()
    assert summary == (tmp_path / 'local' / 'summary.json').read_text()


def test_failed_tasks_are_retried_on_the_cluster(dask_cluster: Cluster, tmp_path: Path) -> None:
    fail = tmp_path / 'fail'
    fail.mkdir()
    out = tmp_path / 's'
    code = cli.main(['finger-game', '--short', '--subjects', '4', '--quiet', '--retries', '1',
                     '--scheduler', dask_cluster.address, '--trial', f'synthetic:0:{fail}',
                     '--out', str(out)])
    assert code == 0
    rows = read_trials(out)
    assert len(rows) == 8 and all(r['status'] == 'done' for r in rows)
    assert len(list(fail.glob('*.failed-once'))) == 8      # every trial failed once first
