"""replay_node as a real process: same messages, in order, at the recorded timing; /clock;
pause, seek and exit at the end."""

from __future__ import annotations

import re
import statistics
import subprocess
from pathlib import Path
from typing import Any

from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from rehab_interfaces.msg import Note, NoteArray, RobotState, SessionState
from rehab_interfaces.srv import Seek
from rehab_metrics.core.bag import BagWriter, format_qos_profiles
from rehab_metrics.nodes.recorder_node import qos_to_dict
from rehab_sim import contract
from tests.metrics.test_bag import exact_cdr
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

NS = '/station1'
T0 = 1_750_000_000_000_000_000          # bag start, ns since the epoch
PERIOD_NS = 5_000_000                   # robot_state at 200 Hz
N_STATES = 300                          # 1.5 s
#: Replay timing tolerance. The replayer reports its own lateness against the schedule:
#: max under LATENESS_MAX_MS, at most LATE_FRACTION of the messages more than 5 ms late.
#: At the subscriber, each message's DDS source timestamp against its recorded offset, about
#: the median offset: 90 % within TIMING_P90_S, all within TIMING_MAX_S. The bounds hold on
#: a shared 2-core machine at load ~30; unloaded, lateness stays near 10 ms.
LATENESS_MAX_MS = 300.0
LATE_FRACTION = 0.3
TIMING_P90_S = 0.050
TIMING_MAX_S = 0.300

# Offered QoS as the recorder stores them: the replay must offer what live subscribers
# (control_qos: 200 ms liveliness lease) accept.
RELIABLE = format_qos_profiles([qos_to_dict(contract.control_qos())])
LATCHED = format_qos_profiles([qos_to_dict(contract.latched_qos())])


def make_bag(path: Path) -> None:
    with BagWriter(path, metadata={'robot': 'elbow', 'subject_id': 's001'}) as writer:
        writer.add_topic(f'{NS}/robot_state', 'rehab_interfaces/msg/RobotState', RELIABLE)
        writer.add_topic(f'{NS}/notes', 'rehab_interfaces/msg/NoteArray', RELIABLE)
        writer.add_topic(f'{NS}/supervisor/state', 'rehab_interfaces/msg/SessionState', LATCHED)
        writer.write(f'{NS}/supervisor/state', T0,
                     exact_cdr(SessionState(state=SessionState.STATE_RUNNING, trial=4)))
        for k in range(N_STATES):
            t = T0 + k * PERIOD_NS
            msg = RobotState(tick=k, robot='elbow', name=['elbow'], position=[0.01 * k])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            writer.write(f'{NS}/robot_state', t, exact_cdr(msg))
            if k % 20 == 0:
                writer.write(f'{NS}/notes', t, exact_cdr(
                    NoteArray(lookahead=2.0, notes=[Note(id=k, target=0.01)])))


def received_at(ros: RosClient, msg_type: Any, topic: str, qos: Any) -> tuple[list[Any], Any]:
    """Subscribe; each message is stored with its DDS source timestamp (ns, system clock):
    when the replayer wrote it, as the subscriber sees it, independent of how late this test
    process (on a loaded machine) gets to take it."""
    got: list[Any] = []

    def on_message(msg: Any, info: Any) -> None:
        got.append((int(info['source_timestamp']), msg))
    sub = ros.node.create_subscription(msg_type, topic, on_message, qos)
    return got, sub


def start_replay(graph: Graph, bag: Path, **params: Any) -> Any:
    values: dict[str, Any] = {'bag': str(bag), 'start_paused': True,
                              'wait_for_subscribers': timeouts.DISCOVERY}
    values.update(params)
    return graph.start('replay_node', name='replay', params=values)


def wait_matched(ros: RosClient, subs: list[Any]) -> None:
    ros.spin_until(lambda: all(s.get_publisher_count() > 0 for s in subs), timeouts.NODE_START,
                   'the replay publishers to match')


