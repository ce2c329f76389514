#!/usr/bin/env python3
"""Offline analysis throughput: rehab-analyze beside a bare rosbags read of the same bag.

1. Writes a synthetic session bag with ``BagWriter`` (zstd, the recorder's defaults) from
   realistic elbow messages: ``robot_state``, ``target``, ``effort_command`` and
   ``controller/status`` at ``--rate`` Hz (a sinusoid tracked with a small error, stamps
   on the tick clock) and ``supervisor/state`` RUNNING at 10 Hz, for ``--minutes`` of
   session time (60 in the full run, 2 with ``--quick``).
2. Times ``rehab_metrics.cli.analyze.analyze_bag`` (what ``rehab-analyze`` runs:
   ``BagReader`` raw records of every topic, the analysis topics deserialized, fed to
   ``SessionAnalyzer``, summary) -> messages/s over all messages of the bag.
3. Times the limit: ``rosbags.highlevel.AnyReader`` over the same bag, every message
   deserialized with the type's rosbags CDR decoder, nothing else -> messages/s.

Reported: both rates and their ratio (target >= 50 %), plus the bag's size and the time
the writer took (BagWriter messages/s, for scale). Each timing is the best of ``--repeats``
(the machine is shared; the best is the least disturbed).

Usage: .venv/bin/python bench/offline.py [--minutes 60] [--rate 100] [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import io
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import ROOT, Output  # noqa: E402

sys.path.insert(0, str(ROOT))


def write_bag(path: Path, minutes: float, rate: float) -> dict[str, Any]:
    from rclpy.serialization import serialize_message

    from rehab_interfaces.msg import (
        ControllerStatus,
        EffortCommand,
        RobotState,
        SessionState,
        Target,
    )
    from rehab_metrics.core.bag import BagWriter

    state = RobotState(robot='elbow', name=['elbow'], position=[0.0], velocity=[0.0],
                       effort=[0.0], interaction=[0.0], patient_effort=[0.0],
                       disturbance=[0.0])
    target = Target(name=['elbow'], position=[0.0], velocity=[0.0], acceleration=[0.0],
                    active=True, progress=0.0, kind='sinusoid', trial=1)
    cmd = EffortCommand(name=['elbow'], effort=[0.0], controller='rbf_aan')
    status = ControllerStatus(controller='rbf_aan', name=['elbow'], error=[0.0],
                              reference=[0.0], assistance_effort=[0.0],
                              parameter_name=['I_hat', 'B_hat'], parameter_value=[0.1, 0.2])
    sup = SessionState(state=SessionState.STATE_RUNNING,
                       mode=SessionState.MODE_ACTIVE_ASSIST, session_id='bench',
                       protocol='elbow-follow', subject_id='S000', trial=1)
    ticks = int(minutes * 60.0 * rate)
    period_ns = int(round(1e9 / rate))
    sup_every = max(1, int(rate / 10.0))
    t0 = time.perf_counter()
    # The recorder's chunking (0.2 s / 1 MiB, zstd); no fsync: the file is the same and
    # thousands of fsyncs would only time the disk.
    writer = BagWriter(path, metadata={'robot': 'elbow', 'protocol': 'elbow-follow',
                                       'subject_id': 'S000'}, fsync=False)
    types = {'robot_state': 'rehab_interfaces/msg/RobotState',
             'target': 'rehab_interfaces/msg/Target',
             'effort_command': 'rehab_interfaces/msg/EffortCommand',
             'controller/status': 'rehab_interfaces/msg/ControllerStatus',
             'supervisor/state': 'rehab_interfaces/msg/SessionState'}
    for topic, msgtype in types.items():
        writer.add_topic('/' + topic, msgtype)
    n = 0
    base = 1_700_000_000 * 1_000_000_000
    w = 2.0 * math.pi * 0.25
    for k in range(ticks):
        t_ns = base + k * period_ns
        t = k / rate
        sec, nsec = divmod(t_ns, 1_000_000_000)
        ref = 0.5 + 0.4 * math.sin(w * t)
        pos = ref - 0.02 * math.sin(w * t - 0.3)
        for m in (state, target, cmd, status):
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        state.tick = cmd.tick = status.tick = k
        state.position[0] = pos
        state.velocity[0] = 0.4 * w * math.cos(w * t)
        state.effort[0] = 0.3 * math.sin(w * t)
        state.interaction[0] = 0.1 * math.cos(w * t)
        target.position[0] = ref
        target.velocity[0] = 0.4 * w * math.cos(w * t)
        target.acceleration[0] = -0.4 * w * w * math.sin(w * t)
        target.progress = k / ticks
        target.segment = int(t * 0.25)
        cmd.effort[0] = state.effort[0]
        status.error[0] = ref - pos
        status.reference[0] = ref
        writer.write('/target', t_ns, serialize_message(target))
        writer.write('/robot_state', t_ns + 1000, serialize_message(state))
        writer.write('/effort_command', t_ns + 300_000, serialize_message(cmd))
        writer.write('/controller/status', t_ns + 310_000, serialize_message(status))
        n += 4
        if k % sup_every == 0:
            sup.header.stamp.sec, sup.header.stamp.nanosec = sec, nsec
            writer.write('/supervisor/state', t_ns + 2000, serialize_message(sup))
            n += 1
    writer.close()
    wall = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in path.glob('*.mcap'))
    return {'messages': n, 'write_s': round(wall, 2), 'bytes': size,
            'session_minutes': minutes, 'rate_hz': rate}


def time_analyze(path: Path) -> tuple[float, int, dict[str, Any]]:
    from rehab_metrics.cli.analyze import analyze_bag

    t0 = time.perf_counter()
    summary = analyze_bag(path, progress=False, notices=io.StringIO())
    wall = time.perf_counter() - t0
    return wall, int(summary['source']['messages_read']), summary


def time_bare(path: Path) -> tuple[float, int]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    # rclpy's serialize_message leaves trailing bytes after the CDR message, which
    # AnyReader.deserialize refuses; the bare read calls the type's CDR decoder directly
    # (what AnyReader.deserialize does, minus that size check).
    t0 = time.perf_counter()
    n = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        store = reader.typestore
        defs: dict[str, Any] = {}
        for conn, _t, raw in reader.messages():
            msgdef = defs.get(conn.msgtype)
            if msgdef is None:
                msgdef = defs[conn.msgtype] = store.get_msgdef(conn.msgtype)
            func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
            func(raw[4:], 0, msgdef.cls, store)
            n += 1
    return time.perf_counter() - t0, n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--minutes', type=float, default=60.0, help='session length')
    ap.add_argument('--rate', type=float, default=100.0, help='control rate of the session')
    ap.add_argument('--repeats', type=int, default=2)
    ap.add_argument('--quick', action='store_true', help='2-minute session, one repeat')
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args()
    if args.quick:
        args.minutes, args.repeats = min(args.minutes, 2.0), 1
    out = Output('offline', args.quick)
    work = Path(tempfile.mkdtemp(prefix='rehab-bench-offline-'))
    try:
        bag = work / 'session'
        info = write_bag(bag, args.minutes, args.rate)
        print(f"bag: {info['messages']} messages, {info['bytes'] / 1e6:.1f} MB, written in "
              f"{info['write_s']} s", flush=True)
        ana = min((time_analyze(bag) for _ in range(args.repeats)), key=lambda r: r[0])
        bare = min((time_bare(bag) for _ in range(args.repeats)), key=lambda r: r[0])
        ana_rate = info['messages'] / ana[0]
        bare_rate = bare[1] / bare[0]
        print(f'rehab-analyze: {ana[0]:.2f} s, {ana_rate:.0f} msg/s '
              f'(read {ana[1]}); bare rosbags read+deserialize: {bare[0]:.2f} s, '
              f'{bare_rate:.0f} msg/s (read {bare[1]}); ratio {ana_rate / bare_rate:.1%}',
              flush=True)
        out.add('offline rehab-analyze msg/s', ana_rate, 'msg/s', limit=bare_rate)
        out.add('offline rehab-analyze / bare read', ana_rate / bare_rate, 'fraction',
                target='>= 0.5')
        out.add('offline BagWriter msg/s (incl. serialize)', info['messages'] / info['write_s'],
                'msg/s')
        out.details.update(bag=info, analyze_s=ana[0], analyze_messages_read=ana[1],
                           bare_s=bare[0], bare_messages=bare[1],
                           summary_keys=sorted(ana[2].keys()))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
