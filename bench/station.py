#!/usr/bin/env python3
"""The budget of a whole running station: CPU per node process and the loop's timing.

For each robot this starts the graph of a protocol's first trial exactly as
``rehab-session`` does (``rehab_bringup.core.graph.trial_graph``: the loop process, metrics
and recorder), starts the session on the supervisor (RUNNING, the exercise moving), and
then, over ``--duration`` seconds of the running exercise, measures

* the CPU share of one core of every node process (``/proc/<pid>/stat`` utime + stime:
  every thread of the process, DDS's included) and their sum, the station's budget;
* in real time, the loop as the rest of the graph sees it, like ``loop_latency.py``'s
  ``sim`` peer: this process subscribes ``robot_state`` and ``effort_command`` and counts a
  tick as answered within its period when the command with its tick arrives less than one
  period after the state's stamp (the driver's system clock); rows: share within a period,
  longest run of misses, latency p50 / p99;
* the driver's own view (its ``/diagnostics``): achieved tick rate, overruns, deadline
  misses, and in lock-step the real-time factor (ticks per wall second / control rate) and
  the time the driver waited for slow observers.

The limit beside the loop rows is the raw DDS ping-pong of the same robot measured in the
same run (``loop_latency.measure(..., 'echo')``); the CPU rows have the issue's budget as
target (1.2 cores at 1 kHz). ``--pair elbow,rehabroby`` runs two stations at once (two ROS
domains), the two-robot machine. ``--lockstep`` measures lock-step throughput instead.

Usage: .venv/bin/python bench/station.py [--robots elbow,rehabroby] [--shapes station,nodes]
       [--duration 15] [--pair elbow,rehabroby] [--lockstep] [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Output, longest_run  # noqa: E402

#: The protocol whose first trial is each robot's station (a moving exercise).
PROTOCOLS = {'elbow': 'elbow-follow', 'rehabroby': 'rehabroby-dob', 'finger': 'finger-game',
             'planar_arm': 'arm-reaching', 'lowerlimb': 'lowerlimb-activities'}
CLK_TCK = os.sysconf('SC_CLK_TCK')
STARTUP_S = 90.0


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (every thread), s; NaN when it is gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


@dataclass
class Station:
    """One running station: its processes, its client and what this process observes."""

    robot: str
    shape: str
    lockstep: bool
    domain: int
    namespace: str
    group: Any = None
    client: Any = None
    trial: Any = None
    period_ns: int = 0
    stamps: dict[int, int] = field(default_factory=dict)
    cmds: dict[int, int] = field(default_factory=dict)
    diag: dict[str, str] = field(default_factory=dict)
    diags: list[dict[str, str]] = field(default_factory=list)


def start(st: Station, tmp: Path) -> None:
    """Start the trial graph and the session (READY -> start_session)."""
    from rehab_bringup.client import GraphClient
    from rehab_bringup.core.graph import trial_graph
    from rehab_bringup.core.protocol import MODE_NAMES, load_protocol
    from rehab_bringup.process import ProcessGroup
    from rehab_interfaces.srv import StartSession

    protocol = load_protocol(PROTOCOLS[st.robot])
    st.trial = trial = protocol.trials[0]
    st.period_ns = int(round(1e9 / protocol.robot.control_rate))
    label = f'{st.robot}-{st.shape}-{"ls" if st.lockstep else "rt"}-{st.domain}-{time.time_ns()}'
    specs = trial_graph(trial, lockstep=st.lockstep, bag_dir=str(tmp / 'bag' / label),
                        session_id='bench', protocol_id=protocol.id,
                        robot_config=protocol.robot, shape=st.shape)
    st.group = ProcessGroup(st.domain, tmp / 'logs' / label, str(tmp), st.namespace)
    for spec in specs:
        st.group.start(spec)
    c = st.client = GraphClient(st.domain, st.namespace)

    def alive() -> None:
        dead = st.group.dead()
        if dead:
            raise RuntimeError(f'{dead[0].name} exited: {dead[0].tail(10)}')
    srv = c.wait_service('supervisor', 'start_session', STARTUP_S, alive)
    c.call_ready(StartSession, srv, STARTUP_S, alive)
    c.spin_until(lambda: c.watch.supervisor_state == 2, STARTUP_S, 'READY', alive)
    req = StartSession.Request()
    req.session_id, req.protocol, req.subject_id = 'bench', protocol.id, 'bench-s00'
    req.mode = int(MODE_NAMES[str(trial.config['mode'])])
    res = c.call(StartSession, srv, req, 10.0, alive)
    if not res.success:
        raise RuntimeError(f'start_session refused: {res.message}')


def observe(stations: Sequence[Station], duration: float, loop: bool) -> dict[str, Any]:
    """Over ``duration`` s: CPU of every node process and (``loop``) the tick timing."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor

    from rehab_interfaces.msg import EffortCommand, RobotState
    from rehab_sim import contract

    contexts = []
    for st in stations:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=st.domain)
        node = rclpy.create_node('station_bench', namespace=st.namespace or '/',
                                 context=context)
        executor = EventsExecutor(context=context)
        executor.add_node(node)

        def on_diag(m: Any, st: Station = st) -> None:
            for s in m.status:
                if s.name.startswith('sim') and 'driver' in s.name:
                    st.diag = {kv.key: kv.value for kv in s.values}
                    st.diags.append(st.diag)
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diag, 10)
        if loop:
            def on_state(m: Any, st: Station = st) -> None:
                st.stamps.setdefault(int(m.tick), m.header.stamp.sec * 1_000_000_000
                                     + m.header.stamp.nanosec)

            def on_cmd(m: Any, st: Station = st) -> None:
                st.cmds.setdefault(int(m.tick), time.time_ns())
            node.create_subscription(RobotState, contract.ROBOT_STATE, on_state,
                                     contract.control_qos())
            node.create_subscription(EffortCommand, contract.EFFORT_COMMAND, on_cmd,
                                     contract.control_qos())
        contexts.append((context, node, executor))
    stop = threading.Event()

    def spin(executor: Any) -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.01)
    threads = [threading.Thread(target=spin, args=(e,), daemon=True) for _, _, e in contexts]
    for t in threads:
        t.start()
    try:
        # Settle: subscriptions matched, the first diagnostics of every driver in (1 Hz).
        settle = time.monotonic() + 6.0
        time.sleep(1.0)
        while time.monotonic() < settle and not all(st.diag for st in stations):
            time.sleep(0.1)
        pids = {(st.robot, p.name): p.popen.pid for st in stations for p in st.group.processes}
        first = {st.robot: (max(st.stamps) + 1 if st.stamps else 0) for st in stations}
        diag0 = {st.robot: dict(st.diag) for st in stations}
        n_diag0 = {st.robot: len(st.diags) for st in stations}
        c0 = {k: cpu_seconds(pid) for k, pid in pids.items()}
        me0 = time.process_time()
        t0 = time.monotonic()
        time.sleep(duration)
        wall = time.monotonic() - t0
        c1 = {k: cpu_seconds(pid) for k, pid in pids.items()}
        me1 = time.process_time()
        last = {st.robot: (max(st.stamps) if st.stamps else 0) for st in stations}
        diag1 = {st.robot: dict(st.diag) for st in stations}
        time.sleep(0.3)   # late commands of the last ticks
    finally:
        stop.set()
        for t in threads:
            t.join(2.0)
        for context, node, executor in contexts:
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=context)
    out: dict[str, Any] = {'wall_s': wall, 'observer_cpu': (me1 - me0) / wall, 'stations': {}}
    for st in stations:
        cpu = {name: (c1[(r, name)] - c0[(r, name)]) / wall for (r, name) in pids
               if r == st.robot}
        row: dict[str, Any] = {'cpu': cpu, 'cpu_total': float(np.nansum(list(cpu.values())))}
        d0, d1 = diag0[st.robot], diag1[st.robot]
        for key in ('overruns', 'deadline_misses', 'lockstep_misses'):
            if key in d0 and key in d1:
                row[key] = float(d1[key]) - float(d0[key])
        if 'tick' in d0 and 'tick' in d1:
            row['driver_ticks_per_s'] = (float(d1['tick']) - float(d0['tick'])) / wall
        windows = st.diags[n_diag0[st.robot]:]
        if 'timed_ticks' in d0 and 'timed_ticks' in d1:
            # The loop on the driver's own clock (rehab_sim.core.timing): what the robot sees.
            ticks = float(d1['timed_ticks']) - float(d0['timed_ticks'])
            row['driver_within_period'] = (float(d1['answered_within_period'])
                                           - float(d0['answered_within_period'])) / max(1, ticks)
            row['driver_timed_ticks'] = ticks
            row['driver_longest_miss_run'] = max(
                (float(w.get('window_longest_miss_run', 0)) for w in windows), default=0.0)
            p99 = [float(w['latency_p99_ms']) for w in windows
                   if w.get('latency_p99_ms', 'nan') != 'nan']
            row['driver_latency_p99_ms'] = float(np.median(p99)) if p99 else float('nan')
            mx = [float(w['latency_max_ms']) for w in windows
                  if w.get('latency_max_ms', 'nan') != 'nan']
            row['driver_latency_max_ms'] = max(mx) if mx else float('nan')
        if 'observer_wait_s' in d0 and 'observer_wait_s' in d1:
            row['observer_wait_share'] = (float(d1['observer_wait_s'])
                                          - float(d0['observer_wait_s'])) / wall
        if loop:
            ticks = range(first[st.robot], last[st.robot] + 1)
            s, c = st.stamps, st.cmds
            lat = np.array([c[k] - s[k] for k in ticks if k in s and k in c], dtype=float) / 1e6
            flags = [not (k in s and k in c and c[k] - s[k] <= st.period_ns) for k in ticks]
            row.update({
                'ticks': float(len(ticks)), 'states_seen': float(sum(k in s for k in ticks)),
                'within_period': 1.0 - sum(flags) / max(1, len(flags)),
                'longest_miss_run': float(longest_run(flags)),
                'p50_ms': float(np.percentile(lat, 50)) if lat.size else float('nan'),
                'p99_ms': float(np.percentile(lat, 99)) if lat.size else float('nan'),
                'max_ms': float(lat.max()) if lat.size else float('nan'),
            })
        out['stations'][st.robot] = row
    return out


