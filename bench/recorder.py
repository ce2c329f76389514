"""Recorder soak benchmark: K topics at R Hz into recorder_node, published vs written.

For each topic count (default 3 and 6) this starts ``recorder_node`` as its own process on a
private ROS domain, publishes pre-serialized messages of the session's real types from this
process at ``--rate`` Hz per topic for ``--duration`` s (paced loop), then asks the recorder
to stop and compares:

- published vs received vs written (the recorder's own counts, from its ``stop`` answer or,
  when it is too starved to answer, from its close log after SIGINT);
- the recorder's CPU share of one core while recording (utime + stime from /proc);
- bytes per message on disk (MCAP files / messages written);
- beside it, the limit: the same bytes through ``BagWriter`` in one process, no DDS
  (microseconds per message, and the CPU share that would take at the same rate).

Usage::

    .venv/bin/python bench/recorder.py                  # 3 and 6 topics, 60 s each
    .venv/bin/python bench/recorder.py --duration 600   # the 10-minute soak
    .venv/bin/python bench/recorder.py --topics 3 --duration 10 --json out.json
    .venv/bin/python bench/recorder.py --quick          # 3 and 6 topics, 10 s each

With ``--json`` the rows (bench/common shape) per topic count are: messages lost
(published - written, target 0), messages published, the recorder's CPU share beside the
writer-alone share at the same rate (target <= 25 % of a core) and bytes per message on disk
beside the writer alone.

Runs on the loopback interface only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from rehab_interfaces.msg import ControllerStatus, EffortCommand, RobotState, Target  # noqa: E402
from rehab_metrics.core.bag import BagWriter  # noqa: E402
from rehab_sim import contract  # noqa: E402
from tests.support.ros_harness import DomainLease, Graph, RosClient  # noqa: E402

sys.path.insert(0, str(ROOT / 'bench'))
from common import Output, sleep_until  # noqa: E402

CLK_TCK = os.sysconf('SC_CLK_TCK')


def sample(topic: str, k: int) -> tuple[Any, Any]:
    """(message class, message) of one tick of a 1-joint elbow session on ``topic``."""
    if topic == contract.ROBOT_STATE:
        return RobotState, RobotState(tick=k, robot='elbow', name=['elbow'],
                                      position=[0.001 * k], velocity=[0.1], effort=[0.5],
                                      interaction=[0.2], patient_effort=[0.1],
                                      disturbance=[0.0])
    if topic == contract.TARGET:
        return Target, Target(name=['elbow'], position=[0.5], velocity=[0.0],
                              acceleration=[0.0], active=True, progress=0.5, kind='sinusoid')
    if topic == contract.EFFORT_COMMAND:
        return EffortCommand, EffortCommand(tick=k, name=['elbow'], effort=[0.4],
                                            controller='rbf_aan')
    if topic == contract.JOINT_STATES:
        return JointState, JointState(name=['elbow'], position=[0.5], velocity=[0.1],
                                      effort=[0.5])
    if topic == contract.CONTROLLER_STATUS:
        return ControllerStatus, ControllerStatus(
            tick=k, controller='rbf_aan', name=['elbow'], error=[0.01], reference=[0.5],
            assistance_effort=[0.2], parameter_name=['I_hat', 'B_hat'],
            parameter_value=[0.1, 0.2])
    return WrenchStamped, WrenchStamped()


TOPICS = [contract.ROBOT_STATE, contract.TARGET, contract.EFFORT_COMMAND,
          contract.JOINT_STATES, contract.CONTROLLER_STATUS, contract.INTERACTION_WRENCH]


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK      # utime + stime


def run_dds(n_topics: int, rate: float, duration: float, work: Path,
            compression: str, depth: int) -> dict[str, Any]:
    topics = TOPICS[:n_topics]
    lease = DomainLease()
    graph = Graph(lease.domain_id, work)
    ros = RosClient(lease.domain_id, name='bench_publisher')
    try:
        out = work / f'bag_{n_topics}'
        proc = graph.start('recorder_node', name='recorder', namespace='/bench',
                           params={'output': str(out), 'topics': topics,
                                   'compression': compression, 'discovery_period': 0.2})
        pubs = []
        payloads = []
        for topic in topics:
            cls, _ = sample(topic, 0)
            pubs.append(ros.node.create_publisher(cls, f'/bench/{topic}',
                                                  contract.control_qos(depth)))
            # A rotating set of 100 distinct payloads per topic, serialized once.
            payloads.append([serialize_message(sample(topic, k)[1]) for k in range(100)])
        ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 60.0,
                       'the recorder to subscribe')
        status: list[DiagnosticArray] = ros.collector(DiagnosticArray, contract.DIAGNOSTICS)
        count = int(duration * rate)
        period = 1.0 / rate
        pid = proc.popen.pid
        cpu0, wall0 = cpu_seconds(pid), time.monotonic()
        own0 = time.process_time()
        bytes_sent = 0
        for k in range(count):
            deadline = wall0 + k * period
            sleep_until(deadline)
            for pub, data in zip(pubs, payloads, strict=True):
                msg = data[k % 100]
                pub.publish(msg)
                bytes_sent += len(msg)
        wall = time.monotonic() - wall0
        cpu = cpu_seconds(pid) - cpu0
        own = time.process_time() - own0

        def received_all() -> bool:
            for arr in status[-5:]:
                for st in arr.status:
                    values = {kv.key: kv.value for kv in st.values}
                    if all(values.get(f'/bench/{t}/received') == str(count) for t in topics):
                        return True
            return False
        try:
            ros.spin_until(received_all, 10.0, 'all messages received')
        except TimeoutError:
            pass                    # lost messages: the counts below say how many
        try:
            answer_text = ros.call(Trigger, '/bench/recorder/stop', timeout=120.0).message
        except TimeoutError:
            answer_text = ''        # starved of CPU: SIGINT closes the bag and logs the counts
        proc.stop(timeout=300.0)
        if not answer_text:
            closed = [line for line in proc.log().splitlines() if ' closed: ' in line]
            answer_text = closed[-1] if closed else ''
        counts = parse_counts(answer_text)
        files = sorted(out.glob('*.mcap'))
        size = sum(f.stat().st_size for f in files)
        written = sum(c['written'] for c in counts.values())
        return {
            'topics': n_topics, 'rate_hz': rate, 'duration_s': round(wall, 2),
            'published': count * n_topics,
            'received': sum(c['received'] for c in counts.values()),
            'written': written,
            'dropped': sum(c['dropped'] for c in counts.values()),
            'per_topic': counts,
            'recorder_cpu_share': round(cpu / wall, 4),
            'publisher_cpu_share': round(own / wall, 4),
            'bytes_per_message_on_disk': round(size / written, 1) if written else None,
            'bytes_per_message_cdr': round(bytes_sent / (count * n_topics), 1),
            'counts_from': 'stop service' if answer_text.startswith('closed') else 'close log',
            'publisher_depth': depth,
            'load_average_1min': os.getloadavg()[0],
        }
    finally:
        graph.stop_all()
        ros.close()
        lease.release()


def parse_counts(message: str) -> dict[str, dict[str, int]]:
    """'...closed <bag>: /t: received 1, written 1, dropped 0; ...' -> per-topic counts."""
    out: dict[str, dict[str, int]] = {}
    match = re.search(r'closed(?: [^:]*)?: (.*)', message)
    if not match:
        raise RuntimeError(f'no counts in the recorder answer / log: {message!r}')
    for part in match.group(1).split('; '):
        name, _, rest = part.partition(': ')
        if name == 'total' or not rest:
            continue
        values = {}
        for item in rest.split(', '):
            words = item.split()
            values[words[0]] = int(words[-1])       # 'received 5'
        out[name] = values
    return out


def run_limit(n_topics: int, rate: float, duration: float, work: Path,
              compression: str) -> dict[str, Any]:
    """The same messages straight into BagWriter: the recorder's cost without DDS/rclpy."""
    topics = TOPICS[:n_topics]
    payloads = [[serialize_message(sample(t, k)[1]) for k in range(100)] for t in topics]
    count = int(duration * rate)
    path = work / f'limit_{n_topics}'
    period_ns = int(1e9 / rate)
    writer = BagWriter(path, compression=compression)
    for topic in topics:
        writer.add_topic(f'/bench/{topic}', sample(topic, 0)[0].__module__.split('.')[0]
                         + '/msg/' + sample(topic, 0)[0].__name__)
    names = [f'/bench/{t}' for t in topics]
    t0 = time.perf_counter()
    c0 = time.process_time()
    for k in range(count):
        t = k * period_ns
        for name, data in zip(names, payloads, strict=True):
            writer.write(name, t, data[k % 100])
    writer.close()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    n = count * n_topics
    size = sum(f.stat().st_size for f in path.glob('*.mcap'))
    us = cpu / n * 1e6
    return {
        'topics': n_topics, 'messages': n, 'wall_s': round(wall, 3),
        'us_per_message': round(us, 2),
        'max_messages_per_s': round(n / cpu),
        'cpu_share_at_rate': round(us * 1e-6 * rate * n_topics, 4),
        'bytes_per_message_on_disk': round(size / n, 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--topics', type=int, nargs='+', default=[3, 6])
    parser.add_argument('--rate', type=float, default=1000.0, help='Hz per topic')
    parser.add_argument('--duration', type=float, default=60.0, help='s per run')
    parser.add_argument('--compression', default='zstd', choices=['zstd', 'lz4', 'none'])
    parser.add_argument('--publisher-depth', type=int, default=10,
                        help='history depth of the publishers (the contract default: 10); a '
                             'reliable publisher overwrites unacknowledged samples beyond it')
    parser.add_argument('--json', type=Path, help='also write the results here')
    parser.add_argument('--keep', action='store_true', help='keep the bags')
    parser.add_argument('--quick', action='store_true', help='10 s per topic count')
    args = parser.parse_args()
    if args.quick:
        args.duration = min(args.duration, 10.0)
    out = Output('recorder', args.quick)
    work = Path(tempfile.mkdtemp(prefix='rehab-bench-recorder-'))
    results = []
    try:
        for n in args.topics:
            dds = run_dds(n, args.rate, args.duration, work, args.compression,
                          args.publisher_depth)
            limit = run_limit(n, args.rate, args.duration, work, args.compression)
            results.append({'dds': dds, 'limit': limit})
            print(f'{n} topics x {args.rate:.0f} Hz, {dds["duration_s"]} s: published '
                  f'{dds["published"]}, received {dds["received"]}, written {dds["written"]}, '
                  f'dropped {dds["dropped"]}; recorder CPU {dds["recorder_cpu_share"]:.1%} of a '
                  f'core (publisher {dds["publisher_cpu_share"]:.1%}); '
                  f'{dds["bytes_per_message_on_disk"]} B/msg on disk '
                  f'({dds["bytes_per_message_cdr"]} B CDR); publisher depth '
                  f'{dds["publisher_depth"]}, load average {dds["load_average_1min"]:.1f}',
                  flush=True)
            print(f'   limit, BagWriter alone: {limit["us_per_message"]} us/msg, '
                  f'{limit["max_messages_per_s"]} msg/s max, '
                  f'{limit["cpu_share_at_rate"]:.1%} of a core at this rate, '
                  f'{limit["bytes_per_message_on_disk"]} B/msg', flush=True)
    finally:
        if args.keep:
            print(f'bags kept in {work}')
        else:
            shutil.rmtree(work, ignore_errors=True)
    for r in results:
        dds, limit = r['dds'], r['limit']
        label = f"recorder {dds['topics']} topics x {dds['rate_hz']:.0f} Hz"
        out.add(f'{label} lost (published - written)', dds['published'] - dds['written'],
                'messages', target='<= 0')
        out.add(f'{label} published', dds['published'], 'messages')
        out.add(f'{label} recorder CPU', dds['recorder_cpu_share'], 'core',
                limit=limit['cpu_share_at_rate'], target='<= 0.25')
        out.add(f'{label} bytes/message on disk', dds['bytes_per_message_on_disk'], 'B',
                limit=limit['bytes_per_message_on_disk'])
    out.details['runs'] = results
    if args.json:
        out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
