"""Protocol, robot and exercise configuration: every file validates; bad files say where."""

from __future__ import annotations

import re
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import yaml

from rehab_bringup.core.graph import NODE_ROLES, node_parameters, robot_graph, trial_graph
from rehab_bringup.core.protocol import (
    Mode,
    config_dir,
    list_protocols,
    load_exercises,
    load_protocol,
    load_robots,
)
from rehab_bringup.errors import ConfigError
from rehab_bringup.validate import validate_node_params

SPEC_PROTOCOLS = {'elbow-impedance', 'elbow-follow', 'elbow-metrics', 'rehabroby-dob',
                  'rehabroby-tasks', 'finger-game', 'finger-aan', 'arm-reaching',
                  'lowerlimb-disturbance', 'lowerlimb-impact', 'lowerlimb-activities'}
LAUNCH_DIR = Path(__file__).resolve().parents[2] / 'src' / 'rehab_bringup' / 'launch'


def test_every_spec_protocol_has_a_file() -> None:
    assert set(list_protocols()) == SPEC_PROTOCOLS


@pytest.mark.parametrize('name', sorted(SPEC_PROTOCOLS))
@pytest.mark.parametrize('short', [False, True])
def test_protocol_validates(name: str, short: bool) -> None:
    p = load_protocol(name, short=short)
    validate_node_params(p)
    assert p.trials and p.expectations
    assert p.seed['document'] in ('000', '002', '003', '004')
    for t in p.trials:
        nodes = trial_graph(t, bag_dir='/tmp/x', robot_config=p.robot, shape='nodes')
        assert [n.role for n in nodes] == list(NODE_ROLES)
        assert all(n.parameters['robot'] == p.data['robot'] for n in nodes)
        station = node_parameters(trial_graph(t, bag_dir='/tmp/x', robot_config=p.robot))
        assert station == {n.name: n.parameters for n in nodes}


@pytest.mark.parametrize('name', sorted(SPEC_PROTOCOLS))
def test_short_variant_is_shorter_and_checks_the_same_assertions(name: str) -> None:
    full, short = load_protocol(name), load_protocol(name, short=True)
    assert short.total_sim_time() <= full.total_sim_time()
    assert [e.assertion.text for e in short.expectations] == \
        [e.assertion.text for e in full.expectations]


def test_short_set_fits_the_ci_budget() -> None:
    # Lock-step runs at a few hundred ticks per second of wall time here: keep the whole
    # short set's session time bounded (the measured wall times are in docs/protocols.md).
    total = sum(load_protocol(n, short=True).total_sim_time() for n in SPEC_PROTOCOLS)
    assert total < 700.0


def test_modes_equal_the_message_constants() -> None:
    from rehab_interfaces.msg import SessionState
    assert Mode.PASSIVE == SessionState.MODE_PASSIVE
    assert Mode.ACTIVE_ASSIST == SessionState.MODE_ACTIVE_ASSIST
    assert Mode.RESISTIVE == SessionState.MODE_RESISTIVE


def test_robots_yaml_covers_every_robot_and_copies_no_limits() -> None:
    from rehab_sim.core.robots import get_robot, robot_names
    robots = load_robots()
    assert set(robots) == set(robot_names())
    text = (config_dir() / 'robots.yaml').read_text()
    for key in ('effort_limit_', 'velocity_limit', 'lower', 'upper'):
        assert not re.search(rf'^\s*{key}\s*:', text, re.M)
    for name, rc in robots.items():
        spec = get_robot(name)
        ratio = 1.0 / (rc.control_rate * spec.physics_dt)
        assert abs(ratio - round(ratio)) < 1e-9, name


def test_design_procedures_fill_the_gains() -> None:
    p = load_protocol('rehabroby-dob')
    g = p.data['controller']['gains']
    # Seed 002 Table 4.1, theta4: k_p = 12.6301 A/rad, k_d = 5.0435 A*s/rad.
    assert g['k_p'][3] == pytest.approx(12.6301, rel=1e-3)
    assert g['k_d'][3] == pytest.approx(5.0435, rel=1e-3)
    q = load_protocol('lowerlimb-disturbance')
    by_name = {t.condition: t.config['controller']['gains'] for t in q.trials}
    # Seed 004 Table 6 (ankle): A 0.81 / 37.01, B 3.98 / 25.13, C 43.42 / 6.91.
    for cond, k1, k2 in (('A-10', 0.81, 37.01), ('B-10', 3.98, 25.13), ('C-10', 43.42, 6.91)):
        assert by_name[cond]['k1'][2] == pytest.approx(k1, rel=2e-3, abs=0.01)
        assert by_name[cond]['k2'][2] == pytest.approx(k2, rel=2e-3, abs=0.01)