def run(robots: Sequence[str], shape: str, lockstep: bool, duration: float, tmp: Path
        ) -> dict[str, Any]:
    """Stations of ``robots`` at once (one ROS domain each), measured together."""
    from rehab_bringup.process import DomainLease

    leases = [DomainLease() for _ in robots]
    stations = [Station(r, shape, lockstep, ls.domain_id, '') for r, ls in zip(
        robots, leases, strict=True)]
    try:
        for st in stations:
            start(st, tmp)
        return observe(stations, duration, loop=not lockstep)
    finally:
        for st in stations:
            if st.client is not None:
                st.client.close()
            if st.group is not None:
                st.group.stop()
        for ls in leases:
            ls.release()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--robots', default='elbow,rehabroby,finger,planar_arm,lowerlimb')
    ap.add_argument('--shapes', default='station', help='graph shapes: station, nodes, '
                    'fastpath (comma-separated)')
    ap.add_argument('--duration', type=float, default=15.0, help='seconds measured per run')
    ap.add_argument('--pair', default='', help='two robots run at once, e.g. elbow,rehabroby')
    ap.add_argument('--lockstep', action='store_true', help='lock-step throughput instead '
                    'of the real-time loop')
    ap.add_argument('--no-echo', action='store_true', help='skip the echo limit')
    ap.add_argument('--quick', action='store_true', help='3 s per run, one robot')
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args(argv)
    if args.quick:
        args.duration = min(args.duration, 3.0)
    out = Output('station', args.quick)
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix='station-bench-') as tmpdir:
        tmp = Path(tmpdir)
        echo: dict[str, dict[str, float]] = {}
        robots = args.robots.split(',')
        if not args.lockstep and not args.no_echo:
            from loop_latency import measure

            from rehab_bringup.process import DomainLease
            from rehab_sim.core.robots import get_robot
            for name in robots + [r for r in args.pair.split(',') if r and r not in robots]:
                lease = DomainLease()
                try:
                    echo[name] = measure(get_robot(name), 'echo', args.duration,
                                         lease.domain_id, tmp)
                finally:
                    lease.release()
        for shape in args.shapes.split(','):
            for robot in robots:
                res = run([robot], shape, args.lockstep, args.duration, tmp)
                runs.append({'robots': [robot], 'shape': shape, **res})
                _rows(out, res, shape, args.lockstep, echo, pair=False)
            if args.pair:
                res = run(args.pair.split(','), shape, args.lockstep, args.duration, tmp)
                runs.append({'robots': args.pair.split(','), 'shape': shape, **res})
                _rows(out, res, shape, args.lockstep, echo, pair=True)
    out.details['runs'] = runs
    out.details['echo'] = echo
    load = os.getloadavg()
    print(f'load average: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    for r in out.results:
        print(f"{r['name']:<64} {r['value']!s:>10} {r['unit']:<9} limit {r['limit']!s:>9} "
              f"target {r['target'] or '-'}")
    out.write(args.json)
    return 0


def _rows(out: Output, res: dict[str, Any], shape: str, lockstep: bool,
          echo: dict[str, dict[str, float]], pair: bool) -> None:
    from rehab_sim.core.robots import get_robot

    for robot, row in res['stations'].items():
        rate = get_robot(robot).control_rate
        label = f'station {robot} {rate:.0f} Hz {shape}{" pair" if pair else ""}' + (
            ' lock-step' if lockstep else '')
        budget = '< 1.2' if rate >= 1000 and not pair and not lockstep else None
        out.add(f'{label} cpu total', row['cpu_total'], 'cores', target=budget)
        for node, share in sorted(row['cpu'].items()):
            out.add(f'{label} cpu {node}', share, 'cores')
        if lockstep:
            out.add(f'{label} real-time factor', row.get('driver_ticks_per_s', float('nan'))
                    / rate, 'x', target='>= 2')
            out.add(f'{label} observer wait', row.get('observer_wait_share'), 'fraction')
            continue
        lim = echo.get(robot)
        within_target = '>= 0.9' if pair else None
        # The loop on the driver's clock: answered within one period of the tick's deadline.
        out.add(f'{label} answered within 1 period (driver clock)',
                row.get('driver_within_period'), 'fraction',
                limit=lim['within_period'] if lim else None, target=within_target)
        out.add(f'{label} longest miss run (driver clock)', row.get('driver_longest_miss_run'),
                'ticks', limit=lim['longest_miss_run'] if lim else None)
        out.add(f'{label} answer latency p99 (driver clock, median of 1 s windows)',
                row.get('driver_latency_p99_ms'), 'ms', limit=lim['p99_ms'] if lim else None)
        out.add(f'{label} answer latency max (driver clock)', row.get('driver_latency_max_ms'),
                'ms', limit=lim['max_ms'] if lim else None)
        # The same loop as another process on the graph sees it (command arrival there).
        out.add(f'{label} answered within 1 period (observer)', row['within_period'],
                'fraction', limit=lim['within_period'] if lim else None)
        out.add(f'{label} latency p99 (observer)', row['p99_ms'], 'ms',
                limit=lim['p99_ms'] if lim else None)
        out.add(f'{label} driver overruns', row.get('overruns'), 'ticks')


if __name__ == '__main__':
    sys.exit(main())
