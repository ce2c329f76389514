"""The long browser runs (``-m slow``): every robot's patient display against its own live
station (with a screenshot each), a whole elbow-follow trial driven from the console, the
finger game's notes and judged hits, teach-in on the lower limb, and the click-to-ESTOP
latency over 50 clicks.

``REHAB_UI_SCREENSHOTS=1`` writes the screenshots to docs/ui/ (the committed ones come
from that run); otherwise they go to the test's temporary folder.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from rehab_interfaces.msg import Disturbance, NoteResult
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import DomainLease, RosClient
from tests.ui.browser import chromium, wait_js
from tests.ui.station import start_station
from tests.ui.test_station_browser import Rig, estop_cycle

pytestmark = [pytest.mark.slow, pytest.mark.graph]

#: Largest robot-time gap between two page updates the checks allow for, s (30 updates per
#: wall second; lock-step may run the loop faster than real time).
GAP = 0.1
DOCS_UI = Path(__file__).resolve().parents[2] / 'docs' / 'ui'

ROBOTS: dict[str, list[str]] = {
    'elbow': ['--exercise', 'elbow_flexion_14s', '--patient', 'healthy'],
    'rehabroby': ['--exercise', 'rehabroby_elbow_90', '--patient', 'healthy'],
    'finger': ['--protocol', 'finger-game', '--short'],
    'planar_arm': ['--protocol', 'arm-reaching', '--short'],
    'parallel4': ['--param', 'trajectory.kind=sinusoid', '--param',
                  'trajectory.amplitude=[0.03]', '--param', 'trajectory.completion_time=3.0'],
    'lowerlimb': ['--protocol', 'lowerlimb-activities', '--short'],
}


@pytest.fixture
def rig_factory(tmp_path: Path) -> Iterator[Any]:
    made: list[tuple[Any, Any, Any, Any]] = []

    def make(args: list[str], width: int = 1280, height: int = 720) -> Rig:
        lease = DomainLease()
        ros = RosClient(lease.domain_id)
        station = start_station(lease.domain_id, tmp_path / f'station{len(made)}', args)
        browser = chromium(width, height)
        ctx = browser.__enter__()
        made.append((lease, ros, station, browser))
        r = Rig(station, ros, ctx)
        r.set_secret(station.secret)
        r.wait_state('READY', timeout=2 * timeouts.NODE_START)
        return r

    yield make
    for lease, ros, station, browser in made:
        browser.__exit__(None, None, None)
        code = station.stop()
        ros.close()
        lease.release()
        assert code == 0, station.logs()


def _stamp(msg: Any) -> float:
    return float(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)


def _shot(rig: Any, robot: str, tmp_path: Path) -> None:
    out = DOCS_UI if os.environ.get('REHAB_UI_SCREENSHOTS') == '1' else tmp_path
    out.mkdir(parents=True, exist_ok=True)
    rig.patient.screenshot(path=str(out / f'patient-{robot}.png'))
    if robot == 'elbow':
        rig.console.set_viewport_size({'width': 1280, 'height': 900})
        rig.console.screenshot(path=str(out / 'console-elbow.png'))


def _bag_states(folder: Path) -> tuple[Any, Any]:
    """Stamps (s) and positions of every robot_state in the session's bag(s)."""
    from rclpy.serialization import deserialize_message

    from rehab_interfaces.msg import RobotState
    from rehab_metrics.core.bag import BagReader

    rows: list[tuple[float, list[float]]] = []
    for bag in sorted({p.parent for p in folder.glob('bag/*/*.mcap')}):
        reader = BagReader(bag)
        topics = [t for t in reader.topics if t.rsplit('/', 1)[-1] == contract.ROBOT_STATE]
        for m in reader.raw_messages(topics):
            msg = deserialize_message(m.data, RobotState)
            rows.append((_stamp(msg), list(msg.position)))
    assert rows, f'no robot_state in the bags of {folder}'
    rows.sort(key=lambda r: r[0])
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])