def test_exercises_validate() -> None:
    _, ex = load_exercises()
    assert 'elbow_flexion_20s' in ex


def test_subjects_and_patient_overrides() -> None:
    p = load_protocol('elbow-metrics', subjects=2)
    assert len(p.trials) == 2 * 5
    # Ten noise seeds (subject x repetition), two people drawn around the profile.
    assert len({t.patient_seed for t in p.trials}) == 10
    assert sorted({t.population_subject for t in p.trials}) == [0, 1]
    assert {t.population_seed for t in p.trials} == {100}
    traits = [t.subject_traits() for t in p.trials]
    assert traits[0] == traits[4] != traits[5]           # same subject over repetitions
    assert 0.5 < traits[0]['strength'] < 1.5
    sim = node_parameters(trial_graph(p.trials[5]))['sim']
    assert (sim['patient_subject'], sim['population_seed']) == (1, 100)
    # A population of one is the profile itself: no draw, no traits.
    one = load_protocol('elbow-metrics', subjects=1)
    assert {t.population_subject for t in one.trials} == {-1}
    assert one.trials[0].subject_traits() == {}
    assert 'patient_subject' not in node_parameters(trial_graph(one.trials[0]))['sim']
    # The session report lists each drawn person once, with the traits the sim used.
    from rehab_bringup.session import _subjects_table
    table = _subjects_table([{'subject': t.subject, 'subject_traits': t.subject_traits()}
                             for t in p.trials])
    assert table.count('<tr><td>healthy-s0') == 2
    assert f'<td>{traits[5]["strength"]:.3g}</td>' in table
    assert _subjects_table([{'subject': t.subject, 'subject_traits': {}}
                            for t in one.trials]) == ''
    # patient.overrides reach the simulator (as a YAML mapping, here in JSON form).
    r = load_protocol('elbow-follow')
    trial = r.trials[0]
    cfg = dict(trial.config)
    cfg['patient'] = {**cfg['patient'], 'overrides': {'strength': 0.5}}
    sim = node_parameters(trial_graph(replace(trial, config=cfg)))['sim']
    assert yaml.safe_load(sim['patient_overrides']) == {'strength': 0.5}
    q = load_protocol('elbow-follow', patient='moderate')
    assert [t.config['patient']['profile'] for t in q.trials] == ['moderate', 'relaxed']


# --- bad configurations ---------------------------------------------------------------------

GOOD = load_protocol('elbow-follow').path


def _write(tmp_path: Path, edit: dict, name: str = 'bad-proto') -> Path:
    data = yaml.safe_load(Path(GOOD).read_text())
    data['id'] = name
    for key, value in edit.items():
        cur = data
        parts = key.split('.')
        for part in parts[:-1]:
            cur = cur.setdefault(part, {})
        if value is None:
            cur.pop(parts[-1], None)
        else:
            cur[parts[-1]] = value
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize('edit, key, words', [
    ({'robot': 'toaster'}, 'robot', 'unknown robot'),
    ({'mode': 'sleepy'}, 'mode', 'unknown mode'),
    ({'controller.name': 'magic'}, 'controller.name', 'unknown controller'),
    ({'controller.gains.imp_stifness': [1.0]}, 'controller.gains', 'imp_stifness'),
    ({'controller.gains.feedback_gain': [-5.0]}, 'controller.gains', 'outside'),
    ({'patient.profile': 'zombie'}, 'patient.profile', 'unknown patient profile'),
    ({'patient.subjects': 0}, 'patient.subjects', 'outside'),
    ({'patient.overrides': {'strength': -1.0}}, 'patient.overrides.strength', 'strength'),
    ({'trials.duration': 'long'}, 'trials.duration', 'must be a number'),
    ({'trajectory': {'kind': 'spiral'}}, 'trajectory.kind', 'unknown trajectory kind'),
    ({'expect': ['effort_rms.elbow[follows=1] <']}, 'expect[0]', 'column'),
    ({'expect': ['x[speed=1] < 1']}, 'expect[0]', 'selector key'),
    ({'colour': 'blue'}, 'colour', 'unknown key'),
    ({'seed': None}, 'seed', 'missing'),
])
def test_bad_config_points_at_file_and_key(tmp_path: Path, edit: dict, key: str,
                                           words: str) -> None:
    path = _write(tmp_path, edit)
    with pytest.raises(ConfigError) as err:
        load_protocol(path)
    msg = str(err.value)
    assert msg.startswith(str(path)), msg
    assert err.value.key.startswith(key), msg
    assert words in msg, msg
    assert re.match(rf'{re.escape(str(path))}:\d+: ', msg), msg


