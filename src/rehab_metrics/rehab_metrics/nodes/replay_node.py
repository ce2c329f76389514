"""replay_node: republish a recorded bag at its original timing, with /clock from the bag.

Reads the bag with :class:`rehab_metrics.core.bag.BagReader` and publishes each message's
recorded CDR bytes on its recorded topic and type (``publish(bytes)``), with the QoS its
publishers offered when it was recorded (reliability, durability; depth at least 100). A
message logged ``dt`` after the replay's start point is published ``dt / rate`` after it.

``/clock`` (rosgraph_msgs/Clock) carries the bag time at ``clock_rate`` Hz while playing
(nodes run with ``use_sim_time`` follow the bag); a ``/clock`` topic recorded in the bag is
not replayed when ``publish_clock`` is on, so that there is one clock.

Services, private to the node (``/replay/pause``; the supervisor owns the global ``pause``):
``~/pause`` (std_srvs/SetBool: true pauses, false resumes), ``~/seek``
(rehab_interfaces/Seek: jump to ``time`` s from the start of the bag). At the end: exit
(``at_end:=exit``, exit code 0), stay idle (``idle``), or start over (``loop:=true``).
Parameters: ``bag``, ``rate``, ``loop``, ``topics`` (patterns; default all), ``start_offset``
(s), ``start_paused``, ``wait_for_subscribers`` (s), ``publish_clock``, ``clock_rate``,
``at_end``, ``live_check`` (s), ``into_live_graph``.

Replay refuses to start (exit 2) when another node on the domain publishes a replayed
``robot_state``, ``supervisor/state``, ``effort_command`` or ``target``: a live graph,
whose controller and driver would take the recorded states and commands. Replay on a
domain of its own, or set ``into_live_graph:=true``.
"""

from __future__ import annotations

import fnmatch
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from rehab_interfaces.srv import Seek
from rehab_metrics.core.bag import BagError, BagReader, parse_qos_profiles
from rehab_metrics.nodes.recorder_node import message_class
from rehab_sim import contract
from rehab_sim.ros_util import StartupError, declare_config, run_node

AT_END = ('exit', 'idle')
#: A publication later than this against the schedule is counted (and reported at the end).
LATE_NS = 5_000_000
#: Topics (last name) whose other publishers mean a live graph (replay refuses to join it).
_LIVE_TOPICS = frozenset({contract.ROBOT_STATE, contract.EFFORT_COMMAND, contract.TARGET})


@dataclass(frozen=True)
class ReplayConfig:
    """Parameters of replay_node."""

    bag: str = field(default='', metadata={'description': 'bag directory or .mcap file'})
    rate: float = field(default=1.0, metadata={
        'description': 'playback speed factor', 'unit': '1', 'range': (0.01, 100.0)})
    loop: bool = field(default=False, metadata={'description': 'start over at the end'})
    topics: tuple[str, ...] = field(default=('*',), metadata={
        'description': 'topics (fnmatch patterns on the recorded names) to replay'})
    start_offset: float = field(default=0.0, metadata={
        'description': 'start this long after the start of the bag', 'unit': 's',
        'range': (0.0, 1e7)})
    start_paused: bool = field(default=False, metadata={
        'description': 'wait for pause(false) before publishing'})
    publish_clock: bool = field(default=True, metadata={'description': 'publish /clock'})
    clock_rate: float = field(default=100.0, metadata={
        'description': 'rate of /clock while playing', 'unit': 'Hz', 'range': (1.0, 10000.0)})
    wait_for_subscribers: float = field(default=0.0, metadata={
        'description': 'before playing, wait up to this long until every replayed topic has '
                       'a matched subscriber', 'unit': 's', 'range': (0.0, 3600.0)})
    at_end: str = field(default='exit', metadata={
        'description': 'at the end of the bag (without loop): exit or idle'})
    live_check: float = field(default=1.0, metadata={
        'description': 'at start, look this long for a live graph on this domain (another '
                       'publisher of a replayed control or state topic)', 'unit': 's',
        'range': (0.0, 60.0)})
    into_live_graph: bool = field(default=False, metadata={
        'description': 'replay even into a live graph (its controller and driver would get '
                       'the recorded states and commands); refused otherwise'})

    def __post_init__(self) -> None:
        if not self.bag:
            raise ValueError('parameter bag (the bag directory or .mcap file) is required')
        if self.at_end not in AT_END:
            raise ValueError(f'at_end {self.at_end!r} is not one of {", ".join(AT_END)}')


def _duration(value: Any) -> Duration | None:
    """A recorded {sec, nsec} as a Duration; None for 'unspecified' (0) or infinite."""
    if not isinstance(value, dict):
        return None
    ns = int(value.get('sec', 0)) * 1_000_000_000 + int(value.get('nsec', 0))
    if ns <= 0 or ns >= 2**63 - 1:
        return None
    return Duration(nanoseconds=ns)


