"""Every protocol through the full multi-process graph, with its expected outcome holding.

The ``short`` variants run in CI (marked ``graph``); the full protocols are marked ``slow``
(``pytest -m slow tests/bringup``) and take from minutes to about an hour each.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rehab_bringup.core.protocol import list_protocols, load_protocol

from ._run import run_session

#: Wall-time bound of one short protocol (measured times in docs/protocols.md).
SHORT_TIMEOUT = 900.0


def _check(run, protocol: str) -> None:  # noqa: ANN001
    assert run.folder is not None, run.explain()
    assert run.folder.name.endswith(protocol)
    for name in ('metrics.json', 'report.html', 'config.yaml', 'verdicts.json'):
        assert (run.folder / name).is_file(), name
    bags = sorted((run.folder / 'bag').iterdir())
    assert bags and all(list(b.glob('*.mcap')) for b in bags)
    failed = [v for v in run.verdicts() if not v['passed']]
    assert run.returncode == 0 and not failed, f'{failed}\n{run.explain()}'


@pytest.mark.graph
@pytest.mark.parametrize('protocol', list_protocols())
def test_short_protocol_runs_and_holds(protocol: str, tmp_path: Path, domain: int) -> None:
    run = run_session([protocol, '--short', '--quiet'], tmp_path, domain, SHORT_TIMEOUT)
    _check(run, protocol)
    assert len(sorted((run.folder / 'bag').iterdir())) == len(
        load_protocol(protocol, short=True).trials)


@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('protocol', list_protocols())
def test_full_protocol_runs_and_holds(protocol: str, tmp_path: Path, domain: int) -> None:
    p = load_protocol(protocol)
    run = run_session([protocol, '--quiet'], tmp_path, domain, 600.0 + 60.0 * p.total_sim_time())
    _check(run, protocol)


def _bag_topics(folder: Path) -> list:  # noqa: ANN001
    import yaml

    meta = yaml.safe_load(next((folder / 'bag').glob('*/metadata.yaml')).read_text())
    info = meta['rosbag2_bagfile_information']['topics_with_message_count']

    class T:
        def __init__(self, name: str) -> None:
            self.name = name
    return [T(t['topic_metadata']['name']) for t in info]


@pytest.mark.graph
def test_default_elbow_follow_with_a_moderate_patient_under_two_minutes(
        tmp_path: Path, domain: int) -> None:
    # Also a station namespace: every topic and service of the graph under /station2.
    run = run_session(['elbow-follow', '--short', '--patient', 'moderate', '--quiet',
                       '--namespace', '/station2'], tmp_path, domain, 300.0)
    _check(run, 'elbow-follow')
    assert run.wall < 120.0, run.explain()
    assert '/station2/robot_state' in {t.name for t in _bag_topics(run.folder)}