def test_bad_node_parameter_points_at_file_and_key(tmp_path: Path) -> None:
    path = _write(tmp_path, {'trajectory': {'kind': 'sinusoid',
                                            'params': {'amplitud': [2.0]}}})
    with pytest.raises(ConfigError) as err:
        validate_node_params(load_protocol(path))
    assert err.value.key == 'trajectory.params.amplitud'
    assert str(err.value).startswith(f'{path}:')


def test_id_must_match_the_file_name(tmp_path: Path) -> None:
    path = _write(tmp_path, {}, name='other')
    text = path.read_text().replace('id: other', 'id: something-else')
    path.write_text(text)
    with pytest.raises(ConfigError, match='must equal the file name'):
        load_protocol(path)


def test_invalid_yaml_gives_the_line(tmp_path: Path) -> None:
    path = tmp_path / 'broken.yaml'
    path.write_text('id: broken\nrobot: [elbow\n')
    with pytest.raises(ConfigError) as err:
        load_protocol(path)
    assert err.value.line is not None and 'not valid YAML' in str(err.value)


# --- launch files ---------------------------------------------------------------------------

class _Launch:
    """Stand-ins for ``launch`` and ``launch_ros`` (not installable from the wheels): each
    action records its arguments, and a LaunchConfiguration reads the test's context."""

    class Action:
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration(Action):
        def perform(self, context: dict[str, str]) -> str:
            return context[self.args[0]]

    @classmethod
    def install(cls, monkeypatch: pytest.MonkeyPatch) -> None:
        import types
        mods = {name: types.ModuleType(name) for name in (
            'launch', 'launch.actions', 'launch.substitutions', 'launch_ros',
            'launch_ros.actions')}
        mods['launch'].LaunchDescription = lambda actions: list(actions)
        mods['launch.actions'].DeclareLaunchArgument = cls.Action
        mods['launch.actions'].OpaqueFunction = cls.Action
        mods['launch.substitutions'].LaunchConfiguration = cls.LaunchConfiguration
        mods['launch_ros.actions'].Node = cls.Action
        for name, mod in mods.items():
            monkeypatch.setitem(sys.modules, name, mod)


def _run_launch_file(path: Path, monkeypatch: pytest.MonkeyPatch,
                     context: dict[str, str] | None = None) -> tuple[list[str], list[Any]]:
    """The launch file's declared arguments and its node actions, as ros2 launch gets them."""
    import runpy
    _Launch.install(monkeypatch)
    actions = runpy.run_path(str(path))['generate_launch_description']()
    declared = [a.args[0] for a in actions if a.kwargs.get('default_value') is not None
                or 'description' in a.kwargs]
    nodes = [a for a in actions if 'executable' in a.kwargs]
    for a in actions:
        if 'function' in a.kwargs:     # OpaqueFunction: runs with the launch context
            nodes += a.kwargs['function'](context or {})
    return declared, nodes


def _node_rows(nodes: list[Any]) -> list[tuple[str, str, str]]:
    return [(n.kwargs['package'], n.kwargs['executable'], n.kwargs['name']) for n in nodes]


@pytest.mark.parametrize('robot', sorted(load_robots()))
def test_robot_launch_file_matches_the_graph_description(
        robot: str, monkeypatch: pytest.MonkeyPatch) -> None:
    path = LAUNCH_DIR / f'{robot}.launch.py'
    graph = robot_graph(robot, load_robots())
    declared, nodes = _run_launch_file(path, monkeypatch)
    assert declared == ['namespace']
    assert _node_rows(nodes) == [(n.package, n.executable, n.name) for n in graph]
    assert [n.kwargs['parameters'] for n in nodes] == [[dict(n.parameters)] for n in graph]
    assert all(n.kwargs['namespace'].args == ('namespace',) for n in nodes)


