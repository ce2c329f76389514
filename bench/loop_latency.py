#!/usr/bin/env python3
"""Real-time loop latency of controller_node per robot, beside a raw DDS ping-pong.

For each robot the script plays the driver: it publishes RobotState at the robot's control
rate from a paced loop on the wall clock (sleep to just before the deadline, then spin on
``time.monotonic_ns``), stamped with the send time, and records when the EffortCommand
echoing that stamp and tick arrives. It starts

* ``controller_node`` with the robot's default controller, driven RUNNING in
  ACTIVE_ASSIST by a latched supervisor/state published here (so the core is stepped), and
* the harness echo node (tests/support/echo_node.py: RobotState in, EffortCommand with the
  same stamp out, no computation) - the raw DDS ping-pong with the same message types and
  sizes,

one after the other, and reports per robot: latency p50 / p99 / p99.9 / max (ms), achieved
rate (Hz), deadline misses (the answer to tick k not in before tick k + 1 is sent), the share
of ticks answered within one period and the longest run of consecutive misses.

Peer ``fastpath`` is the same observation of ``fastpath_node`` (the controller stepped
inside the sim's loop, one process): the in-process fast path beside the DDS loop.

Peer ``sim`` (``--peers ...,sim``) is the real loop: ``sim_node`` in real-time mode and
``controller_node``, both subprocesses; this process only observes (RobotState and
EffortCommand subscriptions). Latency there is the arrival of the EffortCommand here (wall
clock, ``time.time_ns``) minus the stamp of the RobotState it answers (the sim stamps with
the system clock when it publishes): the command reaches the sim and this observer from one
publish, so it is the sim's view plus/minus delivery jitter. A tick is answered within one
period when that latency is below 1 / rate. ``--pair a,b`` runs two sim + controller pairs
at once (namespaces /a, /b), the two-robot station.

Usage: .venv/bin/python bench/loop_latency.py [--duration 60] [--robots elbow,rehabroby]
       [--peers echo,controller,sim] [--pair elbow,rehabroby] [--quick] [--json PATH]
Exit code 0; results as a table on stdout and, with --json PATH, in the bench/common shape
(rows: the sim / controller loop beside the raw echo ping-pong of the same robot as limit).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Output, longest_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = ROOT / '.venv' / 'bin'
ECHO = ROOT / 'tests' / 'support' / 'echo_node.py'


def start(cmd: list[str], domain: int, log: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    fh = open(log, 'wb')
    return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def measure(robot: Any, peer: str, duration: float, domain: int, logdir: Path
            ) -> dict[str, float]:
    """One run: this process drives ``peer`` (controller | echo) at the robot's rate."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    from rehab_interfaces.msg import EffortCommand, RobotState, SessionState
    from rehab_sim import contract

    if peer == 'controller':
        cmd = [str(VENV_BIN / 'controller_node'), '--ros-args', '-p', f'robot:={robot.name}',
               '-p', f'controller:={robot.default_controller}']
    else:
        cmd = [str(VENV_BIN / 'python'), str(ECHO), '--ros-args', '-r', '__node:=echo']
    proc = start(cmd, domain, logdir / f'{robot.name}-{peer}.log')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('loop_bench', context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    n = robot.n_joints
    period_ns = int(round(1e9 / robot.control_rate))
    arrivals: dict[int, int] = {}
    node.create_subscription(EffortCommand, contract.EFFORT_COMMAND,
                             lambda m: arrivals.setdefault(int(m.tick), time.monotonic_ns()),
                             contract.control_qos())
    pub = node.create_publisher(RobotState, contract.ROBOT_STATE, contract.control_qos())
    sup = node.create_publisher(SessionState, contract.SUPERVISOR_STATE, contract.latched_qos())
    sup.publish(SessionState(state=SessionState.STATE_RUNNING,
                             mode=SessionState.MODE_ACTIVE_ASSIST))
    msg = RobotState()
    msg.robot = robot.name
    msg.name = list(robot.joint_names)
    mid = 0.5 * (np.asarray(robot.lower) + np.asarray(robot.upper))
    msg.position = [float(v) for v in mid]
    msg.velocity = [0.0] * n
    msg.effort = [0.0] * n
    msg.interaction = [0.0] * n
    msg.task_name = list(robot.task_names)
    msg.task_position = [0.0] * len(robot.task_names)
    msg.task_velocity = [0.0] * len(robot.task_names)
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 or node.count_publishers(
                contract.EFFORT_COMMAND) == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f'{peer} for {robot.name} did not come up')
        # Warm-up ticks are not counted (imports, first allocations, discovery settling).
        sent: dict[int, int] = {}
        warmup = int(robot.control_rate)
        total = warmup + int(duration * robot.control_rate)
        start_ns = time.monotonic_ns()
        next_ns = start_ns
        for k in range(total):
            while True:
                remaining = next_ns - time.monotonic_ns()
                if remaining <= 300_000:
                    break
                executor.spin_once(timeout_sec=(remaining - 300_000) / 1e9)
            while time.monotonic_ns() < next_ns:
                pass
            now = time.monotonic_ns()
            wall = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(wall, 1_000_000_000)
            msg.tick = k
            pub.publish(msg)
            sent[k] = now
            if k == warmup:
                start_ns = now
            next_ns += period_ns
            if time.monotonic_ns() > next_ns:  # overran a whole period: re-anchor
                next_ns = time.monotonic_ns() + period_ns
        end_ns = time.monotonic_ns()
        tail = time.monotonic() + 0.5
        while time.monotonic() < tail:
            executor.spin_once(timeout_sec=0.01)
        ticks = range(warmup, total)
        lat = np.array([(arrivals[k] - sent[k]) / 1e6 for k in ticks if k in arrivals])
        flags = [k not in arrivals or (
            k + 1 in sent and arrivals[k] > sent[k + 1]) or (
            k + 1 not in sent and arrivals[k] - sent[k] > period_ns) for k in ticks]
        misses = sum(flags)
        return {
            'p999_ms': float(np.percentile(lat, 99.9)) if lat.size else float('nan'),
            'within_period': 1.0 - misses / max(1, len(ticks)),
            'longest_miss_run': float(longest_run(flags)),
            'robot': robot.name, 'peer': peer, 'rate_hz': robot.control_rate,
            'achieved_hz': (total - warmup - 1) / ((end_ns - start_ns) / 1e9),
            'ticks': float(len(ticks)), 'answered': float(lat.size),
            'p50_ms': float(np.percentile(lat, 50)) if lat.size else float('nan'),
            'p99_ms': float(np.percentile(lat, 99)) if lat.size else float('nan'),
            'max_ms': float(lat.max()) if lat.size else float('nan'),
            'deadline_misses': float(misses),
        }
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        stop(proc)


