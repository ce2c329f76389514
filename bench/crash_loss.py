#!/usr/bin/env python3
"""Crash loss of recorder_node: SIGKILL it at random points while topics flow at 1 kHz.

Each trial starts ``recorder_node`` (default parameters: zstd chunks closed at 1 MiB or
``chunk_max_duration`` 0.2 s, fsync per chunk) on a private ROS domain, publishes
pre-serialized session messages (robot_state, target, effort_command of an elbow session)
at ``--rate`` Hz from this process, and after a random 1.5-4 s of recording sends SIGKILL
to the recorder's process group, as a crash would. Publishing stops right after the kill.
Then the bag is read back with ``BagReader`` (which falls back to streaming recovery on the
truncated MCAP) and

    data lost (ms) = kill time - log time of the last message read back

both on the system clock (the recorder stamps log times with its receive time). Reported:
median and max over the trials, beside the target (max <= 250 ms), the messages read back
vs published before the kill (also as ms of data: (published - read back) / topics /
rate, which adds what was still queued in DDS), and whether every bag could be opened.

Usage: .venv/bin/python bench/crash_loss.py [--trials 10] [--rate 1000] [--quick]
       [--json PATH]
"""

from __future__ import annotations

import argparse
import random
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import ROOT, Output, percentile, sleep_until  # noqa: E402

sys.path.insert(0, str(ROOT))

TOPICS = ('robot_state', 'target', 'effort_command')


def trial(index: int, rate: float, work: Path, rng: random.Random) -> dict[str, Any]:
    from rclpy.serialization import serialize_message

    from rehab_metrics.core.bag import BagReader
    from rehab_sim import contract
    from tests.support.ros_harness import DomainLease, Graph, RosClient

    sys.path.insert(0, str(ROOT / 'bench'))
    from recorder import sample  # the soak benchmark's realistic elbow messages

    lease = DomainLease()
    graph = Graph(lease.domain_id, work)
    ros = RosClient(lease.domain_id, name='crash_publisher')
    out = work / f'bag_{index}'
    try:
        proc = graph.start('recorder_node', name='recorder', namespace='/bench',
                           params={'output': str(out), 'topics': list(TOPICS),
                                   'discovery_period': 0.2})
        pubs, payloads = [], []
        for topic in TOPICS:
            cls, _ = sample(topic, 0)
            pubs.append(ros.node.create_publisher(cls, f'/bench/{topic}',
                                                  contract.control_qos()))
            payloads.append([serialize_message(sample(topic, k)[1]) for k in range(100)])
        ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 60.0,
                       'the recorder to subscribe')
        run_for = rng.uniform(1.5, 4.0)
        period = 1.0 / rate
        t0 = time.monotonic()
        k = 0
        while True:
            deadline = t0 + k * period
            sleep_until(deadline)
            for pub, data in zip(pubs, payloads, strict=True):
                pub.publish(data[k % 100])
            k += 1
            if time.monotonic() - t0 >= run_for:
                kill_ns = time.time_ns()
                proc.signal(signal.SIGKILL)
                break
        proc.popen.wait(10)
        published = k * len(TOPICS)
        try:
            reader = BagReader(out)
            last = 0
            n = 0
            for raw in reader.raw_messages():
                n += 1
                last = max(last, raw.log_time_ns)
            opened, truncated = True, bool(reader.report.truncated)
        except Exception as exc:  # noqa: BLE001 - an unreadable bag is a result, not a crash
            print(f'trial {index}: bag not readable: {exc}', flush=True)
            opened, truncated, n, last = False, True, 0, 0
        lost_ms = (kill_ns - last) / 1e6 if last else run_for * 1e3
        # The same loss counted in messages: published before the kill but not in the bag
        # (also counts what was still queued in DDS / not yet taken by the recorder).
        by_count_ms = (published - n) / len(TOPICS) / rate * 1e3
        return {'trial': index, 'recorded_s': round(run_for, 3), 'published': published,
                'read_back': n, 'lost_ms': round(lost_ms, 2),
                'lost_by_count_ms': round(by_count_ms, 2), 'opened': opened,
                'truncated': truncated}
    finally:
        graph.stop_all()
        ros.close()
        lease.release()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=10)
    ap.add_argument('--rate', type=float, default=1000.0, help='Hz per topic')
    ap.add_argument('--seed', type=int, default=8)
    ap.add_argument('--quick', action='store_true', help='3 trials')
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args()
    if args.quick:
        args.trials = min(args.trials, 3)
    out = Output('crash_loss', args.quick)
    rng = random.Random(args.seed)
    trials = []
    with tempfile.TemporaryDirectory(prefix='rehab-bench-crash-') as tmp:
        for i in range(args.trials):
            t = trial(i, args.rate, Path(tmp), rng)
            trials.append(t)
            print(f"trial {i}: killed after {t['recorded_s']} s, read back {t['read_back']}"
                  f"/{t['published']} messages, lost {t['lost_ms']} ms"
                  f"{' (truncated MCAP recovered)' if t['truncated'] else ''}", flush=True)
    lost = [t['lost_ms'] for t in trials]
    out.add('crash loss median', percentile(lost, 50), 'ms')
    out.add('crash loss max', max(lost, default=float('nan')), 'ms', target='<= 250')
    out.add('crash loss by count max (published, not in the bag)',
            max((t['lost_by_count_ms'] for t in trials), default=float('nan')), 'ms')
    out.add('crash: bags readable after SIGKILL', sum(t['opened'] for t in trials) / max(
        1, len(trials)), 'fraction', target='>= 1')
    out.details['trials'] = trials
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