def test_session_launch_file_matches_the_trial_graph(monkeypatch: pytest.MonkeyPatch) -> None:
    p = load_protocol('rehabroby-dob')
    context = {'protocol': 'rehabroby-dob', 'trial': '1', 'short': 'false',
               'bag_dir': 'bags', 'namespace': ''}
    declared, nodes = _run_launch_file(LAUNCH_DIR / 'session.launch.py', monkeypatch, context)
    assert set(declared) == set(context)
    graph = trial_graph(p.trials[1], bag_dir=f'bags/{p.trials[1].label}',
                        session_id='launch-rehabroby-dob', protocol_id=p.id,
                        robot_config=p.robot, shape='nodes')
    assert _node_rows(nodes) == [(n.package, n.executable, n.name) for n in graph]
    params = {n.kwargs['name']: n.kwargs['parameters'][0] for n in nodes}
    assert params['controller']['gains.use_estimator'] is True
    assert params == {n.name: dict(n.parameters) for n in graph}


def test_launch_parameters_come_from_the_description() -> None:
    from rehab_bringup.launch_description import robot_parameters, session_parameters
    params = robot_parameters('lowerlimb')
    assert params['controller']['controller'] == 'exp_impedance'
    assert set(params) == {n[2] for n in NODE_ROLES.values()}
    s = session_parameters('rehabroby-dob', trial=1)
    assert s['controller']['gains.use_estimator'] is True
    assert 'sinusoid' in s['sim']['disturbance']


def test_running_md_maps_every_executable() -> None:
    text = (Path(__file__).resolve().parents[2] / 'docs' / 'running.md').read_text()
    for package, executable, _ in NODE_ROLES.values():
        assert f'ros2 run {package} {executable}' in text
    assert 'ros2 run rehab_metrics replay_node' in text


