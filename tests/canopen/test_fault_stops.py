"""Bus faults put canopen_driver_node in its safe stop, and the supervisor latches.

One graph (emulated elbow drives, the driver, the real supervisor_node) and four faults in
turn, injected the way they happen: a drive's EMCY (over-current), a drive whose heartbeat
stops, a bus-off of the whole wire, a drive whose TPDOs come late. Each must give a
robot_state with STATUS_FAULT (torque off, brake on) within its bound, measured from the
injection to the stamp (the SYNC time) of the first faulted state; the supervisor must go
to FAULT; the driver must name the fault in /diagnostics. Then the cause is cleared, the
driver reset (at rest: the brake holds) and the next fault follows.

Bounds: the rule's own time (EMCY and bus-off: immediate; heartbeat: the 300 ms consumer
time; late PDO: 15 late cycles of the 50 Hz SYNC, allowed twice the period on a loaded
machine, and counted in states: at most 18 after the injection) plus the contract's 250 ms
within which a failure must be noticed (docs/driver_contract.md: liveliness lease 0.2 s,
the supervisor's 250 ms); typical values are far below (docs/hardware.md). The rule times
are wider than the shipped descriptions' (100 ms, 50 ms) so a loaded CI machine does not
fault the graph before the injection.
The late PDO: the drive's TPDOs leave 2 s after their SYNC (far outside the window;
a TPDO late by whole periods would otherwise look like an older sample arriving on time).
The graph runs at a 50 Hz SYNC (tests/canopen/elbow_50hz.yaml).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import canopen
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import Trigger

from rehab_interfaces.msg import EffortCommand, RobotState, SessionState
from rehab_sim import contract
from rehab_sim.canopen.files import eds_dir
from rehab_sim.canopen.localbus import LocalBus, inject_bus_off
from tests.canopen.emulation import DRIVER, bus_channel, start_emulated_drives
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

pytestmark = [pytest.mark.graph, pytest.mark.timeout(240)]

FAULT = RobotState.STATUS_FAULT
HARDWARE = str(Path(__file__).with_name('elbow_50hz.yaml'))
RATE = 50.0
NOTICE_S = 0.25         # the contract: a failure is noticed within 250 ms


class ServiceTool:
    """A second device on the bus writing the emulator's fault-injection objects by SDO."""

    def __init__(self, channel: str) -> None:
        self.network = canopen.Network(LocalBus(channel))
        self.network.connect()
        self.node = self.network.add_node(1, str(eds_dir() / 'rehab_servo.eds'))
        self.node.sdo.RESPONSE_TIMEOUT = 3.0     # a loaded machine

    def write(self, index: int, value: int) -> float:
        """SDO download; returns the wall time it was acknowledged (the fault is active)."""
        self.node.sdo[index].raw = value
        return time.time()

    def close(self) -> None:
        self.network.disconnect()


@pytest.fixture
def station(graph: Graph, ros: RosClient) -> Iterator[dict[str, Any]]:
    channel = bus_channel(graph, 'faults')
    start_emulated_drives(graph, 'elbow', channel, hardware=HARDWARE, control_rate=RATE,
                          initial_position=[1.0])
    states: list[RobotState] = []
    ros.node.create_subscription(RobotState, contract.ROBOT_STATE, states.append,
                                 contract.control_qos())
    sup_states: list[SessionState] = []
    ros.node.create_subscription(SessionState, contract.SUPERVISOR_STATE, sup_states.append,
                                 contract.latched_qos())
    diags: list[DiagnosticArray] = []
    ros.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, diags.append, 50)
    # A controller that answers every state with zero effort (the driver is commanded).
    pub = ros.node.create_publisher(EffortCommand, contract.EFFORT_COMMAND,
                                    contract.control_qos())

    def answer(s: RobotState) -> None:
        pub.publish(EffortCommand(header=s.header, tick=s.tick, name=list(s.name),
                                  effort=[0.0] * len(s.name), controller='fault_test'))

    ros.node.create_subscription(RobotState, contract.ROBOT_STATE, answer,
                                 contract.latest_state_qos())
    driver = graph.start(DRIVER, name='driver', params={
        'robot': 'elbow', 'hardware': HARDWARE, 'can_channel': channel, 'control_rate': RATE,
        'diagnostics_period': 0.1})
    graph.start('supervisor_node', name='supervisor', params={'robot': 'elbow',
                                                              'use_sim_time': False})
    ros.spin_until(lambda: bool(states), timeouts.NODE_START, 'the first robot_state')
    ros.spin_until(lambda: bool(sup_states), timeouts.NODE_START, 'the supervisor state')
    tool = ServiceTool(channel)
    try:
        yield {'channel': channel, 'states': states, 'sup': sup_states, 'diags': diags,
               'tool': tool, 'driver': driver}
    finally:
        tool.close()


def _fault_after(ros: RosClient, states: list[RobotState], t0: float, what: str
                 ) -> RobotState:
    def found() -> RobotState | None:
        for s in states:
            if s.status & FAULT and s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec >= t0:
                return s
        return None

    last = states[-1] if states else None
    ros.spin_until(lambda: found() is not None, timeouts.MESSAGE,
                   f'STATUS_FAULT after {what} (last state: tick '
                   f'{getattr(last, "tick", None)}, status {getattr(last, "status", None)}, '
                   f'{len(states)} states)')
    s = found()
    assert s is not None
    return s