@pytest.mark.parametrize('robot', list(ROBOTS))
def test_every_robot_display_follows_its_robot(robot: str, rig_factory: Any,
                                               tmp_path: Path) -> None:
    rig = rig_factory([robot, *ROBOTS[robot]])
    assert rig.patient.evaluate('() => rehab.hello.robot.name') == robot
    assert rig.click('#btn-start')['ok']
    rig.wait_state('RUNNING', 'ASSISTING')
    rig.states.clear()
    before = rig.patient.evaluate('() => rehab.history.length')
    first = rig.patient.locator('#display').screenshot()

    def moved() -> bool:
        if len(rig.states) < 10:
            return False
        q = np.array([s.position for s in rig.states])
        return bool(np.max(np.ptp(q, axis=0)) > 0.01)
    rig.ros.spin_until(moved, timeouts.SESSION / 2, f'the {robot} to move')
    rig.spin(1.0)
    second = rig.patient.locator('#display').screenshot()
    history = rig.patient.evaluate(f'() => rehab.history.slice({before})')
    ranges = np.array([j['upper'] - j['lower'] for j in
                       rig.patient.evaluate('() => rehab.hello.robot.joints')])
    # The truth is the session's bag: the recorder is a lock-step observer, so it holds every
    # robot_state the robot passed through (this test's own reader may lose states when a
    # lock-step station outruns it). The station is stopped to close the bag.
    _shot(rig, robot, tmp_path)
    page_errors = list(rig.patient.errors)
    assert rig.station.stop() == 0, rig.station.logs()
    ts, qs = _bag_states(rig.station.folder)
    period = float(np.median(np.diff(ts)))   # the robot's control period
    errors, excess = [], []
    for h in history:
        window = (ts >= h['t'] - GAP) & (ts <= h['t'] + GAP)
        complete = window.sum() > 1 and np.max(np.diff(ts[window])) <= 2.5 * period
        if complete and ts[0] + GAP <= h['t'] <= ts[-1] - GAP:
            truth = np.array([np.interp(h['t'], ts, qs[:, j]) for j in range(qs.shape[1])])
            err = np.abs(np.array(h['q'], dtype=float) - truth)
            # The page draws the chord between two updates (real samples at most GAP of
            # robot time apart): it may leave the curve by what the robot moves meanwhile.
            near = qs[window]
            bound = np.max(np.abs(near - truth), axis=0) + 1e-3 * ranges
            errors.append(err / ranges)
            excess.append(float(np.max(err - bound)))
    assert len(errors) > 10, f'{len(errors)} drawn samples in the ROS window'
    worst = float(np.max(errors))
    print(f'{robot}: {len(errors)} drawn samples, worst |drawn - robot_state| '
          f'{worst * 100:.3f} % of the joint range')
    assert max(excess) <= 0.0, f'drawn value off robot_state by {max(excess):.3g} beyond bound'
    assert first != second
    assert not page_errors, page_errors