def test_fast_path_graph_hosts_sim_and_controller_in_one_process(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--fast-path: one fastpath_node process in place of sim_node and controller_node,
    each node's parameters unchanged and addressed to it by name in the params file."""
    import rehab_bringup.process as process
    from rehab_bringup.core.graph import FASTPATH
    from rehab_bringup.process import ProcessGroup

    p = load_protocol('rehabroby-dob')
    plain = trial_graph(p.trials[0], bag_dir='bag', robot_config=p.robot, shape='nodes')
    fast = trial_graph(p.trials[0], bag_dir='bag', robot_config=p.robot, shape='fastpath')
    roles = [n.role for n in fast]
    assert roles == ['recorder', 'fastpath', 'supervisor', 'trajectory', 'metrics']
    host = fast[1]
    assert (host.package, host.executable, host.name) == FASTPATH
    by_role = {n.role: n for n in plain}
    assert dict(host.nodes['sim']) == dict(by_role['sim'].parameters)
    assert dict(host.nodes['controller']) == dict(by_role['controller'].parameters)
    # use_sim_time differs between the two nodes (the sim is the clock's source).
    assert host.nodes['sim']['use_sim_time'] is False
    assert host.nodes['controller']['use_sim_time'] is True

    group = ProcessGroup(domain_id=0, log_dir=tmp_path, session='t')
    started: list[list[str]] = []

    class FakePopen:
        def __init__(self, cmd: list[str], **_: object) -> None:
            started.append(cmd)
            self.pid = 0
            self.returncode = 0

        def poll(self) -> int:
            return 0

    monkeypatch.setattr(process.subprocess, 'Popen', FakePopen)
    group.start(host)
    cmd = started[0]
    assert cmd[0].endswith('fastpath_node') and '__node:=fastpath' not in ' '.join(cmd)
    doc = yaml.safe_load((tmp_path / 'fastpath.params.yaml').read_text())
    assert set(doc) == {'/**/sim', '/**/controller'}
    for node in ('sim', 'controller'):
        assert doc[f'/**/{node}']['ros__parameters'] == dict(host.nodes[node])


def test_station_graph_hosts_the_loop_in_one_process_and_is_the_real_time_default() -> None:
    """--realtime: one station_node process (sim, trajectory, controller, supervisor), each
    node's parameters as in the one-process-per-node graph; metrics and recorder beside."""
    from rehab_bringup.core.graph import STATION, default_shape

    p = load_protocol('finger-game', short=True)
    assert default_shape(lockstep=False) == default_shape(lockstep=True) == 'station'
    for lockstep in (True, False):
        plain = trial_graph(p.trials[0], lockstep=lockstep, bag_dir='bag',
                            robot_config=p.robot, shape='nodes')
        station = trial_graph(p.trials[0], lockstep=lockstep, bag_dir='bag',
                              robot_config=p.robot, shape='station')
        assert [n.role for n in station] == ['recorder', 'station', 'metrics']
        host = station[1]
        assert (host.package, host.executable, host.name) == STATION
        by_role = {n.role: n for n in plain}
        assert set(host.nodes) == {'sim', 'trajectory', 'controller', 'supervisor'}
        for node, params in host.nodes.items():
            assert dict(params) == dict(by_role[node].parameters), node
    realtime = trial_graph(p.trials[0], lockstep=False, bag_dir='bag', robot_config=p.robot)
    assert [n.role for n in realtime] == ['recorder', 'station', 'metrics']
    with pytest.raises(ValueError, match='graph shape'):
        trial_graph(p.trials[0], shape='cluster')


def test_the_canopen_driver_replaces_the_sim_with_emulated_drives_and_the_driver() -> None:
    """--driver canopen-emulated: the sim role is played by emulated_drives (the plant and
    the person) and canopen_driver_node on one local bus channel, every node its own process;
    each gets the sim parameters it takes."""
    p = load_protocol('elbow-follow', short=True)
    plain = node_parameters(trial_graph(p.trials[0], robot_config=p.robot, shape='nodes'))
    specs = trial_graph(p.trials[0], robot_config=p.robot, driver='canopen-emulated',
                        can_channel='bus-7')
    by_exe = {s.executable: s for s in specs}
    assert 'sim_node' not in by_exe and 'station_node' not in by_exe
    emu, drv = by_exe['emulated_drives'], by_exe['canopen_driver_node']
    assert emu.parameters['can_channel'] == drv.parameters['can_channel'] == 'bus-7'
    assert emu.parameters['patient'] == plain['sim']['patient']
    assert drv.parameters['mode'] == plain['sim']['mode'] and 'patient' not in drv.parameters
    with pytest.raises(ValueError, match='shape nodes'):
        trial_graph(p.trials[0], driver='canopen-emulated', shape='station')
    with pytest.raises(ValueError, match='driver'):
        trial_graph(p.trials[0], driver='ethercat')


def test_the_patients_range_reaches_the_supervisor_and_the_in_process_monitor(
        tmp_path: Path) -> None:
    """A protocol's trajectory.params rom_lower / rom_upper bound the supervisor's position
    limit too (plus the robot's margin), in the node graph and in the in-process loop; the
    protocol's supervisor section can still say otherwise."""
    from rehab_bringup.inprocess import _build_monitor
    from rehab_sim.core.robots import get_robot

    src = yaml.safe_load((config_dir() / 'protocols' / 'elbow-follow.yaml').read_text())
    src['trajectory'] = {'kind': 'sinusoid',
                         'params': {'amplitude': [1.2], 'completion_time': 8.0,
                                    'rom_lower': [0.0], 'rom_upper': [1.3]}}
    path = tmp_path / 'elbow-follow.yaml'
    path.write_text(yaml.safe_dump(src))
    p = load_protocol(path, short=True)
    params = node_parameters(trial_graph(p.trials[0], robot_config=p.robot))
    sup = params['supervisor']
    assert list(sup['rom_lower']) == [0.0] and list(sup['rom_upper']) == [1.3]
    validate_node_params(p)
    monitor = _build_monitor(sup, get_robot('elbow'))
    limits = monitor.limits
    assert monitor.robot_limits.upper.tolist() == pytest.approx(
        [get_robot('elbow').upper[0] + p.robot.limits_margin])
    assert limits.lower.tolist() == pytest.approx([0.0 - p.robot.limits_margin])
    assert limits.upper.tolist() == pytest.approx([1.3 + p.robot.limits_margin])
    src['supervisor'] = {'epsilon': 1.0, 'rom_upper': [1.5]}
    path.write_text(yaml.safe_dump(src))
    p = load_protocol(path, short=True)
    sup = node_parameters(trial_graph(p.trials[0], robot_config=p.robot))['supervisor']
    assert list(sup['rom_upper']) == [1.5]
