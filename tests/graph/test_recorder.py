"""recorder_node as a real process: exact counts over DDS at 1 kHz, crash loss, bad output."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rehab_interfaces.msg import RobotState, SessionState
from rehab_metrics.core.bag import BagReader
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

NS = '/station1'
RATE_HZ = 1000.0


def robot_state_bytes(tick: int) -> bytes:
    msg = RobotState()
    msg.tick = tick
    msg.header.stamp.sec = tick // 1000
    msg.header.stamp.nanosec = (tick % 1000) * 1_000_000
    msg.robot = 'elbow'
    msg.name = ['elbow']
    msg.position = [0.001 * tick]
    msg.velocity = [0.0]
    msg.effort = [0.5]
    return serialize_message(msg)


def publish_paced(pubs: list[tuple[Any, list[bytes]]], rate_hz: float,
                  stop_at: int | None = None, on_tick: Any = None) -> float:
    """Publish message k of every (publisher, messages) pair at t0 + k / rate (paced loop,
    sleeping to just before each deadline). ``on_tick(k)`` runs before publishing tick k;
    returns the elapsed time."""
    count = len(pubs[0][1]) if stop_at is None else stop_at
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    for k in range(count):
        if on_tick is not None:
            on_tick(k)
        deadline = t0 + k * period
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            if left > 0.0005:
                time.sleep(left - 0.0003)
        for pub, messages in pubs:
            pub.publish(messages[k])
    return time.monotonic() - t0


def wait_received(ros: RosClient, status: list[DiagnosticArray], counts: dict[str, int]
                  ) -> None:
    """Spin until the recorder's /diagnostics status reports ``counts`` received."""
    def done() -> bool:
        for arr in status:
            for st in arr.status:
                values = {kv.key: kv.value for kv in st.values}
                if all(values.get(f'{t}/received') == str(c) for t, c in counts.items()):
                    return True
        return False
    ros.spin_until(done, timeouts.MESSAGE, f'the recorder status reporting {counts} received')


def start_recorder(graph: Graph, output: Path, **params: Any) -> Any:
    values: dict[str, Any] = {'output': str(output), 'robot': 'elbow', 'protocol': 'p1',
                              'mode': 'active_assist', 'subject_id': 's042',
                              # YAML-quoted so that ROS reads it as a string, not a mapping
                              'parameters': '\'{"gain": 2}\'', 'discovery_period': 0.2}
    values.update(params)
    return graph.start('recorder_node', name='recorder', namespace=NS, params=values)


def test_counts_match_exactly_at_1khz(graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    n = 2000
    node = ros.node
    state_pub = node.create_publisher(RobotState, f'{NS}/{contract.ROBOT_STATE}',
                                      contract.control_qos(depth=100))
    js_pub = node.create_publisher(JointState, f'{NS}/{contract.JOINT_STATES}',
                                   contract.control_qos(depth=100))
    latched = node.create_publisher(SessionState, f'{NS}/{contract.SUPERVISOR_STATE}',
                                    contract.latched_qos())
    # Published before the recorder exists: only transient-local durability delivers it.
    latched.publish(SessionState(state=SessionState.STATE_RUNNING, subject_id='s042'))
    status = ros.collector(DiagnosticArray, contract.DIAGNOSTICS)

    out = tmp_path / 'session_bag'
    proc = start_recorder(graph, out, status_period=0.2)
    for topic in (contract.ROBOT_STATE, contract.JOINT_STATES, contract.SUPERVISOR_STATE):
        ros.wait_for_subscriber(f'{NS}/{topic}')
    # The recorder matched the publishers; allow reliable matching to settle both ways.
    ros.spin_until(lambda: state_pub.get_subscription_count() > 0
                   and js_pub.get_subscription_count() > 0, timeouts.DISCOVERY,
                   'recorder subscriptions matched')
    # Its services live under its node name (issue #6: a shared `/stop` let trajectory_node
    # answer for it before the bag was closed).
    services: dict[str, Any] = {}

    def services_listed() -> bool:
        services.update(ros.node.get_service_names_and_types_by_node('recorder', NS))
        return f'{NS}/recorder/stop' in services
    ros.spin_until(services_listed, timeouts.DISCOVERY, "the recorder's services")
    assert f'{NS}/recorder/split' in services
    assert all(name.startswith(f'{NS}/recorder/') for name in services), sorted(services)

    states = [robot_state_bytes(k) for k in range(n)]
    joints = [serialize_message(JointState(name=['elbow'], position=[0.001 * k]))
              for k in range(n)]
    elapsed = publish_paced([(state_pub, states), (js_pub, joints)], RATE_HZ)
    assert elapsed < n / RATE_HZ * 1.5

    # Stop when the recorder has received everything (its status says so), not after a sleep.
    wait_received(ros, status, {f'{NS}/robot_state': n, f'{NS}/joint_states': n})
    answer = ros.call(Trigger, f'{NS}/recorder/stop')
    assert answer.success, answer.message
    assert f'{NS}/robot_state: received {n}, written {n}, dropped 0' in answer.message
    assert f'{NS}/joint_states: received {n}, written {n}, dropped 0' in answer.message
    again = ros.call(Trigger, f'{NS}/recorder/stop')
    assert not again.success and 'already stopped' in again.message
    assert proc.alive()
    assert proc.stop() == 0, proc.log()
    assert f'written {n}, dropped 0' in proc.log()

    reader = BagReader(out)
    assert reader.report.errors == [] and not reader.report.truncated
    ticks = [m.msg.tick for m in reader.messages(f'{NS}/robot_state')]
    assert ticks == list(range(n))
    positions = [m.msg.position[0] for m in reader.messages(f'{NS}/joint_states')]
    assert positions == [0.001 * k for k in range(n)]
    latched_msgs = list(reader.messages(f'{NS}/supervisor/state'))
    assert len(latched_msgs) == 1 and latched_msgs[0].msg.subject_id == 's042'
    assert reader.topics[f'{NS}/robot_state'] == 'rehab_interfaces/msg/RobotState'
    assert reader.metadata['subject_id'] == 's042' and reader.metadata['robot'] == 'elbow'
    assert '/diagnostics' in reader.topics        # the namespace default adds /diagnostics

    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts[f'{NS}/robot_state'] == n and counts[f'{NS}/joint_states'] == n
    assert info['message_count'] == sum(counts.values())
    offered = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
               for t in info['topics_with_message_count']}
    assert offered[f'{NS}/supervisor/state'][0]['durability'] == 'transient_local'
    assert offered[f'{NS}/robot_state'][0]['reliability'] == 'reliable'


