#!/usr/bin/env python3
"""CANopen cycle: SYNC rate and jitter of the driver's stack with 1 and 6 emulated drives,
beside a bare python-can send/receive loop on the same bus, measured in the same run.

Bus: ``rehab_local`` (rehab_sim.canopen.localbus, UDP on 127.0.0.1 between processes; see
docs/hardware.md for why not vcan or udp_multicast here). Two set-ups per robot, each a
master in this process and the nodes in a child process:

* **bare** (the limit): a child answers every SYNC (id 0x80) with as many 8-byte frames as
  the robot's drives send per SYNC (elbow: TPDO1 + TPDO2 + the I/O node = 3; RehabRoby:
  6 TPDO1 + the I/O node = 7), plain python-can, no canopen, no physics.
* **stack**: ``emulated_drives`` (canopen LocalNodes, CiA 402 drive models, the MuJoCo
  plant) configured by SDO and cycled by the driver's own ``MasterBus`` + ``CyclicMaster``
  (prepare -> RPDOs -> SYNC -> TPDOs -> end_cycle), without the ROS publishing of the
  node (that cost is the sim's, measured by loop_latency.py).

Each set-up runs ``--cycles`` SYNCs paced at the robot's control rate (1 kHz elbow, 500 Hz
RehabRoby; sleep to 0.3 ms before the deadline, then spin) and ``--cycles`` unpaced (next
SYNC as soon as the last answer is in). Reported: achieved paced SYNC rate; SYNC interval
jitter |interval - T| (median, p99) taken at the master's send; SYNC -> last answer round
trip (median, p99); the unpaced maximum rate (1 / median cycle). ``limit`` is the bare
loop's figure, ``ratio`` stack / bare. A SYNC whose answers do not all come within 100 ms
counts as lost.

Usage: .venv/bin/python bench/canopen.py [--cycles 3000] [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

_HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))

from common import ROOT, VENV_BIN, Output, format_table, percentile, sleep_until  # noqa: E402

# This file is named like the canopen library: take its directory off the path, or
# ``import canopen`` (in rehab_sim.canopen) would import this script.
sys.path[:] = [p for p in sys.path if Path(p or '.').resolve() != _HERE]
sys.path.insert(0, str(ROOT))

ROBOTS = {'elbow': 3, 'rehabroby': 7}       # answers per SYNC
ANSWER_TIMEOUT = 0.1


def responder(channel: str, answers: int) -> None:
    """The bare loop's far end: every SYNC -> ``answers`` 8-byte frames."""
    from rehab_sim.canopen.localbus import LocalBus
    bus = LocalBus(channel)
    payload = bytes(range(8))
    try:
        while True:
            msg = bus.recv(1.0)
            if msg is None:
                continue
            if msg.arbitration_id == 0x80:
                for i in range(answers):
                    bus.send_raw(0x181 + i, payload)
            elif msg.arbitration_id == 0x7FF:
                return
    finally:
        bus.shutdown()


def _stats(sync_times: list[float], rtts: list[float], period: float, lost: int,
           paced: bool) -> dict[str, Any]:
    intervals = [b - a for a, b in zip(sync_times, sync_times[1:], strict=False)]
    jitter = [abs(i - period) for i in intervals]
    span = sync_times[-1] - sync_times[0] if len(sync_times) > 1 else float('nan')
    out = {
        'cycles': len(sync_times), 'lost': lost,
        'rate_hz': (len(sync_times) - 1) / span if span > 0 else float('nan'),
        'rtt_p50_us': 1e6 * percentile(rtts, 50), 'rtt_p99_us': 1e6 * percentile(rtts, 99),
    }
    if paced:
        out.update(jitter_p50_us=1e6 * percentile(jitter, 50),
                   jitter_p99_us=1e6 * percentile(jitter, 99),
                   jitter_max_us=1e6 * max(jitter) if jitter else float('nan'))
    else:
        out['max_rate_hz'] = 1.0 / percentile(intervals, 50) if intervals else float('nan')
    return out


def bare(channel: str, answers: int, period: float, cycles: int) -> dict[str, Any]:
    from rehab_sim.canopen.localbus import LocalBus, channel_dir, endpoints
    child = subprocess.Popen([sys.executable, __file__, '--responder', str(answers),
                              '--channel', channel])
    bus = LocalBus(channel)
    try:
        deadline = time.monotonic() + 30.0
        while len(endpoints(channel_dir(channel))) < 2:
            if time.monotonic() > deadline or child.poll() is not None:
                raise RuntimeError('the bare responder did not come up')
            time.sleep(0.01)
        result = {}
        for paced in (True, False):
            sync_times: list[float] = []
            rtts: list[float] = []
            lost = 0
            next_t = time.monotonic()
            for _ in range(cycles):
                if paced:
                    sleep_until(next_t)
                    next_t += period
                t0 = time.monotonic()
                bus.send_raw(0x80, b'')
                sync_times.append(t0)
                got = 0
                end = t0 + ANSWER_TIMEOUT
                while got < answers:
                    msg = bus.recv(max(0.0, end - time.monotonic()))
                    if msg is None:
                        break
                    if 0x181 <= msg.arbitration_id < 0x181 + answers:
                        got += 1
                if got < answers:
                    lost += 1
                else:
                    rtts.append(time.monotonic() - t0)
            result['paced' if paced else 'unpaced'] = _stats(sync_times, rtts, period, lost,
                                                             paced)
        bus.send_raw(0x7FF, b'')
        return result
    finally:
        bus.shutdown()
        try:
            child.wait(10)
        except subprocess.TimeoutExpired:
            child.kill()


