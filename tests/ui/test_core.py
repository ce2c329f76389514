"""rehab_ui.core alone: decimation, access rules, command validation, rate limits, frames,
teach-in list and assistance levels (no ROS, no browser)."""

from __future__ import annotations

import math

import pytest
from rehab_ui.core import auth, commands, frames, levels
from rehab_ui.core.decimate import Decimator, clamp_rate, round_value
from rehab_ui.core.ratelimit import RateLimiter, TokenBucket
from rehab_ui.core.teach import TaughtPath, path_points
from rehab_ui.errors import CommandError

from rehab_control.core.design import exp_torque
from rehab_control.core.supervisor import State


def test_decimator_emits_the_rate_on_a_1khz_stream_and_never_bursts_after_a_stall() -> None:
    d = Decimator(30.0)
    emitted = [k for k in range(2000) if d.due(k * 0.001)]   # 2 s of 1 kHz samples
    assert len(emitted) == 60
    gaps = {b - a for a, b in zip(emitted, emitted[1:], strict=False)}
    assert gaps <= {33, 34}
    # a 1 s stall: one update at once, then the period again (no catch-up burst)
    t = 3.0
    assert d.due(t) and not d.due(t + 0.01) and d.due(t + 1 / 30 + 1e-9)
    assert clamp_rate(500.0) == 60.0 and clamp_rate(0.0) == 1.0 and clamp_rate(math.nan) == 30.0
    assert round_value(0.123456789) == 0.123457 and round_value(math.inf) is None


def test_secret_checks_and_encoding() -> None:
    s = auth.encode_secret(bytes(range(18)))
    assert len(s) == 24 and auth.validate_secret(f'  {s}\n') == s
    assert auth.check_secret(s, None) is auth.SecretCheck.MISSING
    assert auth.check_secret(s, '') is auth.SecretCheck.MISSING
    assert auth.check_secret(s, s[:-1] + 'x') is auth.SecretCheck.WRONG
    assert auth.check_secret(s, s) is auth.SecretCheck.OK
    assert int(auth.SecretCheck.MISSING) == 401 and int(auth.SecretCheck.WRONG) == 403
    with pytest.raises(ValueError, match='at least 16'):
        auth.validate_secret('short')
    with pytest.raises(ValueError, match='not allowed'):
        auth.validate_secret('a' * 20 + ' "; rm')
    assert auth.parse_bearer('Bearer abc') == 'abc' and auth.parse_bearer('Basic abc') is None
    assert auth.parse_bearer(None) is None and auth.parse_bearer('Bearer ') is None


def test_host_and_origin_rules() -> None:
    p = auth.AccessPolicy.for_bind('127.0.0.1', 8080)
    assert p.host_ok('127.0.0.1:8080') and p.host_ok('localhost:8080') and p.host_ok('[::1]:8080')
    assert not p.host_ok('127.0.0.1:8081')            # another port
    assert not p.host_ok('evil.example:8080')          # DNS rebinding
    assert not p.host_ok(None) and not p.host_ok('a:b:c')
    assert p.origin_ok(None, '127.0.0.1:8080')          # a program, not a page
    assert p.origin_ok('http://127.0.0.1:8080', '127.0.0.1:8080')
    assert not p.origin_ok('http://localhost:8080', '127.0.0.1:8080')   # not the same origin
    assert not p.origin_ok('http://evil.example', '127.0.0.1:8080')
    assert not p.origin_ok('null', '127.0.0.1:8080')
    lab = auth.AccessPolicy.for_bind('0.0.0.0', 80, ['station3.lab'])
    assert lab.host_ok('station3.lab') and not lab.host_ok('0.0.0.0')
    assert lab.origin_ok('http://station3.lab', 'station3.lab')
    assert auth.split_host('[::1]:9') == ('::1', 9)
    with pytest.raises(ValueError):
        auth.split_host('host:99999')


def test_commands_validate_arguments_strictly() -> None:
    c = commands.validate('start', {'mode': 2, 'subject_id': 'p-07'})
    assert c.args == {'mode': 2, 'subject_id': 'p-07'} and c.spec.access is commands.Access.CONTROL
    assert commands.validate('estop', None).spec.access is commands.Access.STOP
    assert commands.validate('teach_point', {}).args == {'label': ''}
    cases = [('nope', {}, 404, 'unknown command'),
             ('estop', [], 400, 'JSON object'),
             ('set_mode', {}, 400, 'required'),
             ('set_mode', {'mode': 3}, 400, 'above 2'),
             ('set_mode', {'mode': True}, 400, 'integer'),
             ('set_mode', {'mode': 1.0}, 400, 'integer'),
             ('start', {'subject_id': 'Jane Doe'}, 400, 'does not match'),
             # the shape of a pseudonym, but the code reads as a birth year
             ('start', {'subject_id': 'p1950'}, 400, 'reads as a year'),
             ('save_path', {'name': '../etc/passwd'}, 400, 'does not match'),
             ('set_level', {'level': 0}, 400, 'below 1'),
             ('pause', {'now': 1}, 400, 'unknown argument')]
    for name, body, status, text in cases:
        with pytest.raises(CommandError, match=text) as info:
            commands.validate(name, body)
        assert info.value.status == status, name
    # every stop needs no secret, everything that moves or changes a setting does
    stops = {n for n, s in commands.COMMANDS.items() if s.access is commands.Access.STOP}
    assert stops == {'estop', 'pause', 'stop', 'preview_stop'}