def test_sigkill_loses_at_most_the_open_chunk(graph: Graph, ros: RosClient,
                                              tmp_path: Path) -> None:
    n_before_kill = 1500
    state_pub = ros.node.create_publisher(RobotState, f'{NS}/{contract.ROBOT_STATE}',
                                          contract.control_qos(depth=100))
    out = tmp_path / 'crash_bag'
    proc = start_recorder(graph, out, topics=[contract.ROBOT_STATE], chunk_max_duration=0.2)
    ros.wait_for_subscriber(f'{NS}/{contract.ROBOT_STATE}')
    ros.spin_until(lambda: state_pub.get_subscription_count() > 0, timeouts.DISCOVERY,
                   'recorder subscription matched')
    states = [robot_state_bytes(k) for k in range(n_before_kill + 200)]

    def kill_at(k: int) -> None:
        if k == n_before_kill:
            proc.signal(signal.SIGKILL)      # mid-session: ticks keep coming after it
    publish_paced([(state_pub, states)], RATE_HZ, on_tick=kill_at)
    proc.popen.wait(timeouts.SHUTDOWN)
    assert proc.popen.returncode == -signal.SIGKILL

    reader = BagReader(out)
    ticks = [m.msg.tick for m in reader.messages()]
    assert reader.report.truncated is True
    assert ticks == list(range(len(ticks)))          # everything up to the damage, in order
    lost_ms = (n_before_kill - len(ticks)) / RATE_HZ * 1000.0
    print(f'SIGKILL at tick {n_before_kill}: {len(ticks)} recovered, lost {lost_ms:.0f} ms '
          f'of data, {reader.report.lost_bytes} bytes of the file unreadable')
    assert 0.0 <= lost_ms <= 250.0
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    # metadata.yaml is valid and counts what was on disk at its last rewrite (<= 1 s + chunk).
    assert len(ticks) - 1250 <= info['message_count'] <= len(ticks)


def test_existing_output_exits_2(graph: Graph, tmp_path: Path) -> None:
    out = tmp_path / 'taken'
    out.mkdir()
    proc = start_recorder(graph, out)
    try:
        code = proc.popen.wait(timeouts.NODE_START)
    except subprocess.TimeoutExpired:
        raise AssertionError('recorder_node did not exit: ' + proc.log()) from None
    assert code == 2, proc.log()
    assert f'{out} exists already, not overwriting.' in proc.log()
    assert list(out.iterdir()) == []


def test_split_service_starts_a_new_file(graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    pub = ros.node.create_publisher(RobotState, f'{NS}/{contract.ROBOT_STATE}',
                                    contract.control_qos(depth=100))
    status = ros.collector(DiagnosticArray, contract.DIAGNOSTICS)
    out = tmp_path / 'split_bag'
    proc = start_recorder(graph, out, topics=[contract.ROBOT_STATE], status_period=0.1)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, timeouts.NODE_START,
                   'recorder subscription matched')
    topic = f'{NS}/{contract.ROBOT_STATE}'
    publish_paced([(pub, [robot_state_bytes(k) for k in range(100)])], RATE_HZ)
    wait_received(ros, status, {topic: 100})
    answer = ros.call(Trigger, f'{NS}/recorder/split')
    assert answer.success and 'split_bag_1.mcap' in answer.message
    publish_paced([(pub, [robot_state_bytes(k) for k in range(100, 150)])], RATE_HZ)
    wait_received(ros, status, {topic: 150})
    assert proc.stop() == 0, proc.log()              # SIGINT closes the bag properly
    reader = BagReader(out)
    assert not reader.report.truncated
    assert [m.msg.tick for m in reader.messages()] == list(range(150))
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == ['split_bag_0.mcap', 'split_bag_1.mcap']
    assert [f['message_count'] for f in info['files']] == [100, 50]