def replay_qos(offered_yaml: str) -> QoSProfile:
    """The QoS to republish with: what the recorded publishers offered (reliability,
    durability, liveliness, deadline, lifespan of the first; reliable only if all were),
    depth at least 100, so that the subscribers of a live session match the replay."""
    profiles = parse_qos_profiles(offered_yaml)
    reliable = all(str(p.get('reliability', 'reliable')) == 'reliable' for p in profiles)
    latched = bool(profiles) and all(
        str(p.get('durability', '')) == 'transient_local' for p in profiles)
    depth = max([int(p.get('depth', 10) or 10) for p in profiles] + [100])
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    if profiles:
        first = profiles[0]
        liveliness = str(first.get('liveliness', '')).upper()
        if liveliness in ('AUTOMATIC', 'MANUAL_BY_TOPIC'):
            qos.liveliness = LivelinessPolicy[liveliness]
        for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            duration = _duration(first.get(name))
            if duration is not None:
                setattr(qos, name, duration)
    return qos


class ReplayNode(Node):
    """Thin shell: BagReader.raw_messages -> paced publish(bytes) on a player thread."""

    def __init__(self) -> None:
        super().__init__('replay')
        self.config = declare_config(self, ReplayConfig)
        cfg = self.config
        try:
            self.reader = BagReader(cfg.bag)
        except BagError as exc:
            raise StartupError(str(exc)) from None
        for note in self.reader.report.errors:
            self.get_logger().warning(note)
        self._pubs: dict[str, Any] = {}
        for topic, msgtype in sorted(self.reader.topics.items()):
            if not any(fnmatch.fnmatchcase(topic, p) for p in cfg.topics):
                continue
            if cfg.publish_clock and topic == contract.CLOCK:
                continue
            try:
                cls = message_class(msgtype)
                qos = replay_qos(self.reader.offered_qos.get(topic, ''))
            except (ImportError, AttributeError, ValueError) as exc:
                self.get_logger().warning(f'{topic} [{msgtype}] not replayed: {exc}')
                continue
            self._pubs[topic] = self.create_publisher(cls, topic, qos)
        if not self._pubs:
            raise StartupError(f'{cfg.bag}: no topic to replay (topics={list(cfg.topics)})')
        if not cfg.into_live_graph:
            self._refuse_a_live_graph(cfg.live_check)
        self._clock_pub = (self.create_publisher(Clock, contract.CLOCK, contract.clock_qos())
                           if cfg.publish_clock else None)
        self._cond = threading.Condition()
        self._paused = cfg.start_paused
        self._seek_ns: int | None = None
        self._stopping = False
        self.published = 0
        self.late_max_ns = 0
        self.late_count = 0
        self.create_service(SetBool, '~/pause', self._on_pause)
        self.create_service(Seek, '~/seek', self._on_seek)
        self._thread = threading.Thread(target=self._play, name='replay', daemon=True)
        self._thread.start()
        span = (self.reader.end_ns - self.reader.start_ns) * 1e-9
        self.get_logger().info(
            f'replaying {len(self._pubs)} topics of {cfg.bag} ({span:.1f} s) at rate '
            f'{cfg.rate}' + (' (paused)' if self._paused else ''))

    def _refuse_a_live_graph(self, look_s: float) -> None:
        """StartupError when another node publishes one of the replayed control or state
        topics: the recorded states and commands would reach a live controller and driver
        (issue 15). Graph queries need no spinning; discovery takes up to ``look_s``."""
        watched = [t for t in self._pubs if t.rsplit('/', 1)[-1] in _LIVE_TOPICS
                   or t.endswith('/' + contract.SUPERVISOR_STATE)]
        deadline = time.monotonic() + look_s
        while watched:
            live = [t for t in watched if self.count_publishers(t) > 1]   # 1: our own
            if live:
                raise StartupError(
                    f'a live graph is on this ROS domain: other nodes publish '
                    f'{", ".join(live)}; replaying {self.config.bag} into it would hand its '
                    f'controller and driver the recorded states and commands. Use another '
                    f'ROS_DOMAIN_ID, or into_live_graph:=true if that is meant')
            if time.monotonic() >= deadline:
                return
            time.sleep(0.05)

    # -- services --------------------------------------------------------------------------

    def _on_pause(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        with self._cond:
            self._paused = bool(req.data)
            self._cond.notify_all()
        res.success, res.message = True, 'paused' if req.data else 'playing'
        return res

    def _on_seek(self, req: Seek.Request, res: Seek.Response) -> Seek.Response:
        span = (self.reader.end_ns - self.reader.start_ns) * 1e-9
        if not 0.0 <= req.time <= span:
            res.success, res.message = False, f'time {req.time} s is outside 0 .. {span:.3f} s'
            return res
        with self._cond:
            self._seek_ns = self.reader.start_ns + int(req.time * 1e9)
            self._cond.notify_all()
        res.success, res.message = True, f'seeking to {req.time:.3f} s'
        return res

    # -- player thread ---------------------------------------------------------------------

    def _publish_clock(self, bag_ns: int) -> None:
        if self._clock_pub is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(bag_ns, 1_000_000_000)
            self._clock_pub.publish(msg)

    def _wait_until(self, due_bag_ns: int, anchor: list[int]) -> str:
        """Sleep until bag time ``due_bag_ns`` (anchor = [wall_ns, bag_ns]), publishing
        /clock; returns 'go', 'seek' or 'stop'. Pausing shifts the anchor."""
        rate = self.config.rate
        clock_period_ns = int(1e9 / self.config.clock_rate)
        while True:
            with self._cond:
                if self._stopping:
                    return 'stop'
                if self._seek_ns is not None:
                    return 'seek'
                if self._paused:
                    paused_bag = anchor[1] + int((time.monotonic_ns() - anchor[0]) * rate)
                    paused_bag = min(paused_bag, due_bag_ns)
                    while self._paused and not self._stopping and self._seek_ns is None:
                        self._cond.wait(0.1)
                    anchor[0], anchor[1] = time.monotonic_ns(), paused_bag
                    continue
                now = time.monotonic_ns()
                bag_now = anchor[1] + int((now - anchor[0]) * rate)
                if bag_now >= due_bag_ns:
                    return 'go'
                if now - anchor[2] >= clock_period_ns:
                    anchor[2] = now
                    self._publish_clock(bag_now)
                left_s = (due_bag_ns - bag_now) / rate * 1e-9
                # Sleep to just before the deadline, then poll: the kernel wakes us late.
                wait = min(left_s - 0.0003, clock_period_ns * 1e-9)
                if wait > 0.0:
                    self._cond.wait(wait)

    def _wait_for_subscribers(self) -> None:
        """Volatile samples published before a subscriber has matched are lost to it:
        wait (bounded) until every replayed topic's publisher has matched one."""
        limit = self.config.wait_for_subscribers
        if limit <= 0.0:
            return
        deadline = time.monotonic() + limit
        while True:
            missing = [t for t, p in self._pubs.items() if p.get_subscription_count() == 0]
            if not missing:
                return
            with self._cond:
                if self._stopping:
                    return
                if time.monotonic() >= deadline:
                    self.get_logger().warning(
                        f'no subscriber after {limit} s on {", ".join(missing)}; playing')
                    return
                self._cond.wait(0.05)

    def _play_from(self, start: int, topics: list[str]) -> str:
        """Publish from bag time ``start`` to the end; returns 'end', 'seek' or 'stop'."""
        now = time.monotonic_ns()
        anchor = [now, start, now]
        self._publish_clock(start)
        for m in self.reader.raw_messages(topics, start_ns=start):
            outcome = self._wait_until(m.log_time_ns, anchor)
            if outcome != 'go':
                return outcome
            self._pubs[m.topic].publish(m.data)
            self.published += 1
            # Lateness in wall time against the schedule (the schedule never drifts: it is
            # anchored, so a late message does not delay the next ones).
            late_ns = (time.monotonic_ns() - anchor[0]
                       - (m.log_time_ns - anchor[1]) / self.config.rate)
            self.late_max_ns = max(self.late_max_ns, int(late_ns))
            if late_ns > LATE_NS:
                self.late_count += 1
        return 'end'

    def _play(self) -> None:
        cfg = self.config
        first = self.reader.start_ns + int(cfg.start_offset * 1e9)
        start = first
        topics = sorted(self._pubs)
        try:
            self._wait_for_subscribers()
            while True:
                with self._cond:
                    if self._seek_ns is not None:
                        start, self._seek_ns = self._seek_ns, None
                outcome = self._play_from(start, topics)
                if outcome == 'stop':
                    return
                if outcome == 'seek':
                    continue
                start = first
                if cfg.loop:
                    continue
                self.get_logger().info(
                    f'end of bag: {self.published} messages published; max lateness '
                    f'{self.late_max_ns * 1e-6:.1f} ms, {self.late_count} messages more than '
                    f'{LATE_NS * 1e-6:.0f} ms late')
                if cfg.at_end == 'exit':
                    rclpy.try_shutdown(context=self.context)
                    return
                with self._cond:      # idle until a seek starts playing again
                    while not self._stopping and self._seek_ns is None:
                        self._cond.wait(0.5)
                    if self._stopping:
                        return
        except Exception as exc:  # noqa: BLE001 - report and end, never a silent thread death
            self.get_logger().error(f'replay failed: {exc}')
            rclpy.try_shutdown(context=self.context)

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._thread.join(timeout=2.0)


def _shutdown(node: Node) -> None:
    if isinstance(node, ReplayNode):
        node.stop()


def main(args: list[str] | None = None) -> int:
    return run_node(ReplayNode, args, on_shutdown=_shutdown)


if __name__ == '__main__':
    sys.exit(main())