def _stamp(s: RobotState) -> float:
    return s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec


def _diag_fault(diags: list[DiagnosticArray]) -> str:
    for arr in reversed(diags):
        for st in arr.status:
            if not st.hardware_id.startswith('canopen:'):
                continue        # the supervisor publishes /diagnostics too
            for kv in st.values:
                if kv.key == 'fault' and kv.value:
                    return kv.value
    return ''


def _recover(ros: RosClient, st: dict[str, Any], clear: Callable[[], None]) -> None:
    clear()
    deadline = time.monotonic() + timeouts.NODE_START
    while True:      # the brake holds: at rest; the cause may take a cycle to clear
        res = ros.call(Trigger, 'sim/reset', resend_every=timeouts.SERVICE_RESEND)
        if res.success:
            break
        assert time.monotonic() < deadline, res.message
        ros.spin_for(0.2)
    n0 = len(st['states'])
    ros.spin_until(lambda: any(not s.status & FAULT for s in st['states'][n0:]),
                   timeouts.MESSAGE, 'a state without STATUS_FAULT after the reset')
    deadline = time.monotonic() + timeouts.NODE_START
    while True:     # the supervisor's reset: refused until it has fresh states at rest
        res = ros.call(Trigger, 'reset', resend_every=timeouts.SERVICE_RESEND)
        if res.success:
            break
        assert time.monotonic() < deadline, res.message
        ros.spin_for(0.2)
    ros.spin_until(lambda: st['sup'][-1].state != SessionState.STATE_FAULT, timeouts.MESSAGE,
                   'the supervisor leaving FAULT')


def test_emcy_heartbeat_bus_off_late_pdo_each_stop_the_driver(
        ros: RosClient, station: dict[str, Any]) -> None:
    tool: ServiceTool = station['tool']
    states: list[RobotState] = station['states']
    period = 1.0 / RATE
    cases: list[tuple[str, Callable[[], float], float, str, Callable[[], None]]] = [
        ('EMCY', lambda: (tool.write(0x2F01, 0x2310), tool.write(0x2F00, 1))[1],
         NOTICE_S, 'EMCY 0x2310', lambda: tool.write(0x2F00, 0) and None),
        ('heartbeat', lambda: tool.write(0x2F00, 2), 0.300 + NOTICE_S, 'heartbeat lost',
         lambda: tool.write(0x2F00, 0) and None),
        ('bus-off', lambda: (inject_bus_off(station['channel'], 0.3), time.time())[1],
         NOTICE_S, 'bus-off', lambda: None),
        ('late PDO', lambda: (tool.write(0x2F02, 2_000_000), tool.write(0x2F00, 3))[1],
         2 * 15 * period + NOTICE_S, 'late PDO', lambda: tool.write(0x2F00, 0) and None),
    ]
    latencies = {}
    ros.spin_until(lambda: any(not x.status & (FAULT | RobotState.STATUS_WATCHDOG)
                               for x in states[-5:]), timeouts.NODE_START,
                   'the driver commanded and without fault before the first injection')
    for name, inject, bound, text, clear in cases:
        n_sup = len(station['sup'])
        t0 = inject()
        s = _fault_after(ros, states, t0, name)
        latency = _stamp(s) - t0
        latencies[name] = latency
        assert latency <= bound + period, (name, latency, bound)
        if name == 'late PDO':
            # the rule counts SYNC cycles: the fault comes at the 15th late one
            cycles = [x for x in states if t0 <= _stamp(x) <= _stamp(s)]
            assert len(cycles) <= 15 + 3, (len(cycles), [x.tick for x in cycles])
        t_fault = _stamp(s)
        ros.spin_until(lambda t=t_fault: any(_stamp(x) > t + 2 * period for x in states),
                       timeouts.MESSAGE, f'states after the {name} fault')
        later = [x for x in states if _stamp(x) > _stamp(s) + 2 * period]
        assert all(x.status & FAULT and not any(x.effort) for x in later), name   # torque off
        ros.spin_until(lambda n=n_sup: any(m.state == SessionState.STATE_FAULT
                                           for m in station['sup'][n:]),
                       timeouts.MESSAGE, f'the supervisor latching FAULT after {name}')
        ros.spin_until(lambda t=text: t in _diag_fault(station['diags']), timeouts.MESSAGE,
                       f'/diagnostics naming {text}')
        if name == 'bus-off':
            # the wire comes back after 0.3 s: the tool's own controller says when
            bus = tool.network.bus
            ros.spin_until(lambda b=bus: not b.bus_off, timeouts.MESSAGE, 'the bus back')
        _recover(ros, station, clear)
    print('fault -> STATUS_FAULT stamp latency, ms:',
          {k: round(1e3 * v, 1) for k, v in latencies.items()})
    # Safety in depth: a driver that dies (SIGKILL, no shutdown frames) leaves the drive
    # without set-points; its own watchdog faults it (EMCY 0x8250), brake on, torque off.
    station['driver'].kill()
    deadline = time.monotonic() + timeouts.MESSAGE
    while True:
        status = int(tool.node.sdo[0x6041].raw)
        if status & 0x4F == 0x08:
            break
        assert time.monotonic() < deadline, f'statusword 0x{status:04X}'
        ros.spin_for(0.05)
    assert int(tool.node.sdo[0x603F].raw) == 0x8250