def measure_sim(robots: list[Any], duration: float, domain: int, logdir: Path,
                fastpath: bool = False, sim_args: list[str] | None = None
                ) -> list[dict[str, float]]:
    """sim_node (real time) + controller_node per robot, all at once; this process observes.

    ``fastpath``: one fastpath_node per robot instead (the controller inside the sim's loop).
    """
    import rclpy
    from rclpy.experimental import EventsExecutor

    from rehab_interfaces.msg import EffortCommand, RobotState, SessionState
    from rehab_sim import contract

    procs = []
    ns = {r.name: (f'/{r.name}' if len(robots) > 1 else '') for r in robots}
    for r in robots:
        remap = ['-r', f'__ns:={ns[r.name]}'] if ns[r.name] else []
        sim_params = ['-p', f'robot:={r.name}', '-p', 'mode:=realtime',
                      '-p', 'patient:=' + ('arm_healthy' if r.name == 'planar_arm'
                                           else 'healthy'), *(sim_args or [])]
        ctl_params = ['-p', f'controller:={r.default_controller}']
        if fastpath:
            procs.append(start([str(VENV_BIN / 'fastpath_node'), '--ros-args', *remap,
                                *sim_params, *ctl_params],
                               domain, logdir / f'{r.name}-fastpath.log'))
            continue
        procs.append(start([str(VENV_BIN / 'sim_node'), '--ros-args', *remap, *sim_params],
                           domain, logdir / f'{r.name}-sim.log'))
        procs.append(start([str(VENV_BIN / 'controller_node'), '--ros-args', *remap,
                            '-p', f'robot:={r.name}', *ctl_params],
                           domain, logdir / f'{r.name}-simctl.log'))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('loop_observer', context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    stamps: dict[str, dict[int, int]] = {r.name: {} for r in robots}
    cmds: dict[str, dict[int, int]] = {r.name: {} for r in robots}
    sim_misses: dict[str, int] = {}
    sups = []
    for r in robots:
        base = ns[r.name] + '/' if ns[r.name] else ''

        def on_state(m: Any, name: str = r.name) -> None:
            stamps[name].setdefault(int(m.tick), m.header.stamp.sec * 1_000_000_000
                                    + m.header.stamp.nanosec)
            sim_misses[name] = int(m.deadline_misses)

        def on_cmd(m: Any, name: str = r.name) -> None:
            cmds[name].setdefault(int(m.tick), time.time_ns())

        node.create_subscription(RobotState, base + contract.ROBOT_STATE, on_state,
                                 contract.control_qos())
        node.create_subscription(EffortCommand, base + contract.EFFORT_COMMAND, on_cmd,
                                 contract.control_qos())
        sup = node.create_publisher(SessionState, base + contract.SUPERVISOR_STATE,
                                    contract.latched_qos())
        sup.publish(SessionState(state=SessionState.STATE_RUNNING,
                                 mode=SessionState.MODE_ACTIVE_ASSIST))
        sups.append(sup)
    try:
        deadline = time.monotonic() + 60.0
        while not all(len(cmds[r.name]) > 0 and len(stamps[r.name]) > 0 for r in robots):
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                raise RuntimeError('sim / controller did not start answering')
        warm_end = time.monotonic() + 1.0      # warm-up: first allocations, discovery
        while time.monotonic() < warm_end:
            executor.spin_once(timeout_sec=0.01)
        first = {r.name: max(stamps[r.name]) + 1 for r in robots}
        miss0 = dict(sim_misses)
        end = time.monotonic() + duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        last = {r.name: max(stamps[r.name]) for r in robots}
        tail = time.monotonic() + 0.3
        while time.monotonic() < tail:
            executor.spin_once(timeout_sec=0.01)
        out = []
        for r in robots:
            st, cm = stamps[r.name], cmds[r.name]
            period_ns = int(round(1e9 / r.control_rate))
            ticks = range(first[r.name], last[r.name] + 1)
            lat_ns = [cm[k] - st[k] for k in ticks if k in st and k in cm]
            lat = np.array(lat_ns, dtype=float) / 1e6
            flags = [not (k in st and k in cm and cm[k] - st[k] <= period_ns) for k in ticks]
            t_first, t_last = st.get(first[r.name]), st.get(last[r.name])
            achieved = ((len(ticks) - 1) / ((t_last - t_first) / 1e9)
                        if t_first and t_last and t_last > t_first else float('nan'))
            out.append({
                'robot': r.name,
                'peer': ('fastpath' if fastpath else 'sim') + ('-pair' if len(robots) > 1
                                                               else ''),
                'rate_hz': r.control_rate, 'achieved_hz': achieved,
                'ticks': float(len(ticks)), 'states_seen': float(sum(k in st for k in ticks)),
                'answered': float(lat.size),
                'p50_ms': float(np.percentile(lat, 50)) if lat.size else float('nan'),
                'p99_ms': float(np.percentile(lat, 99)) if lat.size else float('nan'),
                'p999_ms': float(np.percentile(lat, 99.9)) if lat.size else float('nan'),
                'max_ms': float(lat.max()) if lat.size else float('nan'),
                'deadline_misses': float(sum(flags)),
                'within_period': 1.0 - sum(flags) / max(1, len(ticks)),
                'longest_miss_run': float(longest_run(flags)),
                'sim_deadline_misses': float(sim_misses.get(r.name, 0)
                                             - miss0.get(r.name, 0)),
            })
        return out
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for p in procs:
            stop(p)


def _rows(out: Output, results: list[dict[str, Any]]) -> None:
    """Common-shape rows: each sim / controller loop beside the echo of the same robot."""
    echo = {r['robot']: r for r in results if r['peer'] == 'echo'}
    for r in results:
        rate = int(r['rate_hz'])
        label = f"loop {r['robot']} {rate} Hz {r['peer']}"
        lim = echo.get(r['robot']) if r['peer'] != 'echo' else None
        hot = rate >= 1000 and r['peer'] != 'echo'

        def g(key: str, lim: dict[str, Any] | None = lim) -> float | None:
            return lim[key] if lim else None
        out.add(f'{label} achieved rate', r['achieved_hz'], 'Hz', limit=r['rate_hz'])
        out.add(f'{label} latency p50', r['p50_ms'], 'ms', limit=g('p50_ms'))
        out.add(f'{label} latency p99', r['p99_ms'], 'ms', limit=g('p99_ms'),
                target='< 2' if hot else None)
        out.add(f'{label} latency p99.9', r['p999_ms'], 'ms', limit=g('p999_ms'))
        out.add(f'{label} latency max', r['max_ms'], 'ms', limit=g('max_ms'))
        out.add(f'{label} answered within 1 period', r['within_period'], 'fraction',
                limit=g('within_period'), target='>= 0.99' if hot else None)
        out.add(f'{label} longest miss run', r['longest_miss_run'], 'ticks',
                limit=g('longest_miss_run'), target='< 20' if hot else None)


def main(argv: list[str] | None = None) -> int:
    from rehab_sim.core.robots import get_robot, robot_names

    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=60.0, help='seconds per run')
    ap.add_argument('--robots', default=','.join(robot_names()))
    ap.add_argument('--domain', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '91')))
    ap.add_argument('--peers', default='echo,controller',
                    help='per robot, in order: echo (raw DDS ping-pong, the limit), '
                         'controller (controller_node driven from here), sim (sim_node '
                         'real time + controller_node, observed), fastpath (fastpath_node: '
                         'the controller inside the sim loop, observed)')
    ap.add_argument('--pair', default='', help='two robots run at once (sim + controller '
                    'each, namespaced), e.g. elbow,rehabroby')
    ap.add_argument('--pair-peers', default='sim',
                    help='shapes of the --pair run: sim and/or fastpath')
    ap.add_argument('--sim-duration', type=float, default=None,
                    help='seconds per sim / fastpath run (default: --duration)')
    ap.add_argument('--pair-duration', type=float, default=None,
                    help='seconds per --pair run (default: --sim-duration)')
    ap.add_argument('--sim-param', action='append', default=[], metavar='NAME:=VALUE',
                    help='extra sim_node parameter for the sim / fastpath runs, e.g. '
                         'pace_guard:=0.0001 (repeatable)')
    ap.add_argument('--quick', action='store_true', help='3 s per run')
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args(argv)
    if args.quick:
        args.duration = min(args.duration, 3.0)
        args.sim_duration = min(args.sim_duration or 3.0, 3.0)
        args.pair_duration = min(args.pair_duration or 3.0, 3.0)
    sim_duration = args.sim_duration or args.duration
    pair_duration = args.pair_duration or sim_duration
    extra = [x for p in args.sim_param for x in ('-p', p)]
    out = Output('loop_latency', args.quick)
    results = []

    def show(r: dict[str, Any]) -> None:
        results.append(r)
        print(f"{r['robot']:<11} {r['peer']:<10} {r['rate_hz']:6.0f} Hz -> "
              f"{r['achieved_hz']:7.1f} Hz  p50 {r['p50_ms']:6.3f}  p99 "
              f"{r['p99_ms']:6.3f}  p99.9 {r['p999_ms']:6.3f}  max {r['max_ms']:7.3f} ms  "
              f"misses {int(r['deadline_misses'])}/{int(r['ticks'])} (longest run "
              f"{int(r['longest_miss_run'])})", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        for name in args.robots.split(','):
            robot = get_robot(name)
            for peer in args.peers.split(','):
                if peer in ('sim', 'fastpath'):
                    for r in measure_sim([robot], sim_duration, args.domain, Path(tmp),
                                         fastpath=peer == 'fastpath', sim_args=extra):
                        show(r)
                else:
                    show(measure(robot, peer, args.duration, args.domain, Path(tmp)))
        if args.pair:
            pair = [get_robot(n) for n in args.pair.split(',')]
            for shape in args.pair_peers.split(','):
                for r in measure_sim(pair, pair_duration, args.domain, Path(tmp),
                                     fastpath=shape == 'fastpath', sim_args=extra):
                    show(r)
    load = os.getloadavg()
    print(f'load average during the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    _rows(out, results)
    out.details['runs'] = results
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
