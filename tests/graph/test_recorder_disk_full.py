"""A recording that fails mid-session (the disk full for the recorder) ends the session.

Supervisor, controller and trajectory nodes run against the test-side lock-step plant with
a recorder_node beside them. Once the session runs, the recorder's file-size limit
(RLIMIT_FSIZE, set on the live process with prlimit) is lowered to a few kB above what it
has written: its next chunk fails with EFBIG exactly as a full disk fails with ENOSPC. The
recorder publishes the error on /diagnostics at once, the supervisor latches ESTOP with the
recorder's reason, and everything written before the failure reads back in order.
"""

from __future__ import annotations

import resource
from pathlib import Path

from test_control_plant import LockstepPlant
from test_control_supervisor import RATE, run_until_ready, start_graph, start_session

from rehab_interfaces.msg import SessionState
from rehab_metrics.core.bag import BagReader
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

#: Bytes the recorder may still write once the limit is lowered: less than one chunk.
HEADROOM = 4096


def _written(out: Path) -> int:
    return sum(p.stat().st_size for p in out.glob('*.mcap'))


def test_a_full_disk_ends_the_session_with_the_recorders_reason_and_keeps_the_bag(
        graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    out = tmp_path / 'bag'
    recorder = graph.start('recorder_node', name='recorder', params={
        'output': str(out), 'robot': 'elbow', 'subject_id': 's1', 'compression': 'none',
        'topics': [contract.ROBOT_STATE, contract.EFFORT_COMMAND, contract.SUPERVISOR_STATE],
        'chunk_size': 16384, 'discovery_period': 0.2, 'fsync': False})
    states = start_graph(graph, ros)
    plant = LockstepPlant(ros, ['elbow'], RATE, start=[0.2])
    ros.spin_until(lambda: ros.node.count_subscribers(contract.ROBOT_STATE) >= 4,
                   timeouts.NODE_START, 'the recorder subscribed to robot_state')
    run_until_ready(plant, ros, states)
    start_session(ros, SessionState.MODE_ACTIVE_ASSIST)
    for _ in range(200):
        plant.step()
    assert states[-1].state == SessionState.STATE_RUNNING, states[-1].reason
    ros.spin_until(lambda: _written(out) > 0, timeouts.MESSAGE, 'a chunk on disk')
    limit = _written(out) + HEADROOM
    resource.prlimit(recorder.popen.pid, resource.RLIMIT_FSIZE, (limit, limit))
    failed_at = plant.tick
    deadline = plant.tick + int(3.0 * RATE)
    while states[-1].state != SessionState.STATE_ESTOP:
        plant.step()
        assert plant.tick < deadline, f'no e-stop 3 s after the disk filled: {states[-1].reason}'
    reason = states[-1].reason
    assert reason.startswith('recording failed (/recorder): '), reason
    assert 'EFBIG' in reason and 'recording stopped' in reason, reason
    print(f'disk full at tick {failed_at}; ESTOP at tick {plant.tick} '
          f'({(plant.tick - failed_at) / RATE * 1000:.0f} ms of robot time)')
    # The limb stays under the plant's safe stop: no command with effort once latched.
    for _ in range(100):
        plant.step()
    assert states[-1].state == SessionState.STATE_ESTOP
    graph.stop_all()

    reader = BagReader(out)
    ticks = [int(m.msg.tick) for m in reader.messages('/' + contract.ROBOT_STATE)]
    print(f'{len(ticks)} states read back; {reader.report}')
    assert len(ticks) > 100
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), 'a gap in the recording'
    assert _written(out) <= limit
    # Lost: at most the chunk that did not fit (16 kB, about 50 ticks of these topics).
    assert failed_at - 100 <= ticks[-1] < plant.tick
