"""metrics_node: the session's metrics, live, from the same SessionAnalyzer as rehab-analyze.

Subscribes ``robot_state``, ``target``, ``notes``, ``supervisor/state``,
``controller/status`` and ``effort_command`` (the command's quality per joint); every
message goes to :class:`SessionAnalyzer` with the node clock's time (sim time under
``use_sim_time``), which only uses it for messages without a stamp.

Publishes ``metrics`` (rehab_interfaces/Metrics): scope PERIODIC every ``period`` seconds
of the node clock, TRIAL / CYCLE / NOTE when the analyzer completes one; ``note_result``
(rehab_interfaces/NoteResult) for every judged note. Service ``summary``
(rehab_interfaces/Summary): the JSON of the whole session as the offline analysis of the
same data would give it, plus the SESSION-scope metrics.

Parameters: the fields of :class:`AnalyzerConfig` and of :class:`JudgeConfig` (prefixed
``note_``), and ``period`` (s). Malformed messages are rejected and counted by the analyzer
(their count is in the summary's ``input`` section and logged, throttled).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rehab_interfaces.msg import (
    ControllerStatus,
    EffortCommand,
    Metrics,
    NoteArray,
    NoteResult,
    RobotState,
    SessionState,
    Target,
)
from rehab_interfaces.srv import Summary
from rehab_metrics import convert
from rehab_metrics.core.notes_judge import JudgeConfig
from rehab_metrics.core.session import AnalyzerConfig, Record, Scope, SessionAnalyzer
from rehab_metrics.errors import MetricInputError
from rehab_metrics.live_decode import LiveBatch
from rehab_sim import contract
from rehab_sim.ros_util import ProgressReporter, StartupError, declare_config, run_node

#: Subscription depth of the per-tick topics: a 1 kHz stream may burst while a service runs.
DEPTH = 1000
#: A batch of raw messages is analysed once it holds this many messages...
FLUSH_MESSAGES = 100
#: ... or this long after the last batch (wall time, s).
FLUSH_PERIOD = 0.02


def _observer_qos() -> QoSProfile:
    """QoS of the per-tick topics as an observer: reliable and deep like
    ``contract.control_qos`` but without its liveliness lease, so that any publisher (a
    driver, a replayer, a tool) matches; the supervisor, not the metrics, watches liveliness.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class MetricsNode(Node):
    """Thin shell: messages -> SessionAnalyzer -> Metrics / NoteResult / Summary."""

    def __init__(self) -> None:
        super().__init__('metrics')
        try:
            config = declare_config(self, AnalyzerConfig)
            judge = declare_config(self, JudgeConfig, prefix='note_')
        except MetricInputError as exc:
            raise StartupError(f'{self.get_name()}: invalid configuration: {exc}') from exc
        period = float(self.declare_parameter('period', 1.0, ParameterDescriptor(
            description='summary period, s (read once at start)', read_only=True)).value)
        if not period > 0.0:
            raise StartupError(f'period must be > 0 s, got {period}')
        self.analyzer = SessionAnalyzer(config, judge)
        self._errors = 0
        self.pub_metrics = self.create_publisher(Metrics, contract.METRICS,
                                                 contract.status_qos(100))
        self.pub_notes = self.create_publisher(NoteResult, contract.NOTE_RESULT,
                                               contract.status_qos(100))
        subs: list[tuple[Any, str, Any]] = [
            (RobotState, contract.ROBOT_STATE, _observer_qos()),
            (Target, contract.TARGET, _observer_qos()),
            (NoteArray, contract.NOTES, contract.status_qos(100)),
            (SessionState, contract.SUPERVISOR_STATE, contract.latched_qos()),
            (ControllerStatus, contract.CONTROLLER_STATUS, contract.status_qos(DEPTH)),
            (EffortCommand, contract.EFFORT_COMMAND, _observer_qos()),
        ]
        # Raw subscriptions, decoded in batches (live_decode.py): no Python message object
        # per 1 kHz message; a batch goes to the analyzer every FLUSH_MESSAGES messages or
        # FLUSH_PERIOD of wall time, whichever comes first, in arrival order.
        self.batch = LiveBatch([t for _, t, _ in subs],
                               [f'{c.__module__.split(".")[0]}/msg/{c.__name__}'
                                for c, _, _ in subs])
        self._stamps: list[int] = []
        for i, (msg_type, topic, qos) in enumerate(subs):
            self.create_subscription(msg_type, topic, self._callback(i), qos, raw=True)
        self._progress = ProgressReporter(self)   # lock-step flow control
        self.create_service(Summary, 'summary', self._on_summary)
        self.create_timer(period, self._on_timer)
        self.create_timer(FLUSH_PERIOD, self.flush)
        self.get_logger().info('metrics node ready')

    def _callback(self, topic_id: int) -> Callable[[bytes], None]:
        state = topic_id == 0   # robot_state: its stamp is the progress of this observer

        def on_message(data: bytes) -> None:
            self.batch.add(topic_id, data)
            if state and data[:2] == b'\x00\x01':
                # Little-endian CDR: the header stamp (int32 sec, uint32 nanosec) comes first.
                sec, nsec = struct.unpack_from('<iI', data, 4)
                self._stamps.append(sec * 1_000_000_000 + nsec)
            if len(self.batch) >= FLUSH_MESSAGES:
                self.flush()
        return on_message

    def flush(self) -> None:
        """Decode and analyse what has arrived, publish what it completes."""
        if not len(self.batch):
            return
        analyzer = self.analyzer
        rejected = sum(analyzer.rejected.values())
        try:
            records = analyzer.feed_parsed(self.batch.take())
        except Exception as exc:  # noqa: BLE001 - one bad batch must not end the node
            self._errors += 1
            self.get_logger().error(f'analysis failed: {exc}', throttle_duration_sec=5.0)
            records = []
        for error in self.batch.errors():
            self.get_logger().warning(error, throttle_duration_sec=5.0)
        if sum(analyzer.rejected.values()) > rejected:
            self.get_logger().warning(
                f'rejected malformed message(s): {analyzer.reject_examples[-1]} '
                f'(total {sum(analyzer.rejected.values())})', throttle_duration_sec=5.0)
        self._publish(records)
        for stamp in self._stamps:
            self._progress.processed(stamp)
        self._stamps = []

    def _publish(self, records: list[Record]) -> None:
        for rec in records:
            self.pub_metrics.publish(convert.record_to_metrics(rec))
            if rec.scope is Scope.NOTE and rec.note is not None:
                self.pub_notes.publish(convert.outcome_to_note_result(rec.note))

    def _on_timer(self) -> None:
        self.flush()
        if self.analyzer.finished or not self.analyzer.names:
            return
        self.pub_metrics.publish(convert.record_to_metrics(self.analyzer.snapshot()))

    def _on_summary(self, request: Summary.Request, response: Summary.Response
                    ) -> Summary.Response:
        self.flush()
        try:
            summary = self.analyzer.summary()
        except Exception as exc:  # noqa: BLE001 - answer with the reason instead of dying
            response.success = False
            response.message = f'summary failed: {exc}'
            return response
        session = summary['session']
        names = list(session['metrics'])
        response.metrics = convert.record_to_metrics(Record(
            Scope.SESSION, 0, float(summary['time']['last'] or 0.0), tuple(names),
            tuple(float('nan') if session['metrics'][n] is None else session['metrics'][n]
                  for n in names),
            tuple(session['units'][n] for n in names)))
        response.json = json.dumps(summary, allow_nan=False)
        response.success = True
        response.message = (f'{len(summary["trials"])} trial(s), {len(summary["notes"])} '
                            f'note(s), {sum(summary["input"]["rejected"].values())} rejected')
        return response

def main(args: list[str] | None = None) -> int:
    return run_node(MetricsNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
