"""Hardware descriptions: the shipped files validate; every bad entry is named with a reason."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from rehab_sim.canopen.core.hardware import HardwareError, parse_hardware
from rehab_sim.canopen.files import config_dir, eds_dir, load_hardware
from rehab_sim.core.robots import get_robot


def _elbow() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((config_dir() / 'elbow.yaml').read_text())
    return data


def _parse(data: Any, robot: str = 'elbow') -> Any:
    return parse_hardware(data, get_robot(robot), source='test.yaml', base_dir=config_dir(),
                          eds_dirs=(eds_dir(),))


def _problems(data: Any, robot: str = 'elbow') -> list[str]:
    with pytest.raises(HardwareError) as err:
        _parse(data, robot)
    return err.value.problems


@pytest.mark.parametrize('robot', ['elbow', 'rehabroby'])
def test_shipped_descriptions_validate(robot: str) -> None:
    hw = load_hardware(robot, get_robot(robot))
    assert [j.name for j in hw.joints] == list(get_robot(robot).joint_names)
    assert [s.name for s in hw.sensors] == list(get_robot(robot).sensor_names)
    assert 0.0 < hw.bus_load <= 0.9


def test_rehabroby_reproduces_the_seed_torque_constants() -> None:
    robot = get_robot('rehabroby')
    hw = load_hardware('rehabroby', robot)
    for j, spec in zip(hw.joints, robot.joints, strict=True):
        joint_kt = j.scaling.torque_constant * j.scaling.effort_per_motor_torque
        assert joint_kt == pytest.approx(spec.torque_constant, rel=1e-3)
        # 1000 per mille = the continuous joint rating = the robot's effort limit
        assert j.scaling.rated_effort == pytest.approx(spec.effort_limit, rel=1e-9)


def test_scaling_round_trips_and_direction() -> None:
    hw = load_hardware('rehabroby', get_robot('rehabroby'))
    elbow = hw.joints[3].scaling
    assert elbow.direction == -1
    q = -1.2345
    assert elbow.position(elbow.counts(q)) == pytest.approx(q, abs=1.0 / elbow.counts_per_unit)
    assert elbow.counts(q) > 0                       # the motor turns the other way
    assert elbow.torque_permille(0.05 * 34.9) == -50
    assert elbow.effort(-50) == pytest.approx(0.05 * 34.9)
    assert elbow.current(1.98) == pytest.approx(1.0, rel=1e-3)   # K_tr of seed 002
    assert elbow.torque_permille(1e9) == -32768                  # INT16 saturation
    counts = 4096 * 50 / (2 * math.pi)
    assert elbow.counts_per_unit == pytest.approx(counts)


def test_missing_entries_are_all_named() -> None:
    data = _elbow()
    joint = data['joints'][0]
    for key in ('gear_ratio', 'rated_torque', 'encoder_counts', 'brake', 'node_id'):
        del joint[key]
    del data['bus']['bitrate']
    problems = _problems(data)
    for key in ('joints[0].gear_ratio', 'joints[0].rated_torque', 'joints[0].encoder_counts',
                'joints[0].brake', 'joints[0].node_id', 'bus.bitrate'):
        assert any(p.startswith(f'{key}: missing') for p in problems), (key, problems)


@pytest.mark.parametrize(('path', 'value', 'key', 'reason'), [
    (('joints', 0, 'node_id'), 200, 'joints[0].node_id', '1..127'),
    (('joints', 0, 'direction'), 2, 'joints[0].direction', '1 or -1'),
    (('joints', 0, 'gear_ratio'), -3.0, 'joints[0].gear_ratio', '> 0'),
    (('joints', 0, 'gear_ratio'), 'x', 'joints[0].gear_ratio', 'must be float'),
    (('joints', 0, 'name'), 'knee', 'joints[0].name', "'elbow'"),
    (('joints', 0, 'eds'), 'nope.eds', 'joints[0].eds', 'not found'),
    (('joints', 0, 'limits', 'upper'), 3.0, 'joints[0].limits.upper', "above the robot's"),
    (('joints', 0, 'limits', 'effort'), 5.0, 'joints[0].limits.effort', "above the robot's"),
    (('joints', 0, 'rated_torque'), 10.0, 'joints[0].rated_torque', 'coarser than 1 %'),
    (('joints', 0, 'lead'), 0.01, 'joints[0].lead', 'prismatic'),
    (('joints', 0, 'colour'), 'red', 'joints[0].colour', 'unknown entry'),
    (('bus', 'bitrate'), 5_000_000, 'bus.bitrate', '1 Mbit/s'),
    (('heartbeat', 'consumer_ms'), 15, 'heartbeat.consumer_ms', 'twice the producer'),
    (('sensors', 0, 'channel'), 9, 'sensors[0].channel', '1..4'),
    (('sensors', 0, 'joint'), 'knee', 'sensors[0].joint', 'not a joint'),
    (('sensors', 0, 'source'), 'usb', 'sensors[0].source', 'must be one of'),
    (('sensors', 0, 'node_id'), 1, 'sensors', 'a drive and an I/O node'),
    (('robot',), 'rehabroby', 'robot', "for 'rehabroby'"),
])
def test_bad_entries_name_the_key_and_the_reason(path: tuple[Any, ...], value: Any, key: str,
                                                 reason: str) -> None:
    data = copy.deepcopy(_elbow())
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    problems = _problems(data)
    assert any(p.startswith(f'{key}:') and reason in p for p in problems), problems


def test_torque_constant_must_match_the_robot_table() -> None:
    data = yaml.safe_load((config_dir() / 'rehabroby.yaml').read_text())
    data['joints'][3]['torque_constant'] = 0.05
    problems = _problems(data, 'rehabroby')
    assert any(p.startswith('joints[3].torque_constant:') and '1.98' in p for p in problems)


def test_the_bus_load_is_checked_at_the_control_rate() -> None:
    data = yaml.safe_load((config_dir() / 'rehabroby.yaml').read_text())
    data['velocity_source'] = 'tpdo2'      # six more frames per cycle
    problems = _problems(data, 'rehabroby')
    assert any(p.startswith('bus.bitrate:') and '500 Hz' in p for p in problems), problems
    hw = parse_hardware(data, get_robot('rehabroby'), base_dir=config_dir(),
                        eds_dirs=(eds_dir(),), control_rate=250.0)
    assert hw.bus_load < 0.9


def test_sensor_names_must_follow_the_robot(tmp_path: Path) -> None:
    data = _elbow()
    data['sensors'][0]['name'] = 'force'
    assert any(p.startswith('sensors:') and 'load_cell' in p for p in _problems(data))


def test_topic_and_none_sources() -> None:
    data = _elbow()
    data['sensors'] = [{'name': 'load_cell', 'source': 'topic', 'topic': 'ft/wrench',
                        'field': 'force.x', 'joint': 'elbow', 'lever_arm': 0.3}]
    hw = _parse(data)
    assert hw.sensors[0].topic == 'ft/wrench' and hw.io_nodes == ()
    data['sensors'] = [{'name': 'load_cell', 'source': 'none'}]
    assert _parse(data).sensors[0].source == 'none'
    data['sensors'] = [{'name': 'load_cell', 'source': 'topic', 'field': 'force.w'}]
    problems = _problems(data)
    assert any(p.startswith('sensors[0].topic: missing') for p in problems)
    assert any(p.startswith('sensors[0].field:') for p in problems)


def test_an_unreadable_file_says_so(tmp_path: Path) -> None:
    with pytest.raises(HardwareError, match='cannot read it'):
        load_hardware(str(tmp_path / 'missing.yaml'), get_robot('elbow'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('joints: [')
    with pytest.raises(HardwareError, match='not valid YAML'):
        load_hardware(str(bad), get_robot('elbow'))


def test_interaction_from_the_sensor_channels() -> None:
    import numpy as np
    hw = load_hardware('rehabroby', get_robot('rehabroby'))
    inter = hw.interaction(np.array([10.0, 2.0]))
    assert inter[3] == pytest.approx(1.25) and inter[1] == pytest.approx(0.6)
    assert inter[0] == inter[2] == inter[4] == inter[5] == 0.0