def test_availability_follows_the_supervisor_table() -> None:
    def av(state: State | None, **kw: object) -> dict[str, bool]:
        view = commands.StationView(state, **kw)  # type: ignore[arg-type]
        return {k: ok for k, (ok, _) in commands.availability(view).items()}

    ready = av(State.READY, robot_data=True, at_rest=True)
    assert ready['start'] and ready['teach_point'] and ready['preview'] and not ready['resume']
    assert not ready['reset'] and not ready['save_path'] and not ready['set_level']
    running = av(State.RUNNING, robot_data=True)
    assert running['pause'] and running['stop'] and not running['start']
    assert not running['teach_point'] and not running['set_patient'] and running['set_mode']
    assert av(State.PAUSED)['resume']
    # reset after an e-stop only with the robot at rest and data flowing
    assert not av(State.ESTOP, robot_data=True, at_rest=False)['reset']
    assert av(State.ESTOP, robot_data=True, at_rest=True)['reset']
    assert av(State.DONE)['reset']
    # stops are always possible, even before any supervisor state
    none = av(None)
    assert none['estop'] and none['pause'] and none['stop'] and not none['start']
    assert not av(State.READY, preview_running=True)['start']
    assert av(State.READY, taught=2)['save_path'] and av(State.RUNNING, levels=3)['set_level']
    with pytest.raises(CommandError) as info:
        commands.check_available(commands.Command('resume'), commands.StationView(State.READY))
    assert info.value.status == 409 and 'PAUSED' in info.value.message


def test_token_buckets() -> None:
    b = TokenBucket(2.0, 3.0, 0.0)
    assert [b.allow(0.0) for _ in range(4)] == [True, True, True, False]
    assert b.retry_after() == pytest.approx(0.5)
    assert b.allow(0.5) and not b.allow(0.5)
    r = RateLimiter(1.0, 1.0, max_keys=2)
    assert r.allow('a', 0.0) and not r.allow('a', 0.1) and r.allow('b', 0.1)
    assert r.allow('c', 0.1) and r.allow('a', 0.2)    # 'a' was evicted, starts full again
    with pytest.raises(ValueError):
        TokenBucket(0.0, 1.0, 0.0)


def test_frames_views_and_panels() -> None:
    j = [frames.JointInfo('hip', 'revolute', 0.0, 0.785, 50.0, 3.0)]
    view = frames.robot_view('lowerlimb', j, (), 500.0, {'thigh': 0.4})
    assert view['view'] == 'leg' and view['lengths']['thigh'] == 0.4
    assert view['lengths']['foot'] == 0.085 and view['joints'][0]['effort_unit'] == 'N*m'
    assert frames.view_of('planar_arm') == 'reach' and frames.view_of('parallel4') == 'reach'
    r = frames.RobotSample(1.25, 1250, 'lowerlimb', [0.1234567891], [0.0], [1.0], [math.nan])
    f = frames.frame(3, 10.5, r, None, {'state': 2}, at_rest=True)
    assert f['robot']['q'] == [0.123457] and f['robot']['interaction'] == [None]
    assert f['robot']['at_rest'] is True and f['supervisor'] == {'state': 2}
    m = frames.metrics_block(['zeta', 'success_rate', 'rom_max.elbow'], [1.0, 0.5, 2.0],
                             ['1', '1', 'rad'], 0, 0)
    assert [v['name'] for v in m['values']] == ['success_rate', 'rom_max.elbow', 'zeta']
    assert frames.alarms([('a', 0, 'ok'), ('b', 2, 'bad')]) == [
        {'name': 'b', 'level': 'ERROR', 'message': 'bad'}]
    rec = frames.recorder_status('recording', 0, {'file': 'x.mcap', '/a/received': '5',
                                                  '/a/written': '4', '/a/dropped': '1'}, 99)
    assert (rec['written'], rec['lost'], rec['bytes'], rec['recording']) == (4, 1, 99, True)


def test_taught_path_delete_and_document() -> None:
    tp = TaughtPath(('hip', 'knee', 'ankle'))
    for k in range(3):
        tp.add([0.1 * k, 0.5, 0.0], f'p{k}')
    assert tp.delete(1) == (0.1, 0.5, 0.0) and tp.labels == ['p0', 'p2']
    doc = tp.document('lowerlimb')
    assert doc['points'] == [[0.0, 0.5, 0.0], [0.2, 0.5, 0.0]]
    assert path_points(doc, ['hip', 'knee', 'ankle']) == doc['points']
    with pytest.raises(ValueError, match='robot joints'):
        path_points(doc, ['elbow'])
    with pytest.raises(ValueError, match='finite'):
        tp.add([math.nan, 0.0, 0.0])
    with pytest.raises(IndexError):
        tp.delete(5)


def test_assistance_levels_reproduce_seed_004_table_6() -> None:
    # Ankle (tau_max 10 N*m): A (30, 0.07) K1 0.81 K2 37.01; C (300, 0.03) K1 43.42 K2 6.91.
    low = levels.level_parameters('exp_impedance', 1, [10.0])
    high = levels.level_parameters('exp_impedance', 3, [10.0])
    assert low['gains.k1'][0] == pytest.approx(0.81, abs=0.01)
    assert low['gains.k2'][0] == pytest.approx(37.01, abs=0.01)
    assert high['gains.k1'][0] == pytest.approx(43.42, rel=2e-3)   # the seed rounds
    assert high['gains.k2'][0] == pytest.approx(6.91, rel=2e-3)
    # the designed curve passes through (e_max, tau_max)
    assert exp_torque(high['gains.k1'][0], high['gains.k2'][0], 0.03) == pytest.approx(10.0)
    assert levels.levels_for('free_regressor') == ()
    with pytest.raises(ValueError, match='offers assistance levels'):
        levels.level_parameters('pid', 1, [1.0])
