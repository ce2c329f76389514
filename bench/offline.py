#!/usr/bin/env python3
"""Offline analysis throughput: rehab-analyze beside a bare rosbags read of the same bag.

1. Writes a synthetic session bag with ``BagWriter`` (zstd, the recorder's defaults) from
   realistic elbow messages: ``robot_state``, ``target``, ``effort_command`` and
   ``controller/status`` at ``--rate`` Hz (a sinusoid tracked with a small error, stamps
   on the tick clock) and ``supervisor/state`` RUNNING at 10 Hz, for ``--minutes`` of
   session time (60 in the full run, 2 with ``--quick``).
2. Times ``rehab_metrics.cli.analyze.analyze_bag`` (what ``rehab-analyze`` runs: the bulk
   path, ``BagReader.raw_blocks`` + layouts decoded as numpy arrays + ``SessionAnalyzer``,
   summary) -> messages/s over all messages of the bag.
3. Times the limit: ``rosbags.highlevel.AnyReader`` over the same bag, every message
   deserialized with the type's rosbags CDR decoder, nothing else -> messages/s.
4. Once: the per-message path (``analyze_bag(bulk=False)``: every analysed message
   deserialized and fed on its own, what rehab-analyze did before), for scale, and whether
   its summary equals the bulk path's (JSON text compared: bit-identical numbers).

Steps 2 and 3 alternate ``--repeats`` times after one untimed warm-up of each (imports,
type store); each rate is the median of its repeats, the ratio is bulk / bare of the
medians (target >= 50 %). The same ratio of CPU times (``time.process_time``) is reported
beside it: on a shared machine it leaves out the time a read waited for a core. Also
reported: the bag's size and the time the writer took.

Usage: .venv/bin/python bench/offline.py [--minutes 60] [--rate 100] [--repeats 3]
       [--quick] [--no-check] [--json PATH]
"""

from __future__ import annotations

import argparse
import io
import json
import math
import shutil
import statistics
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


def time_analyze(path: Path, bulk: bool = True) -> tuple[float, int, dict[str, Any]]:
    from rehab_metrics.cli.analyze import analyze_bag

    t0, c0 = time.perf_counter(), time.process_time()
    summary = analyze_bag(path, progress=False, notices=io.StringIO(), bulk=bulk)
    wall = time.perf_counter() - t0
    CPU['last'] = time.process_time() - c0
    return wall, int(summary['source']['messages_read']), summary


#: CPU time (s) of the last timed read: on a shared machine the wall time also holds the
#: time the process waited for a core; the CPU time does not.
CPU: dict[str, float] = {'last': math.nan}


def time_bare(path: Path) -> tuple[float, int]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    # rclpy's serialize_message leaves trailing bytes after the CDR message, which
    # AnyReader.deserialize refuses; the bare read calls the type's CDR decoder directly
    # (what AnyReader.deserialize does, minus that size check).
    t0, c0 = time.perf_counter(), time.process_time()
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
    CPU['last'] = time.process_time() - c0
    return time.perf_counter() - t0, n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--minutes', type=float, default=60.0, help='session length')
    ap.add_argument('--rate', type=float, default=100.0, help='control rate of the session')
    ap.add_argument('--repeats', type=int, default=3, help='timed runs of each read')
    ap.add_argument('--quick', action='store_true', help='2-minute session')
    ap.add_argument('--no-check', action='store_true',
                    help='skip the per-message run and the identity check')
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args()
    if args.quick:
        args.minutes = min(args.minutes, 2.0)
    out = Output('offline', args.quick)
    work = Path(tempfile.mkdtemp(prefix='rehab-bench-offline-'))
    try:
        bag = work / 'session'
        info = write_bag(bag, args.minutes, args.rate)
        print(f"bag: {info['messages']} messages, {info['bytes'] / 1e6:.1f} MB, written in "
              f"{info['write_s']} s", flush=True)
        n = info['messages']
        time_analyze(bag)   # warm-up: imports, type store, caches
        time_bare(bag)
        ana_s: list[float] = []
        bare_s: list[float] = []
        ana_cpu: list[float] = []
        bare_cpu: list[float] = []
        summary: dict[str, Any] = {}
        read = bare_n = 0
        for _ in range(max(1, args.repeats)):
            wall, read, summary = time_analyze(bag)
            ana_s.append(wall)
            ana_cpu.append(CPU['last'])
            wall, bare_n = time_bare(bag)
            bare_s.append(wall)
            bare_cpu.append(CPU['last'])
        ana_rate = n / statistics.median(ana_s)
        bare_rate = bare_n / statistics.median(bare_s)
        cpu_ratio = statistics.median(bare_cpu) / statistics.median(ana_cpu)
        print(f'rehab-analyze (bulk): {[round(x, 2) for x in ana_s]} s, median '
              f'{ana_rate:.0f} msg/s (read {read}); bare rosbags read+deserialize: '
              f'{[round(x, 2) for x in bare_s]} s, median {bare_rate:.0f} msg/s (read '
              f'{bare_n}); ratio {ana_rate / bare_rate:.1%}; CPU time: analyze '
              f'{[round(x, 2) for x in ana_cpu]} s, bare {[round(x, 2) for x in bare_cpu]} s, '
              f'ratio {cpu_ratio:.1%}', flush=True)
        out.add('offline rehab-analyze msg/s', ana_rate, 'msg/s', limit=bare_rate)
        out.add('offline rehab-analyze / bare read', ana_rate / bare_rate, 'fraction',
                target='>= 0.5')
        out.add('offline rehab-analyze / bare read, CPU time', cpu_ratio, 'fraction')
        details: dict[str, Any] = {}
        if not args.no_check:
            wall, _, single = time_analyze(bag, bulk=False)
            single_cpu = CPU['last']
            same = json.dumps(single, sort_keys=True) == json.dumps(summary, sort_keys=True)
            print(f'per-message path: {wall:.2f} s ({single_cpu:.2f} s CPU), {n / wall:.0f} '
                  f'msg/s; summaries {"identical" if same else "DIFFER"}', flush=True)
            out.add('offline per-message path msg/s', n / wall, 'msg/s', limit=bare_rate)
            out.add('offline bulk summary == per-message summary', 1.0 if same else 0.0,
                    'bool', target='== 1')
            details.update(per_message_s=wall, per_message_cpu_s=single_cpu, identical=same)
        out.add('offline BagWriter msg/s (incl. serialize)', info['messages'] / info['write_s'],
                'msg/s')
        out.details.update(bag=info, analyze_s=ana_s, analyze_messages_read=read,
                           bare_s=bare_s, bare_messages=bare_n, analyze_cpu_s=ana_cpu,
                           bare_cpu_s=bare_cpu,
                           summary_keys=sorted(summary.keys()), **details)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
