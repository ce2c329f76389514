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

#: Protocols whose expected outcome does not hold yet because of a node's behaviour (not
#: the runner's): xfail with the reason, so the run still shows what happens.
KNOWN: dict[str, str] = {}

#: Known failures whose verdict is decided by noise (it passes or fails from run to run):
#: their xfail is not strict.
NOISY: set[str] = set()


#: Short variants CI runs through the whole graph (bags, folder, verdicts); every other
#: short variant is marked slow and runs on demand with `pytest -m slow tests/bringup`.
#: In CI the whole graph runs elbow-follow in a namespace (below); every protocol's
#: verdicts come from the in-process tier (tests/bringup/test_protocol_inprocess.py, the
#: same cores in the station's tick order, a graph run's metrics to 1e-9). elbow-impedance
#: and rehabroby-dob (48 and 41 s of a loaded CI run) moved to make test-all.
CI_SHORT: set[str] = set()


def _short_params(names: list[str]) -> list:  # noqa: ANN001
    return [p if (isinstance(p, str) and p in CI_SHORT) or not isinstance(p, str)
            else pytest.param(p, marks=pytest.mark.slow) for p in _params(names)]


def _params(names: list[str]) -> list:  # noqa: ANN001
    # Known failures stay out of CI (slow) and are strict unless noise decides them: the
    # day one passes, the xfail itself fails and tells us to move it back into CI.
    return [pytest.param(n, marks=[pytest.mark.slow,
                                   pytest.mark.xfail(reason=KNOWN[n], strict=n not in NOISY)])
            if n in KNOWN else n for n in names]


def _check(run, protocol: str) -> None:  # noqa: ANN001
    assert run.folder is not None, run.explain()
    assert run.folder.name.endswith(protocol)
    for name in ('metrics.json', 'report.html', 'config.yaml', 'verdicts.json'):
        assert (run.folder / name).is_file(), name
    bags = sorted((run.folder / 'bag').iterdir())
    assert bags and all(list(b.glob('*.mcap')) for b in bags)
    # About a person: the folder and everything in it is the owner's only.
    assert run.folder.stat().st_mode & 0o077 == 0
    assert all(p.stat().st_mode & 0o077 == 0 for p in run.folder.rglob('*')), \
        [str(p) for p in run.folder.rglob('*') if p.stat().st_mode & 0o077][:5]
    failed = [v for v in run.verdicts() if not v['passed']]
    assert run.returncode == 0 and not failed, f'{failed}\n{run.explain()}'


@pytest.mark.graph
# The session's own bound, not the suite's 300 s: a trial whose graph is restarted after a
# discovery failure (180 s wait) must still fit (CI saw arm-reaching short need one).
@pytest.mark.timeout(SHORT_TIMEOUT + 60.0)
@pytest.mark.parametrize('protocol', _short_params(list_protocols()))
def test_short_protocol_runs_and_holds(protocol: str, tmp_path: Path, domain: int) -> None:
    run = run_session([protocol, '--short', '--quiet'], tmp_path, domain, SHORT_TIMEOUT)
    _check(run, protocol)
    assert len(sorted((run.folder / 'bag').iterdir())) == len(
        load_protocol(protocol, short=True).trials)


@pytest.mark.slow
@pytest.mark.graph
@pytest.mark.parametrize('protocol', _params(list_protocols()))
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
def test_elbow_follow_short_under_two_minutes_in_a_namespace(tmp_path: Path,
                                                             domain: int) -> None:
    """`rehab-session elbow-follow --short` including start-up, as a station /station2."""
    run = run_session(['elbow-follow', '--short', '--quiet', '--namespace', '/station2'],
                      tmp_path, domain, 300.0)
    _check(run, 'elbow-follow')
    assert run.wall < 120.0, run.explain()
    assert '/station2/robot_state' in {t.name for t in _bag_topics(run.folder)}


@pytest.mark.slow
@pytest.mark.graph
def test_default_session_with_a_moderate_patient_under_two_minutes(tmp_path: Path,
                                                                   domain: int) -> None:
    """`make demo`: the full elbow-follow with a moderate virtual patient writes its report
    within 2 minutes (its verdicts are those of a healthy follower; see docs/protocols.md)."""
    run = run_session(['elbow-follow', '--patient', 'moderate', '--quiet'], tmp_path, domain,
                      600.0)
    assert run.folder is not None and run.returncode in (0, 1), run.explain()
    assert (run.folder / 'report.html').is_file()
    import json
    trials = json.loads((run.folder / 'metrics.json').read_text())['trials']
    assert [t['status'] for t in trials] == ['done', 'done'], run.explain()
    assert run.wall < 120.0, run.explain()


@pytest.mark.slow   # the station shape (the default) covers the in-process loop in CI
@pytest.mark.graph
def test_fast_path_session_holds_like_the_default(tmp_path: Path, domain: int) -> None:
    """The seed-000 follow protocol with the controller inside the sim's loop: the same
    verdicts hold, and the session records which shape ran."""
    import yaml

    run = run_session(['elbow-follow', '--short', '--quiet', '--fast-path'], tmp_path, domain,
                      SHORT_TIMEOUT)
    _check(run, 'elbow-follow')
    config = yaml.safe_load((run.folder / 'config.yaml').read_text())
    assert config['options']['shape'] == 'fastpath'
    assert [n['executable'] for n in config['graph']].count('fastpath_node') == 1
    assert not {'sim_node', 'controller_node'} & {n['executable'] for n in config['graph']}


@pytest.mark.realtime   # make test-all: a loaded 2-core CI machine cannot hold their rate
@pytest.mark.graph
@pytest.mark.timeout(SHORT_TIMEOUT + 60.0)
@pytest.mark.parametrize('protocol', list_protocols())
def test_short_protocol_holds_in_real_time(protocol: str, tmp_path: Path, domain: int) -> None:
    """`rehab-session <id> --short --realtime` as a user types it: the station process
    paces the loop on the wall clock; every verdict holds, no trial stops on stale data or
    a limit, and the driver's loop kept its rate."""
    import json

    import yaml

    run = run_session([protocol, '--short', '--realtime', '--quiet'], tmp_path, domain,
                      SHORT_TIMEOUT)
    _check(run, protocol)
    config = yaml.safe_load((run.folder / 'config.yaml').read_text())
    assert config['options']['shape'] == 'station'
    trials = json.loads((run.folder / 'metrics.json').read_text())['trials']
    assert all(t['status'] == 'done' and not t.get('pre_start_resets') for t in trials), \
        run.explain()