def test_replay_same_messages_in_order_at_recorded_timing(graph: Graph, ros: RosClient,
                                                          tmp_path: Path) -> None:
    bag = tmp_path / 'session'
    make_bag(bag)
    states, s1 = received_at(ros, RobotState, f'{NS}/robot_state', contract.control_qos(1000))
    notes, s2 = received_at(ros, NoteArray, f'{NS}/notes', contract.status_qos(100))
    latched, s3 = received_at(ros, SessionState, f'{NS}/supervisor/state',
                              contract.latched_qos())
    clocks, s4 = received_at(ros, Clock, contract.CLOCK, contract.clock_qos())
    proc = start_replay(graph, bag)
    wait_matched(ros, [s1, s2, s3, s4])
    assert ros.call(SetBool, 'replay/pause', SetBool.Request(data=False)).success
    # The replayer first waits (bounded) for its publishers to match, then plays 1.5 s.
    ros.spin_until(lambda: len(states) == N_STATES, timeouts.DISCOVERY + timeouts.MESSAGE,
                   f'{N_STATES} replayed robot states (got {len(states)})')
    ros.spin_until(lambda: not proc.alive(), timeouts.SHUTDOWN, 'replay_node to exit at the end')
    assert proc.popen.returncode == 0, proc.log()
    assert f'end of bag: {N_STATES + 1 + N_STATES // 20} messages published;' in proc.log()

    assert [m.tick for _, m in states] == list(range(N_STATES))
    assert [m.position[0] for _, m in states] == [0.01 * k for k in range(N_STATES)]
    assert [m.notes[0].id for _, m in notes] == list(range(0, N_STATES, 20))
    assert len(latched) == 1 and latched[0][1].trial == 4

    # Timing: arrival minus recorded offset, about its median (the constant start delay).
    offsets = [(t_rx - states[0][0]) - k * PERIOD_NS for k, (t_rx, _) in enumerate(states)]
    median = statistics.median(offsets)
    errors_s = sorted(abs(o - median) * 1e-9 for o in offsets)
    p50, p90 = errors_s[len(errors_s) // 2], errors_s[int(0.9 * len(errors_s))]
    match = re.search(r'max lateness ([0-9.]+) ms, (\d+) messages more than 5 ms late',
                      proc.log())
    assert match, proc.log()
    lateness_ms, late = float(match.group(1)), int(match.group(2))
    print(f'replay timing (source stamps at the subscriber): p50 {p50 * 1e3:.2f} ms, '
          f'p90 {p90 * 1e3:.2f} ms, '
          f'max {errors_s[-1] * 1e3:.2f} ms; replayer max lateness {lateness_ms} ms, '
          f'{late} messages > 5 ms late')
    assert p90 < TIMING_P90_S and errors_s[-1] < TIMING_MAX_S
    assert lateness_ms < LATENESS_MAX_MS and late <= LATE_FRACTION * (N_STATES + 16)

    # /clock carries the bag time, never runs backwards, spans the bag.
    times = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in clocks]
    assert len(times) >= 50                     # 100 Hz for 1.5 s, best effort
    assert times == sorted(times)
    assert T0 <= times[0] < T0 + 100_000_000
    assert times[-1] >= T0 + (N_STATES - 20) * PERIOD_NS


def test_pause_seek_rate_and_idle(graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    bag = tmp_path / 'session'
    make_bag(bag)
    states, s1 = received_at(ros, RobotState, f'{NS}/robot_state', contract.control_qos(1000))
    proc = start_replay(graph, bag, rate=2.0, at_end='idle', topics=[f'{NS}/robot_state'])
    wait_matched(ros, [s1])
    assert ros.node.count_publishers(f'{NS}/notes') == 0       # filtered out

    bad = ros.call(Seek, 'replay/seek', Seek.Request(time=99.0))
    assert not bad.success and 'outside' in bad.message
    assert ros.call(Seek, 'replay/seek', Seek.Request(time=1.0)).success   # while paused
    ros.spin_for(0.3)                           # observation window: paused, nothing comes
    assert states == []
    assert ros.call(SetBool, 'replay/pause', SetBool.Request(data=False)).success
    remaining = N_STATES - 200                  # 1.0 s into the bag = tick 200
    ros.spin_until(lambda: len(states) == remaining, timeouts.DISCOVERY + timeouts.MESSAGE,
                   f'{remaining} states after the seek (got {len(states)})')
    assert [m.tick for _, m in states] == list(range(200, N_STATES))
    # Rate 2: the replayed span (source stamps) is half the recorded one.
    span_s = (states[-1][0] - states[0][0]) * 1e-9
    assert abs(span_s - (remaining - 1) * PERIOD_NS * 1e-9 / 2.0) < TIMING_MAX_S
    assert proc.alive()                         # at_end=idle
    # Idle at the end: a seek plays again.
    states.clear()
    assert ros.call(Seek, 'replay/seek', Seek.Request(time=1.4)).success
    ros.spin_until(lambda: len(states) == 20, timeouts.MESSAGE, 'the states after 1.4 s')
    assert [m.tick for _, m in states] == list(range(280, N_STATES))
    assert proc.stop() == 0, proc.log()


def test_bad_bag_exits_2(graph: Graph, tmp_path: Path) -> None:
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'not an mcap file at all' * 10)
    proc = start_replay(graph, garbage)
    try:
        code = proc.popen.wait(timeouts.NODE_START)
    except subprocess.TimeoutExpired:
        raise AssertionError('replay_node did not exit: ' + proc.log()) from None
    assert code == 2, proc.log()
    assert f'{garbage}: not an MCAP file' in proc.log()


def test_replay_refuses_to_join_a_live_graph(graph: Graph, ros: RosClient,
                                             tmp_path: Path) -> None:
    """Issue 15: replayed robot_state / supervisor/state would reach a live controller and
    driver; replay starts only on a domain of its own, or when asked to."""
    bag = tmp_path / 'session'
    make_bag(bag)
    ros.node.create_publisher(RobotState, f'{NS}/robot_state', contract.control_qos())  # a driver
    proc = start_replay(graph, bag, live_check=timeouts.DISCOVERY)
    try:
        code = proc.popen.wait(timeouts.NODE_START + timeouts.DISCOVERY)
    except subprocess.TimeoutExpired:
        raise AssertionError('replay_node joined the live graph: ' + proc.log()) from None
    assert code == 2, proc.log()
    assert 'a live graph is on this ROS domain: other nodes publish /station1/robot_state' \
        in proc.log()
    asked = start_replay(graph, bag, live_check=1.0, into_live_graph=True)
    ros.spin_until(lambda: 'replaying' in asked.log(), timeouts.NODE_START, 'the replay start')
    assert asked.stop() == 0, asked.log()
