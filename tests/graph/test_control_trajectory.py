"""trajectory_node alone against the test-side lock-step plant: stamps, services, teach-in."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from std_srvs.srv import Trigger
from test_control_plant import LockstepPlant

from rehab_interfaces.msg import NoteArray, SessionState
from rehab_interfaces.srv import PathFile, TeachPoint
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient


def plant_for(ros: RosClient, names: list[str], start: list[float]) -> LockstepPlant:
    ros.wait_for_publisher(contract.TARGET)
    ros.wait_for_subscriber(contract.ROBOT_STATE)
    plant = LockstepPlant(ros, names, 500.0, start=start)
    plant.wait_target = True
    plant.wait_command = False
    return plant


def test_targets_answer_each_state_and_follow_the_services(graph: Graph, ros: RosClient
                                                           ) -> None:
    graph.start('trajectory_node', name='trajectory',
                params={'robot': 'elbow', 'kind': 'min_jerk', 'end': [1.2], 'duration': 1.0})
    plant = plant_for(ros, ['elbow'], [0.2])
    plant.run(0.1)
    # Before the start: inactive, holding the current position, same stamp as the state.
    assert not any(plant.log.active) and plant.log.target[-1][0] == 0.2
    assert ros.call(Trigger, 'trajectory/start').success
    assert not ros.call(Trigger, 'trajectory/resume').success
    plant.run(0.5)
    active = [i for i, a in enumerate(plant.log.active) if a]
    t0 = plant.log.t[active[0]]
    # Minimum jerk from the position at the start (0.2) to 1.2 rad in 1 s, on robot time.
    i = active[0] + 125
    tau = (plant.log.t[i] - t0) / 1.0
    expected = 0.2 + 1.0 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    assert plant.log.target[i][0] == np.float64(expected) or math.isclose(
        plant.log.target[i][0], expected, abs_tol=1e-12)
    assert ros.call(Trigger, 'trajectory/pause').success
    plant.run(0.2)
    held = plant.log.target[-1][0]
    assert not plant.log.active[-1] and all(t[0] == held for t in plant.log.target[-50:])
    assert ros.call(Trigger, 'trajectory/resume').success
    plant.run(0.02)
    # Resumed where it paused (the paused time does not count).
    assert plant.log.active[-1]
    assert ros.call(Trigger, 'trajectory/stop').success
    plant.run(0.02)
    assert not plant.log.active[-1]


def test_supervisor_state_drives_it_and_it_finishes(graph: Graph, ros: RosClient) -> None:
    graph.start('trajectory_node', name='trajectory',
                params={'robot': 'elbow', 'kind': 'sinusoid', 'amplitude': [0.5],
                        'completion_time': 0.4})
    plant = plant_for(ros, ['elbow'], [0.1])
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.latched_qos())
    ros.wait_for_subscriber(contract.SUPERVISOR_STATE)
    plant.run(0.05)
    sup.publish(SessionState(state=SessionState.STATE_RUNNING))
    ros.spin_until(lambda: (plant.step() is not None) and plant.log.active[-1],
                   timeouts.MESSAGE, 'an active target')
    plant.run(0.5)
    assert not plant.log.active[-1]
    assert plant.log.target[-1][0] == 0.6  # start 0.1 + theta_ach 0.5 (erratum E1)


def test_teach_in_save_and_load(graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    graph.start('trajectory_node', name='trajectory',
                params={'robot': 'lowerlimb', 'kind': 'waypoints', 'speed': 0.5,
                        'cycles': 1.0, 'end_pause': 0.0})
    plant = plant_for(ros, ['hip', 'knee', 'ankle'], [0.1, 1.0, 0.0])
    empty = ros.call(PathFile, 'save_path', PathFile.Request(path=str(tmp_path / 'p.yaml')))
    assert not empty.success and 'no taught points' in empty.message
    plant.run(0.02)
    for q in ([0.1, 1.0, 0.0], [0.3, 0.5, 0.1]):
        plant.q = np.array(q)
        plant.run(0.01)
        res = ros.call(TeachPoint, 'teach_point', TeachPoint.Request(label='p'))
        assert res.success and list(res.position) == q
    assert res.count == 2
    path = tmp_path / 'march.yaml'
    saved = ros.call(PathFile, 'save_path', PathFile.Request(path=str(path)))
    assert saved.success, saved.message
    data = yaml.safe_load(path.read_text())
    assert data['robot'] == 'lowerlimb' and data['points'] == [[0.1, 1.0, 0.0], [0.3, 0.5, 0.1]]
    bad = tmp_path / 'bad.yaml'
    bad.write_text('points: [[1, 2]]\n')
    refused = ros.call(PathFile, 'load_path', PathFile.Request(path=str(bad)))
    assert not refused.success and 'point 0 is not 3 finite numbers' in refused.message
    assert ros.call(PathFile, 'load_path', PathFile.Request(path=str(path))).success
    # The taught path runs: back and forth between the two points at 0.5 rad/s.
    plant.q = np.array([0.1, 1.0, 0.0])
    assert ros.call(Trigger, 'trajectory/start').success
    plant.run(0.5)
    active = [t for t, a in zip(plant.log.target, plant.log.active, strict=True) if a]
    assert active and np.allclose(active[0], [0.1, 1.0, 0.0], atol=0.01)
    assert all(0.5 - 1e-9 <= t[1] <= 1.0 + 1e-9 for t in active)


def test_notes_stream_on_the_robot_clock(graph: Graph, ros: RosClient) -> None:
    graph.start('trajectory_node', name='trajectory',
                params={'robot': 'finger', 'kind': 'notes', 'lookahead': 10.0, 'seed': 3})
    notes = ros.collector(NoteArray, contract.NOTES, contract.status_qos())
    plant = plant_for(ros, ['index', 'middle'], [0.0, 0.0])
    plant.run(0.02)
    assert ros.call(Trigger, 'trajectory/start').success
    plant.run(0.3)
    ros.spin_until(lambda: bool(notes), timeouts.MESSAGE, 'a NoteArray')
    first = next(i for i, a in enumerate(plant.log.active) if a)
    t_start = plant.log.t[first]
    msg = notes[-1]
    now = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    assert msg.lookahead == 10.0 and msg.notes
    # Note times are on the robot clock: song time + the start stamp, inside the window.
    assert all(now - 2.0 - 1e-9 <= n.time <= now + 10.0 + 1e-9 for n in msg.notes)
    assert min(n.time for n in msg.notes) >= t_start


def test_every_kind_builds_and_starts_at_the_current_position() -> None:
    """build_generator (pure) for each kind: shapes, and no target jump at the start."""
    from rehab_control.core.player import KINDS, TrajectoryConfig, build_generator

    current2 = np.array([0.01, 0.02])
    cases = {
        'sinusoid': TrajectoryConfig(kind='sinusoid', amplitude=(0.05,)),
        'min_jerk': TrajectoryConfig(kind='min_jerk', end=(0.05, 0.06)),
        'point_to_point': TrajectoryConfig(kind='point_to_point', points=(0.05, 0.05, 0.0, 0.0)),
        'random_targets': TrajectoryConfig(kind='random_targets', low=(0.0,), high=(0.1,),
                                           count=3, seed=4),
        'centre_out': TrajectoryConfig(kind='centre_out', radius=0.02, seed=1),
        'waypoints': TrajectoryConfig(kind='waypoints', points=(0.01, 0.02, 0.05, 0.06)),
        'notes': TrajectoryConfig(kind='notes'),
        'hold': TrajectoryConfig(kind='hold'),
    }
    assert set(cases) == set(KINDS)
    for kind, cfg in cases.items():
        gen = build_generator(cfg, 2, current2)
        pos, vel, acc = gen.sample(0.0)
        assert pos.shape == vel.shape == acc.shape == (2,), kind
        if kind != 'notes':  # the song starts at its neutral position
            assert np.allclose(pos, current2), (kind, pos)
        later = gen.sample(min(1.0, gen.duration))[0]
        assert np.all(np.isfinite(later)), kind
    with pytest.raises(ValueError, match='kind'):
        TrajectoryConfig(kind='spiral')


def test_centre_out_approaches_home_only_when_the_hand_is_away_from_it() -> None:
    """Over 1 mm from home a 1 s approach move comes first; within 1 mm the reaches start
    at home (a sub-millimetre step, not a move that shifts the whole exercise by 1 s)."""
    from rehab_control.core.player import TrajectoryConfig, build_generator

    cfg = TrajectoryConfig(kind='centre_out', home=(0.0, 0.35), radius=0.15, n_targets=4,
                           seed=5)
    near = build_generator(cfg, 2, np.array([0.0004, 0.3503]))
    away = build_generator(cfg, 2, np.array([0.003, 0.35]))
    assert near.duration == pytest.approx(8.0)        # 4 targets out and back, 1 s each
    assert np.allclose(near.sample(0.0)[0], [0.0, 0.35])
    assert away.duration == pytest.approx(9.0)
    assert np.allclose(away.sample(0.0)[0], [0.003, 0.35])
    assert np.allclose(away.sample(1.0)[0], [0.0, 0.35])
