"""rehab-analyze on bags written with the project's BagWriter: same numbers as the analyzer,
clear errors for missing, corrupt and truncated bags."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from rehab_metrics.cli import analyze
from rehab_metrics.core.bag import BagWriter
from rehab_metrics.core.session import SessionAnalyzer
from tests.metrics.test_session import elbow_events, sup

TYPES = {
    'robot_state': 'rehab_interfaces/msg/RobotState',
    'target': 'rehab_interfaces/msg/Target',
    'controller/status': 'rehab_interfaces/msg/ControllerStatus',
    'supervisor/state': 'rehab_interfaces/msg/SessionState',
}


def _events() -> list:
    ev = elbow_events(t0=0.25, cycles=3) + elbow_events(trial=1, t0=7.0, cycles=3, offset=0.2)
    ev += [('supervisor/state', 0.5, sup(0.5, 3)), ('supervisor/state', 1.0, sup(1.0, 4)),
           ('supervisor/state', 2.0, sup(2.0, 3))]
    return sorted(ev, key=lambda e: e[1])


def write_bag(path: Path, events: list, extra_topic: bool = True) -> Path:
    with BagWriter(path, chunk_size=4096, fsync=False) as w:
        for topic, msgtype in TYPES.items():
            w.add_topic('/' + topic, msgtype)
        if extra_topic:
            w.add_topic('/chatter', 'std_msgs/msg/String')
            from std_msgs.msg import String
            w.write('/chatter', 1, serialize_message(String(data='hi')))
        for topic, t, msg in events:
            # log time slightly after the stamp, as a recorder receives it
            w.write('/' + topic, int(t * 1e9) + 200_000, serialize_message(msg))
    return path


def test_offline_analysis_equals_the_analyzer(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    events = _events()
    bag = write_bag(tmp_path / 'session' / 'bag' / 'run0', events)
    assert analyze.main([str(tmp_path / 'session'), '--quiet']) == 0
    err = capsys.readouterr().err
    assert 'skipping topic /chatter' in err
    data = json.loads((tmp_path / 'session' / 'metrics.json').read_text())
    direct = SessionAnalyzer()
    direct.feed_all(events)
    expected = direct.summary()
    assert data['trials'] == expected['trials']
    assert data['session'] == expected['session']
    assert data['source']['complete'] and data['source']['bag'] == str(bag)
    assert len(data['trials']) == 2
    # the second trial lags by 0.2 rad
    assert data['trials'][1]['metrics']['position_error_rms.elbow'] == pytest.approx(0.2)
    # the effort, power and per-segment figures come out of the bag too (same numbers)
    for tr in data['trials']:
        m = tr['metrics']
        assert m['effort_max.elbow'] == pytest.approx(0.7, abs=1e-3)
        assert m['motor_power.elbow'] > 0.0 and m['assistance_rms.elbow'] > 0.0
        assert {'segment0.error_rms.elbow', 'segment2.torque_peak.elbow',
                'final_error.elbow'} <= set(m)
    assert data['trials'][1]['metrics']['final_error.elbow'] == pytest.approx(0.2)
    rows = (tmp_path / 'session' / 'trials.csv').read_text().splitlines()
    assert len(rows) == 3 and 'position_error_rms_deg.elbow [deg]' in rows[0]
    cyc = (tmp_path / 'session' / 'cycles.csv').read_text().splitlines()
    assert len(cyc) == 3 and cyc[1].startswith('0,elbow,3,')
    assert (tmp_path / 'session' / 'assistance.csv').read_text().splitlines()[1:] == [
        '1.0,2.0']
    dist = {r.split(',')[0]: r.split(',') for r in
            (tmp_path / 'session' / 'distributions.csv').read_text().splitlines()[1:]}
    # two trials lagging 0.1 and 0.2 rad: median 0.15, quartiles 0.125 / 0.175
    row = dist['position_error_rms.elbow']
    assert row[1] == '2'
    assert [float(x) for x in row[4:7]] == pytest.approx([0.15, 0.125, 0.175])


def test_missing_and_corrupt_bags_fail_clearly(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / 'nope'
    assert analyze.main([str(missing), '--quiet']) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and 'error' in err
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'this is not an mcap file at all' * 10)
    assert analyze.main([str(junk), '--quiet', '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert str(junk) in err and 'not an MCAP file' in err
    assert not (tmp_path / 'out' / 'metrics.json').exists()


def test_truncated_bag_is_analysed_as_far_as_it_goes(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / 'bag', _events(), extra_topic=False)
    mcap = sorted(bag.glob('*.mcap'))[0]
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    out = tmp_path / 'out'
    assert analyze.main([str(bag), '--quiet', '--out', str(out)]) == 1
    err = capsys.readouterr().err
    assert str(bag) in err and 'truncated' in err
    result = json.loads((out / 'metrics.json').read_text())
    assert result['source']['truncated'] and not result['source']['complete']
    assert result['source']['messages_read'] > 0
    assert result['trials'] and result['trials'][0]['metrics']['samples'] > 0


def test_progress_bar_is_plain_text() -> None:
    import io

    out = io.StringIO()
    bar = analyze.ProgressBar(4, 'analysing x', out)
    for _ in range(4):
        bar.update()
    bar.close()
    text = out.getvalue()
    assert text.endswith('\n')
    assert '[' + '#' * 30 + '] 100.0% (4/4)' in text
    quiet = io.StringIO()
    analyze.ProgressBar(4, 'x', quiet, enabled=False).update()
    assert quiet.getvalue() == ''
