"""recorder_node's shell in this process, no graph: its service names and its stop path.

Issue #6: the recorder served ``stop`` as ``/stop``, and trajectory_node serves a Trigger
``/stop`` as well. Every server of a name takes a request; the client keeps the first answer.
The trajectory's (``not running``) came first, the test read the bag while the recorder was
still closing it, and found its last record running past the end of the file. The services
are private to the node now (``<ns>/recorder/stop``); these tests pin that, and that the bag
is complete on disk when the ``stop`` answer is built.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from rehab_metrics.core.bag import BagReader
from rehab_metrics.nodes.recorder_node import RecorderNode
from tests.metrics.test_bag import QOS, exact_cdr
from tests.support.ros_harness import DomainLease

NS = '/station1'


@pytest.fixture
def recorder(tmp_path: Path) -> Iterator[RecorderNode]:
    """A RecorderNode in namespace NS on a private domain, recording no live topic."""
    lease = DomainLease()
    rclpy.init(args=['--ros-args', '-r', f'__ns:={NS}', '-p', f'output:={tmp_path / "bag"}',
                     '-p', 'topics:=[/rehab_test_nothing]', '-p', 'fsync:=false'],
               domain_id=lease.domain_id)
    node: RecorderNode | None = None
    try:
        node = RecorderNode()
        yield node
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
        lease.release()


def test_services_are_private_to_the_node(recorder: RecorderNode) -> None:
    names = {s.service_name for s in recorder.services}
    assert {f'{NS}/recorder/stop', f'{NS}/recorder/split'} <= names
    # Nothing outside the node's own name: no other node's `stop` can answer for it.
    assert all(n.startswith(f'{NS}/recorder/') for n in names), sorted(names)


def test_stop_answers_only_when_the_bag_is_complete(recorder: RecorderNode) -> None:
    writer = recorder.writer
    assert writer is not None
    topic = f'{NS}/text'
    writer.add_topic(topic, 'std_msgs/msg/String', QOS)
    data = exact_cdr(String(data='sample'))
    n = 1234
    for _ in range(n):
        recorder._on_message(topic, data)

    answer = recorder._on_stop(Trigger.Request(), Trigger.Response())
    assert answer.success, answer.message
    assert answer.message.startswith(f'closed {recorder.bag_path}:')
    assert f'{topic}: received {n}, written {n}, dropped 0' in answer.message
    # Read while the node lives on: the file must already have its index and footer.
    reader = BagReader(recorder.bag_path)
    assert reader.report.errors == [] and not reader.report.truncated
    assert reader.message_count == n
    assert sum(1 for _ in reader.raw_messages(topic)) == n

    recorder._on_message(topic, data)          # a late callback after stop: ignored
    again = recorder._on_stop(Trigger.Request(), Trigger.Response())
    assert not again.success and 'already stopped' in again.message
    assert BagReader(recorder.bag_path).message_count == n


def test_a_subject_id_that_is_not_a_pseudonym_is_refused_before_anything_is_written(
        tmp_path: Path) -> None:
    """Issue 15: subject_id goes into the bag's metadata; a name or a birth date is refused
    with the rule, and no bag directory is created."""
    from rehab_metrics.nodes.recorder_node import RecorderConfig
    from rehab_sim.core.pseudonym import PseudonymError

    for bad in ('Jane.Doe-1950-03-14', 'JaneDoe', 'p1 jane'):
        with pytest.raises(PseudonymError, match='pseudonym|year'):
            RecorderConfig(output=str(tmp_path / 'bag'), topics=('robot_state',),
                           subject_id=bad)
    assert RecorderConfig(output=str(tmp_path / 'bag'), topics=('robot_state',),
                          subject_id='healthy-s00').subject_id == 'healthy-s00'
    assert not (tmp_path / 'bag').exists()
