#!/usr/bin/env python3
"""Simulator rates per robot (not a test), measured in one run.

Usage: .venv/bin/python bench/sim_rates.py [--seconds S] [--robots elbow,finger,...]
       [--quick] [--json PATH]

With ``--json`` the rows are the lock-step ticks/s per robot beside its limit, the raw
``mj_step`` rate divided by the robot's physics substeps per tick (the tick rate physics
alone would allow), and the real-time factor (lock-step ticks/s / control rate).

For every robot it prints:

* ``mj_step/s``: raw MuJoCo steps per second of the robot's compiled model (no Python
  around it but the loop);
* ``core ticks/s``: ``Simulator.step`` per second with the default virtual patient
  (physics substeps + patient + driver rules + snapshot, no ROS);
* ``lockstep ticks/s``: sim_node in lock-step (a subprocess) with a trivial controller
  answering every RobotState with an EffortCommand of matching names and tick over DDS
  (this process, EventsExecutor), counted over ``--seconds`` of wall time after a warm-up,
  plus the lock-step misses the sim reported.

The machine load matters (2 shared cores): run it on a quiet machine for comparable numbers.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(ROOT / 'bench'))

from common import Output  # noqa: E402

from rehab_sim.core.patient import load_profile  # noqa: E402
from rehab_sim.core.robots import robot_names  # noqa: E402
from rehab_sim.core.sim import Simulator, load_model  # noqa: E402

PATIENT = {'planar_arm': 'arm_healthy'}


def mj_rate(robot: str, steps: int = 20000) -> float:
    model = load_model(robot)
    data = mujoco.MjData(model)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t0)


def core_rate(robot: str, ticks: int = 2000) -> float:
    sim = Simulator(robot)
    sim.set_patient(sim.make_patient(load_profile(PATIENT.get(robot, 'healthy')), 0))
    names = sim.robot.joint_names
    zero = [0.0] * sim.n
    t0 = time.perf_counter()
    for _ in range(ticks):
        sim.submit_command(sim.tick, names, zero)
        sim.step()
    return ticks / (time.perf_counter() - t0)


def lockstep_rate(robot: str, seconds: float, domain: int) -> tuple[float, int]:
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from rehab_interfaces.msg import EffortCommand, RobotState
    from rehab_sim import contract

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('ROS_LOCALHOST_ONLY', None)
    exe = ROOT / '.venv' / 'bin' / 'sim_node'
    proc = subprocess.Popen(
        [str(exe), '--ros-args', '-p', f'robot:={robot}',
         '-p', f'patient:={PATIENT.get(robot, "healthy")}', '-p', 'mode:=lockstep'],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('bench_answerer', context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    pub = node.create_publisher(EffortCommand, contract.EFFORT_COMMAND, contract.control_qos())
    last: list[RobotState] = []
    count = [0]

    def on_state(msg: RobotState) -> None:
        cmd = EffortCommand()
        cmd.header = msg.header
        cmd.tick = msg.tick
        cmd.name = msg.name
        cmd.effort = [0.0] * len(msg.name)
        cmd.controller = 'bench'
        pub.publish(cmd)
        count[0] += 1
        if last:
            last[0] = msg
        else:
            last.append(msg)

    node.create_subscription(RobotState, contract.ROBOT_STATE, on_state,
                             contract.control_qos())
    try:
        deadline = time.monotonic() + 60.0
        while count[0] < 200:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f'{robot}: sim_node did not start ticking')
            ex.spin_once(timeout_sec=0.05)
        t0, c0, k0 = time.monotonic(), count[0], last[0].tick
        while time.monotonic() - t0 < seconds:
            ex.spin_once(timeout_sec=0.05)
        elapsed = time.monotonic() - t0
        ticks = last[0].tick - k0
        assert count[0] - c0 >= ticks
        return ticks / elapsed, int(last[0].deadline_misses)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=3.0)
    parser.add_argument('--robots', default=','.join(robot_names()))
    parser.add_argument('--quick', action='store_true', help='1 s per robot')
    parser.add_argument('--json', type=Path, default=None, help='write results (bench/common)')
    args = parser.parse_args()
    if args.quick:
        args.seconds = min(args.seconds, 1.0)
    out = Output('sim_rates', args.quick)
    from tests.support.ros_harness import DomainLease
    lease = DomainLease()
    try:
        print(f'{"robot":<11} {"rate Hz":>8} {"mj_step/s":>11} {"core ticks/s":>13} '
              f'{"lockstep ticks/s":>17} {"misses":>7}')
        for robot in args.robots.split(','):
            from rehab_sim.core.robots import get_robot
            spec = get_robot(robot)
            rate = spec.control_rate
            mj = mj_rate(robot, 5000 if args.quick else 20000)
            core = core_rate(robot)
            ls, misses = lockstep_rate(robot, args.seconds, lease.domain_id)
            print(f'{robot:<11} {rate:>8.0f} {mj:>11.0f} {core:>13.0f} {ls:>17.0f} '
                  f'{misses:>7d}', flush=True)
            physics_ticks = mj / max(1, int(spec.substeps))
            out.add(f'lockstep {robot} ticks/s', ls, 'ticks/s', limit=physics_ticks)
            out.add(f'lockstep {robot} real-time factor', ls / rate, 'x')
            out.add(f'lockstep {robot} core ticks/s (no ROS)', core, 'ticks/s',
                    limit=physics_ticks)
            out.details[robot] = {'control_rate': rate, 'substeps': spec.substeps,
                                  'mj_step_per_s': mj, 'core_ticks_per_s': core,
                                  'lockstep_ticks_per_s': ls, 'lockstep_misses': misses}
    finally:
        lease.release()
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
