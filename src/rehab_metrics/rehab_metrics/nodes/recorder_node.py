"""recorder_node: record the session's topics to a rosbag2 directory with MCAP storage.

Subscribes with ``raw=True`` and hands the CDR bytes it receives to
:class:`rehab_metrics.core.bag.BagWriter` (no deserialize / serialize round trip), stamped
with the wall-clock receive time (as ``ros2 bag record`` does by default).

Topics: parameter ``topics``, names or fnmatch patterns, relative ones in the node's
namespace; the default ``['*', '/diagnostics', '/clock']`` is every topic of the namespace
(not /rosout, /parameter_events, hidden ``_`` topics) plus diagnostics and clock. The graph is
polled every ``discovery_period`` s, so topics that appear late are picked up; a topic is
subscribed once it has a publisher, with a QoS matched to its publishers (reliable if all
are, transient-local if all are, so latched ``supervisor/state`` arrives).

Services (std_srvs/Trigger), private to the node (``<node>/split``, ``<node>/stop``, e.g.
``/recorder/stop``): ``split`` continues in the next MCAP file; ``stop`` closes the bag and
leaves the node idle; the bag is complete on disk when the answer arrives. Status:
``/diagnostics`` every ``status_period`` s with the per-topic received / written / dropped
counts; the counts are logged when the bag closes (``stop``, SIGINT, SIGTERM). An existing
``output`` is refused: exit code 2.
"""

from __future__ import annotations

import fnmatch
import importlib
import json
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from rehab_metrics.core.bag import BagError, BagWriter, Compression, format_qos_profiles
from rehab_sim import contract
from rehab_sim.core.pseudonym import check_pseudonym
from rehab_sim.ros_util import ProgressReporter, StartupError, declare_config, run_node

#: Topics never recorded automatically (ROS infrastructure, not session data).
EXCLUDED = frozenset({'/rosout', '/parameter_events'})


@dataclass(frozen=True)
class RecorderConfig:
    """Parameters of recorder_node."""

    output: str = field(default='', metadata={
        'description': 'bag directory to create; must not exist'})
    topics: tuple[str, ...] = field(default=('*', '/diagnostics', '/clock'), metadata={
        'description': 'topics (or fnmatch patterns) to record; relative names are in the '
                       "node's namespace"})
    compression: str = field(default='zstd', metadata={
        'description': 'chunk compression: zstd, lz4 or none'})
    chunk_size: int = field(default=1 << 20, metadata={
        'description': 'chunk closes at this uncompressed size', 'unit': 'B',
        'range': (1024, 1 << 30)})
    chunk_max_duration: float = field(default=0.2, metadata={
        'description': 'chunk closes when its first message is this old (crash loss bound)',
        'unit': 's', 'range': (0.01, 60.0)})
    metadata_interval: float = field(default=1.0, metadata={
        'description': 'metadata.yaml is rewritten at most this often while recording',
        'unit': 's', 'range': (0.0, 3600.0)})
    discovery_period: float = field(default=0.5, metadata={
        'description': 'graph poll period for new topics', 'unit': 's', 'range': (0.05, 60.0)})
    queue_depth: int = field(default=1000, metadata={
        'description': 'subscription history depth per topic', 'unit': 'messages',
        'range': (1, 100000)})
    status_period: float = field(default=1.0, metadata={
        'description': 'period of the /diagnostics status', 'unit': 's', 'range': (0.05, 60.0)})
    fsync: bool = field(default=True, metadata={'description': 'fsync every closed chunk'})
    robot: str = field(default='', metadata={'description': 'session metadata: robot id'})
    protocol: str = field(default='', metadata={'description': 'session metadata: protocol'})
    mode: str = field(default='', metadata={'description': 'session metadata: therapy mode'})
    subject_id: str = field(default='', metadata={
        'description': 'session metadata: pseudonymous subject id (never a name)'})
    parameters: str = field(default='{}', metadata={
        'description': 'session metadata: parameters as a JSON object'})

    def __post_init__(self) -> None:
        if not self.output:
            raise ValueError('parameter output (the bag directory to create) is required')
        if not self.topics or not all(self.topics):
            raise ValueError('topics must name at least one topic or pattern')
        try:
            Compression(self.compression)
        except ValueError:
            raise ValueError(f'compression {self.compression!r} is not one of zstd, lz4, '
                             'none') from None
        try:
            params = json.loads(self.parameters)
        except json.JSONDecodeError as exc:
            raise ValueError(f'parameters is not valid JSON: {exc}') from None
        if not isinstance(params, dict):
            raise ValueError('parameters must be a JSON object')
        if self.subject_id:   # it goes into the bag's metadata: a pseudonym only
            check_pseudonym(self.subject_id)


