#!/usr/bin/env python3
"""E-stop latency in real-time mode: from the trigger to safe torque at the sim.

Graph (subprocesses on a private ROS domain, loopback discovery): ``sim_node`` in real-time
mode (elbow, 1 kHz, no virtual patient so the arm is at rest) and ``supervisor_node``. This
process plays the controller: it answers every RobotState with a zero EffortCommand of the
same tick (so the supervisor sees a live controller), and runs the trials.

Three triggers, ``--trials`` each:

* ``service``: call ``estop`` (std_srvs/Trigger) on the supervisor; t0 = just before the
  request is handed to rclpy;
* ``limit``: answer one RobotState with an EffortCommand beyond the supervisor's effort
  limit (10 x the robot limit); t0 = just before that publish. The supervisor latches
  ESTOP on the commanded-effort check (``limit violation`` path);
* ``driver``: call the driver's own ``driver/estop`` (std_srvs/Trigger) on the sim (issue
  15: the driver owns its latch; the console's E-STOP calls it beside the supervisor's):
  one hop, no supervisor in the path. The supervisor then latches ESTOP on the driver's
  STATUS_ESTOP (the ``_sup`` figure of this trigger is that echo).

What is measured (t1): the arrival here of the first ``robot_state`` whose ``status`` has
``STATUS_ESTOP``. The sim sets that bit on the tick it steps with safe torque after the
latched ``supervisor/state`` ESTOP reached it, and publishes the state at the end of that
tick, so t1 - t0 = request/publish -> supervisor decides -> supervisor/state to the sim ->
(up to one 1 ms tick) sim steps in safe torque -> robot_state back here. It is an upper
bound of "effort at the sim is the safe torque" by one robot_state delivery (~0.3-0.5 ms).
The arm here has no gravity load: at rest the holding stop's effort (StopHold) is 0. Also
recorded: the arrival of supervisor/state ESTOP here (decision latency).

Between trials: ``reset`` on the supervisor until it is out of ESTOP and the sim's states
are clear again. Percentiles over all trials of a trigger; p99 / max beside the targets
(p99 < 5 ms, max < 20 ms).

Usage: .venv/bin/python bench/estop.py [--trials 1000] [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import ROOT, Output, percentile  # noqa: E402

sys.path.insert(0, str(ROOT))


#: The e-stop triggers, in the order each round runs them.
TRIGGERS = ('service', 'limit', 'driver')


def run(trials: int, log_dir: Path, robot_name: str, seed: int) -> dict[str, Any]:
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from std_srvs.srv import Trigger

    from rehab_interfaces.msg import EffortCommand, RobotState, SessionState
    from rehab_sim import contract
    from rehab_sim.core.robots import get_robot
    from tests.support.ros_harness import DomainLease, Graph

    spec = get_robot(robot_name)
    rng = random.Random(seed)
    lease = DomainLease()
    graph = Graph(lease.domain_id, log_dir)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    node = rclpy.create_node('estop_bench', context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    pub = node.create_publisher(EffortCommand, contract.EFFORT_COMMAND, contract.control_qos())
    zero = [0.0] * spec.n_joints
    over = [10.0 * float(x) for x in spec.effort_limit]
    st: dict[str, Any] = {'estop_seen': None, 'sup_seen': None, 'arm': None,
                          'sup_state': None, 'clear_ticks': 0, 'last_tick': -1}

    def on_state(msg: RobotState) -> None:
        now = time.monotonic_ns()
        cmd = EffortCommand()
        cmd.header = msg.header
        cmd.tick = msg.tick
        cmd.name = list(msg.name)
        cmd.controller = 'bench'
        if st['arm'] == 'limit':
            st['arm'] = None
            cmd.effort = over
            st['t0'] = time.monotonic_ns()
        else:
            cmd.effort = zero
        pub.publish(cmd)
        st['last_tick'] = msg.tick
        if msg.status & RobotState.STATUS_ESTOP:
            st['clear_ticks'] = 0
            if st['estop_seen'] is None:
                st['estop_seen'] = now
        else:
            st['clear_ticks'] += 1

    def on_sup(msg: SessionState) -> None:
        st['sup_state'] = msg.state
        if msg.state == SessionState.STATE_ESTOP and st['sup_seen'] is None:
            st['sup_seen'] = time.monotonic_ns()

    node.create_subscription(RobotState, contract.ROBOT_STATE, on_state, contract.control_qos())
    node.create_subscription(SessionState, contract.SUPERVISOR_STATE, on_sup,
                             contract.latched_qos())
    estop = node.create_client(Trigger, 'estop')
    reset = node.create_client(Trigger, 'reset')
    driver_estop = node.create_client(Trigger, contract.DRIVER_ESTOP)

    def spin_until(pred: Any, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > end:
                raise TimeoutError(f'timed out after {timeout} s waiting for {what}')
            ex.spin_once(timeout_sec=0.005)

    def call(client: Any, timeout: float = 10.0) -> Any:
        fut = client.call_async(Trigger.Request())
        spin_until(fut.done, timeout, f'{client.srv_name} answer')
        return fut.result()

    out: dict[str, Any] = {'failed': 0}
    for trigger in TRIGGERS:
        out[trigger], out[trigger + '_sup'] = [], []
    try:
        graph.start('sim_node', name='sim', params={
            'robot': robot_name, 'mode': 'realtime', 'patient': 'none'})
        graph.start('supervisor_node', name='supervisor', params={'robot': robot_name})
        spin_until(lambda: estop.service_is_ready() and reset.service_is_ready()
                   and driver_estop.service_is_ready() and st['last_tick'] > 500, 60.0,
                   'sim ticking, supervisor and driver services')
        order = list(TRIGGERS) * trials
        for trigger in order:
            # Back to a clear state: supervisor out of ESTOP, sim states without the bit.
            for _ in range(50):
                if st['sup_state'] not in (None, SessionState.STATE_ESTOP) and \
                        st['clear_ticks'] > 5:
                    break
                if st['sup_state'] == SessionState.STATE_ESTOP:
                    call(reset)
                end = time.monotonic() + 0.05
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.005)
            else:
                out['failed'] += 1
                continue
            # A random phase within the tick, so the 1 ms tick quantisation is sampled.
            end = time.monotonic() + rng.uniform(0.005, 0.015)
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.002)
            st['estop_seen'] = st['sup_seen'] = None
            if trigger in ('service', 'driver'):
                st['t0'] = time.monotonic_ns()
                fut = (estop if trigger == 'service' else driver_estop).call_async(
                    Trigger.Request())
            else:
                st['t0'] = None
                st['arm'] = 'limit'
                fut = None
            try:
                spin_until(lambda: st['estop_seen'] is not None and st['sup_seen'] is not None,
                           5.0, 'e-stop at the sim')
            except TimeoutError:
                out['failed'] += 1
                continue
            if fut is not None:
                spin_until(fut.done, 5.0, 'estop answer')
            out[trigger].append((st['estop_seen'] - st['t0']) / 1e6)
            out[trigger + '_sup'].append((st['sup_seen'] - st['t0']) / 1e6)
        return out
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        graph.stop_all()
        lease.release()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=1000, help='trials per trigger')
    ap.add_argument('--robot', default='elbow')
    ap.add_argument('--seed', type=int, default=8)
    ap.add_argument('--quick', action='store_true', help='50 trials per trigger')
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args()
    if args.quick:
        args.trials = min(args.trials, 50)
    out = Output('estop', args.quick)
    with tempfile.TemporaryDirectory(prefix='rehab-bench-estop-') as tmp:
        res = run(args.trials, Path(tmp), args.robot, args.seed)
    for trigger in TRIGGERS:
        lat, sup = res[trigger], res[trigger + '_sup']
        p50, p99, mx = percentile(lat, 50), percentile(lat, 99), max(lat, default=float('nan'))
        print(f'e-stop {trigger:<8} n={len(lat):<5} to sim safe torque: p50 {p50:.3f}  p99 '
              f'{p99:.3f}  max {mx:.3f} ms; supervisor/state ESTOP here: p50 '
              f'{percentile(sup, 50):.3f}  p99 {percentile(sup, 99):.3f} ms', flush=True)
        label = f'e-stop {args.robot} ({trigger}) -> sim safe torque'
        out.add(f'{label} p50', p50, 'ms')
        out.add(f'{label} p99', p99, 'ms', target='< 5')
        out.add(f'{label} max', mx, 'ms', target='< 20')
        out.add(f'e-stop {args.robot} ({trigger}) -> supervisor ESTOP p99',
                percentile(sup, 99), 'ms')
        out.details[trigger] = {'n': len(lat), 'to_sim_ms': lat, 'to_supervisor_ms': sup}
    out.add('e-stop trials without a result (no clear state / no e-stop within 5 s)',
            res['failed'], 'trials')
    out.details['failed_trials'] = res['failed']
    print(f"failed trials: {res['failed']}")
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