def stack(robot_name: str, channel: str, period: float, cycles: int,
          log_dir: Path) -> dict[str, Any]:
    import dataclasses

    from rehab_sim.canopen.bus import MasterBus
    from rehab_sim.canopen.core.master import CyclicMaster
    from rehab_sim.canopen.files import load_hardware
    from rehab_sim.core.robots import get_robot
    from tests.support.ros_harness import DomainLease, Graph

    lease = DomainLease()
    graph = Graph(lease.domain_id, log_dir)
    try:
        from tests.canopen.emulation import start_emulated_drives
        start_emulated_drives(graph, robot_name, channel)
        robot = dataclasses.replace(get_robot(robot_name), control_rate=1.0 / period)
        hw = load_hardware(robot_name, robot)
        master = CyclicMaster(hw, 1.0 / period)
        bus = MasterBus(hw, master, channel)
        bus.connect()
        bus.configure()
        for _ in range(20):                  # enable the drives
            frames = master.prepare(time.monotonic())
            bus.send(frames)
            bus.sync()
            bus.wait_delivered(time.monotonic() + ANSWER_TIMEOUT)
            master.end_cycle(time.monotonic())
        result = {}
        try:
            for paced in (True, False):
                sync_times: list[float] = []
                rtts: list[float] = []
                lost = 0
                next_t = time.monotonic()
                for _ in range(cycles):
                    if paced:
                        sleep_until(next_t)
                        next_t += period
                    with bus.lock:
                        frames = master.prepare(time.monotonic())
                    bus.send(frames)
                    t0 = time.monotonic()
                    bus.sync()
                    sync_times.append(t0)
                    ok = bus.wait_delivered(t0 + ANSWER_TIMEOUT)
                    if ok:
                        rtts.append(time.monotonic() - t0)
                    else:
                        lost += 1
                    with bus.lock:
                        master.end_cycle(time.monotonic())
                result['paced' if paced else 'unpaced'] = _stats(sync_times, rtts, period,
                                                                 lost, paced)
            result['fault'] = master.fault.describe() if master.fault else ''
        finally:
            bus.shutdown()
        return result
    finally:
        graph.stop_all()
        lease.release()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--cycles', type=int, default=3000)
    p.add_argument('--quick', action='store_true', help='500 cycles per condition')
    p.add_argument('--robots', default='elbow,rehabroby')
    p.add_argument('--json', type=Path)
    p.add_argument('--responder', type=int, help=argparse.SUPPRESS)
    p.add_argument('--channel', help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.responder is not None:
        responder(args.channel, args.responder)
        return 0
    os.environ.setdefault('REHAB_CAN_DIR', tempfile.mkdtemp(prefix='rehab-can-bench-'))
    os.environ['PATH'] = f'{VENV_BIN}{os.pathsep}{os.environ.get("PATH", "")}'
    cycles = 500 if args.quick else args.cycles
    out = Output('canopen', args.quick)
    from rehab_sim.core.robots import get_robot
    log_dir = Path(tempfile.mkdtemp(prefix='bench-canopen-'))
    for name in args.robots.split(','):
        robot = get_robot(name)
        period = 1.0 / robot.control_rate
        drives = robot.n_joints
        b = bare(f'bench-bare-{name}-{os.getpid()}', ROBOTS[name], period, cycles)
        s = stack(name, f'bench-stack-{name}-{os.getpid()}', period, cycles, log_dir)
        out.details[name] = {'bare': b, 'stack': s, 'rate_hz': robot.control_rate,
                             'answers_per_sync': ROBOTS[name]}
        tag = f'{drives} drive{"s" if drives > 1 else ""} ({name})'
        bp, sp = b['paced'], s['paced']
        out.add(f'canopen SYNC rate, {tag}', sp['rate_hz'], 'Hz', limit=bp['rate_hz'],
                target=f'>= {0.95 * robot.control_rate:g}')
        out.add(f'canopen SYNC jitter p50, {tag}', sp['jitter_p50_us'], 'us',
                limit=bp['jitter_p50_us'])
        out.add(f'canopen SYNC jitter p99, {tag}', sp['jitter_p99_us'], 'us',
                limit=bp['jitter_p99_us'])
        out.add(f'canopen SYNC->TPDOs p50, {tag}', sp['rtt_p50_us'], 'us',
                limit=bp['rtt_p50_us'])
        out.add(f'canopen SYNC->TPDOs p99, {tag}', sp['rtt_p99_us'], 'us',
                limit=bp['rtt_p99_us'])
        out.add(f'canopen max SYNC rate unpaced, {tag}', s['unpaced']['max_rate_hz'], 'Hz',
                limit=b['unpaced']['max_rate_hz'])
        out.add(f'canopen lost SYNC cycles, {tag}', sp['lost'] + s['unpaced']['lost'],
                'cycles', limit=bp['lost'] + b['unpaced']['lost'])
    print(format_table(out.results))
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