def message_class(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (import of ``pkg.msg``)."""
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise ValueError(f'{msgtype!r} is not a message type pkg/msg/Type')
    module = importlib.import_module(f'{parts[0]}.msg')
    return getattr(module, parts[2])


def _duration(ns: int) -> dict[str, int]:
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """A QoS profile as rosbag2 (metadata version 9) stores it."""
    return {
        'history': qos.history.name.lower(),
        'depth': int(qos.depth),
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': _duration(qos.deadline.nanoseconds),
        'lifespan': _duration(qos.lifespan.nanoseconds),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(qos.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def request_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """A subscription QoS that matches every publisher and gets latched samples if it can."""
    reliable = bool(offered) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RecorderNode(Node):
    """Thin shell: graph discovery + raw subscriptions -> BagWriter."""

    def __init__(self) -> None:
        super().__init__('recorder')
        self.config = declare_config(self, RecorderConfig)
        cfg = self.config
        metadata = {'robot': cfg.robot, 'protocol': cfg.protocol, 'mode': cfg.mode,
                    'subject_id': cfg.subject_id, 'parameters': cfg.parameters}
        try:
            self.writer: BagWriter | None = BagWriter(
                cfg.output, compression=cfg.compression, chunk_size=cfg.chunk_size,
                chunk_max_duration_s=cfg.chunk_max_duration, metadata=metadata,
                fsync=cfg.fsync, metadata_interval_s=cfg.metadata_interval)
        except BagError as exc:
            raise StartupError(str(exc)) from None
        self._closed_writer: BagWriter | None = None
        self.bag_path = self.writer.path
        ns = self.get_namespace()
        prefix = '/' if ns == '/' else ns + '/'
        self._patterns = [t if t.startswith('/') else prefix + t for t in cfg.topics]
        self._subs: dict[str, Any] = {}
        self._refused: set[str] = set()
        self._error_reported = False
        self.pub_status = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                                contract.status_qos())
        # Private names: trajectory_node offers a Trigger `stop` too. Every server of a name
        # takes the request and the client keeps the first answer, so a shared `/stop` could
        # answer before this node had closed the bag (issue #6: a truncated last record).
        self.create_service(Trigger, '~/split', self._on_split)
        self.create_service(Trigger, '~/stop', self._on_stop)
        # Lock-step flow control: how far the recording of robot_state has got.
        self._progress = ProgressReporter(self)
        self._state_topic = prefix + contract.ROBOT_STATE
        self._discovery = self.create_timer(cfg.discovery_period, self._discover)
        self._ticker = self.create_timer(min(0.05, cfg.chunk_max_duration / 4), self._tick)
        self._status = self.create_timer(cfg.status_period, self._publish_status)
        self._discover()
        self.get_logger().info(f'recording {", ".join(self._patterns)} to {self.bag_path}')

    # -- topics ----------------------------------------------------------------------------

    def _wanted(self, topic: str) -> bool:
        if topic in self._patterns:
            return True          # named exactly: recorded even if infrastructure or hidden
        if topic in EXCLUDED or '/_' in topic:
            return False
        return any(fnmatch.fnmatchcase(topic, p) for p in self._patterns)

    def _discover(self) -> None:
        writer = self.writer
        if writer is None:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._refused or not self._wanted(topic):
                continue
            if len(types) != 1:
                self._refuse(topic, f'has {len(types)} types {types}; not recorded')
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue        # only subscribers so far; the publishers' QoS is unknown
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
                writer.add_topic(topic, msgtype,
                                 format_qos_profiles(qos_to_dict(i.qos_profile) for i in infos))
            except (ImportError, AttributeError, ValueError) as exc:
                self._refuse(topic, f'cannot be recorded: {exc}')
                continue
            qos = request_qos([i.qos_profile for i in infos], self.config.queue_depth)
            # No message_lost event callback: with rclpy's EventsExecutor (Jazzy wheels) a
            # stream of those events under overload stalled the node for minutes
            # (bench/recorder.py, 6 x 1 kHz at load 30). Loss before the subscription shows
            # as published > received in the bench and in the session runner's counts.
            self._subs[topic] = self.create_subscription(
                cls, topic, self._callback(topic), qos, raw=True)
            self.get_logger().info(f'recording {topic} [{msgtype}]')

    def _refuse(self, topic: str, why: str) -> None:
        self._refused.add(topic)
        self.get_logger().warning(f'{topic} {why}')

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            self._on_message(topic, data)
        return on_message

    def _on_message(self, topic: str, data: bytes) -> None:
        writer = self.writer
        if writer is not None:
            writer.write(topic, time.time_ns(), data)
            if topic == self._state_topic and data[:2] == b'\x00\x01':
                # Little-endian CDR: the header stamp (int32 sec, uint32 nanosec) comes first.
                sec, nsec = struct.unpack_from('<iI', data, 4)
                self._progress.processed(sec * 1_000_000_000 + nsec)
            self._check_error(writer)

    def _check_error(self, writer: BagWriter) -> None:
        """A write error (a full disk): logged and published at once, so the supervisor
        ends the session (rehab_control.core.monitor SessionMonitor.recorder)."""
        if writer.error is not None and not self._error_reported:
            self._error_reported = True
            self.get_logger().error(writer.error)
            self._publish_status()

    def _tick(self) -> None:
        if self.writer is not None:
            self.writer.tick(time.time_ns())
            self._check_error(self.writer)

    # -- status and services ---------------------------------------------------------------

    def counts_text(self) -> str:
        writer = self.writer_for_counts
        if writer is None:
            return 'no bag'
        counts = writer.counts()
        parts = [f'{t}: received {c.received}, written {c.written}, dropped {c.dropped}'
                 for t, c in sorted(counts.items())]
        total_r = sum(c.received for c in counts.values())
        total_w = sum(c.written for c in counts.values())
        total_d = sum(c.dropped for c in counts.values())
        parts.append(f'total: received {total_r}, written {total_w}, dropped {total_d}')
        return '; '.join(parts)

    @property
    def writer_for_counts(self) -> BagWriter | None:
        return self.writer if self.writer is not None else self._closed_writer

    def _publish_status(self) -> None:
        writer = self.writer_for_counts
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: recorder',
                                  hardware_id=str(self.bag_path))
        if writer is None:
            return
        counts = writer.counts()
        if writer.error:
            status.level, status.message = DiagnosticStatus.ERROR, writer.error
        elif self.writer is None:
            status.level, status.message = DiagnosticStatus.OK, 'stopped, bag closed'
        elif any(c.dropped for c in counts.values()):
            status.level, status.message = DiagnosticStatus.WARN, 'messages dropped'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'recording'
        values = [KeyValue(key='file', value=str(writer.current_file)),
                  KeyValue(key='chunks_written', value=str(writer.chunks_written))]
        for topic, c in sorted(counts.items()):
            values += [KeyValue(key=f'{topic}/received', value=str(c.received)),
                       KeyValue(key=f'{topic}/written', value=str(c.written)),
                       KeyValue(key=f'{topic}/dropped', value=str(c.dropped))]
        status.values = values
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_status.publish(msg)

    def _on_split(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.writer is None:
            res.success, res.message = False, 'not recording (stopped)'
            return res
        try:
            path = self.writer.split()
        except BagError as exc:
            res.success, res.message = False, str(exc)
            return res
        res.success, res.message = True, f'continuing in {path}'
        self.get_logger().info(res.message)
        return res

    def _on_stop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.writer is None:
            res.success, res.message = False, f'already stopped; {self.counts_text()}'
            return res
        self.close()
        res.success = self._closed_writer is not None and self._closed_writer.error is None
        res.message = f'closed {self.bag_path}: {self.counts_text()}'
        return res

    def close(self) -> None:
        """Close the bag (idempotent), stop subscribing and log the counts."""
        writer = self.writer
        if writer is None:
            return
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs.clear()
        writer.close()
        self._closed_writer = writer
        self.writer = None
        self._discovery.cancel()
        self._ticker.cancel()
        self.get_logger().info(f'bag {self.bag_path} closed: {self.counts_text()}')
        if writer.error:
            self.get_logger().error(writer.error)


def _shutdown(node: Node) -> None:
    if isinstance(node, RecorderNode):
        node.close()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, args, on_shutdown=_shutdown)


if __name__ == '__main__':
    sys.exit(main())
