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

one after the other, and reports per robot: latency p50 / p99 / max (ms), achieved rate
(Hz) and deadline misses (the answer to tick k not in before tick k + 1 is sent).

Usage: .venv/bin/python bench/loop_latency.py [--duration 60] [--robots elbow,rehabroby]
Exit code 0; results as a table on stdout and, with --json PATH, as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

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
        misses = sum(1 for k in ticks if k not in arrivals or (
            k + 1 in sent and arrivals[k] > sent[k + 1]) or (
            k + 1 not in sent and arrivals[k] - sent[k] > period_ns))
        return {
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


def main(argv: list[str] | None = None) -> int:
    from rehab_sim.core.robots import get_robot, robot_names

    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=60.0, help='seconds per run')
    ap.add_argument('--robots', default=','.join(robot_names()))
    ap.add_argument('--domain', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '91')))
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.robots.split(','):
            robot = get_robot(name)
            for peer in ('echo', 'controller'):
                r = measure(robot, peer, args.duration, args.domain, Path(tmp))
                results.append(r)
                print(f"{r['robot']:<11} {r['peer']:<10} {r['rate_hz']:6.0f} Hz -> "
                      f"{r['achieved_hz']:7.1f} Hz  p50 {r['p50_ms']:6.3f}  p99 "
                      f"{r['p99_ms']:6.3f}  max {r['max_ms']:7.3f} ms  misses "
                      f"{int(r['deadline_misses'])}/{int(r['ticks'])}", flush=True)
    load = os.getloadavg()
    print(f'load average during the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    if args.json:
        args.json.write_text(json.dumps({'results': results, 'loadavg': load}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