def test_elbow_follow_trial_from_the_console(rig_factory: Any) -> None:
    rig = rig_factory(['elbow', '--protocol', 'elbow-follow', '--short'])
    assert rig.click('#btn-start')['ok']
    rig.wait_state('RUNNING', 'ASSISTING')
    rig.ros.spin_until(lambda: bool(rig.states) and _stamp(rig.states[-1]) > 2.0,
                       timeouts.SESSION, 'two seconds of the trial')
    assert rig.click('#btn-pause')['ok']
    rig.wait_state('PAUSED')
    assert rig.click('#btn-resume')['ok']
    rig.wait_state('RUNNING', 'ASSISTING')
    rig.spin(1.0)
    assert rig.click('#btn-stop')['ok']
    rig.wait_state('DONE')
    folder = rig.station.folder
    wait_js(rig.console, '() => rehab.events.recorder && rehab.events.recorder.report',
            'the report link', 120.0, rig.spin)
    metrics = json.loads((folder / 'metrics.json').read_text())
    trial = metrics['trials'][0]
    assert trial['status'] == 'done' and trial['condition'] == 'follow', trial.get('error')
    assert {'PAUSED', 'RUNNING', 'DONE'} <= set(trial['states'])
    assert 'position_error_rms.elbow' in trial['metrics']
    for name in ('report.html', 'verdicts.json', 'config.yaml', 'logs'):
        assert (folder / name).exists(), name
    assert list((folder / 'bag').glob('*/*.mcap'))
    assert rig.console.evaluate('() => fetch("/report").then((r) => r.status)') == 200
    # the console's actions are in the bag's audit topic once the station closes it
    code = rig.station.stop()
    assert code == 0
    bag = next((folder / 'bag').iterdir())
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    topics = {t['topic_metadata']['name']: t['message_count']
              for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    assert topics.get('/ui/audit', 0) >= 4, topics


def test_finger_display_shows_notes_ahead_and_the_judged_result(rig_factory: Any) -> None:
    rig = rig_factory(['finger', '--protocol', 'finger-game', '--short'])
    results: list[NoteResult] = rig.ros.collector(NoteResult, contract.NOTE_RESULT,
                                                  contract.status_qos(100))
    assert rig.click('#btn-start')['ok']
    rig.wait_state('RUNNING', 'ASSISTING')
    start = None
    rig.ros.spin_until(lambda: len(results) >= 8, timeouts.SESSION, 'eight judged notes')
    rig.spin(1.0)
    seen = rig.patient.evaluate('() => rehab.notesSeen')
    feedback = rig.patient.evaluate('() => rehab.feedback')
    start = min(v['firstT'] for v in seen.values())
    for r in results:
        s = seen.get(str(r.id))
        assert s is not None, f'note {r.id} never shown'
        assert s['firstT'] < s['time'], f'note {r.id} shown only at {s["firstT"]}'
        if s['time'] - start >= 3.0:
            assert s['firstT'] <= s['time'] - 2.0, f'note {r.id} less than 2 s ahead'
        assert feedback.get(str(r.id)) == ('hit' if r.hit else 'miss'), r.id
    print(f'{len(results)} notes, {sum(r.hit for r in results)} hits; shown ahead by '
          f'{min(seen[str(r.id)]["time"] - seen[str(r.id)]["firstT"] for r in results):.2f} s '
          'at least')


def test_teach_in_four_points_on_the_lower_limb(rig_factory: Any) -> None:
    rig = rig_factory(['lowerlimb', '--exercise', 'taught', '--speed', '0.4',
                       '--param', 'trajectory.cycles=1.0', '--param', 'trajectory.end_pause=0.0',
                       '--patient', 'healthy'])
    push = rig.ros.node.create_publisher(Disturbance, contract.DISTURBANCE, 10)
    names = ['hip', 'knee', 'ankle']
    points = []
    for k, effort in enumerate(([0.0, 0.0, 0.0], [0.0, -3.0, 0.0], [12.0, -3.0, 0.0],
                                [12.0, -1.0, 1.5])):
        # the therapist's hand: a steady push, held until the leg is still
        n = len(rig.states)
        for _ in range(3):
            push.publish(Disturbance(name=names, effort=effort))
            rig.spin(0.3)

        def still(n: int = n) -> bool:
            recent = rig.states[n:]
            return len(recent) > 200 and max(abs(v) for v in recent[-1].velocity) < 0.02
        rig.ros.spin_until(still, timeouts.SESSION, f'the leg at rest under push {k}')
        rig.console.fill('#teach-label', f'p{k}')
        res = rig.click('#btn-teach')
        assert res['ok'], res
        points.append(res['body']['position'])
    deltas = [np.max(np.abs(np.subtract(b, a))) for a, b in zip(points, points[1:],
                                                                   strict=False)]
    assert all(d > 0.05 for d in deltas), (points, deltas)
    push.publish(Disturbance(name=names, effort=[0.0, 0.0, 0.0]))
    rig.console.fill('#path-name', 'march')
    assert rig.click('#btn-save-path')['ok']
    assert rig.click('#btn-teach-clear')['ok']
    assert rig.console.evaluate('() => document.querySelectorAll("#teach-points li").length') == 0
    wait_js(rig.console, '() => Array.from(document.getElementById("path-select").options)'
            '.some((o) => o.value === "march")', 'the saved path in the list', 10.0, rig.spin)
    rig.console.select_option('#path-select', 'march')
    res = rig.click('#btn-load-path')
    assert res['ok'] and res['body']['count'] == 4, res
    saved = yaml.safe_load((rig.station.folder / 'paths' / 'march.yaml').read_text())
    assert np.allclose(saved['points'], points)
    rig.spin(2.0)
    assert rig.click('#btn-start')['ok']
    rig.wait_state('RUNNING', 'ASSISTING')
    rig.states.clear()
    rig.wait_state('DONE', timeout=timeouts.SESSION)
    q = np.array([s.position for s in rig.states])
    # the robot followed the taught path: it passed within 0.05 rad of every taught point
    for p in points:
        assert np.min(np.max(np.abs(q - np.array(p)), axis=1)) < 0.05, p


@pytest.mark.timeout(1500)   # 50 cycles of start, run, e-stop, rest, reset: 6-15 s each
def test_click_to_estop_latency_over_50_clicks(rig_factory: Any, tmp_path: Path) -> None:
    rig = rig_factory(['elbow', '--exercise', 'elbow_flexion_14s', '--patient', 'healthy'])
    lat = np.array([estop_cycle(rig) for _ in range(50)])
    report = {'clicks': int(lat.size), 'p50_ms': float(np.percentile(lat, 50) * 1e3),
              'p99_ms': float(np.percentile(lat, 99) * 1e3), 'max_ms': float(lat.max() * 1e3)}
    print('click-to-ESTOP over 50 clicks:', json.dumps(report))
    (tmp_path / 'estop_latency.json').write_text(json.dumps(report))
    assert report['max_ms'] < 5000.0
