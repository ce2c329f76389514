"""Fault rules: EMCY, drive state, heartbeat, NMT, bus-off, late PDOs."""

from __future__ import annotations

from rehab_sim.canopen.core.cia402 import State
from rehab_sim.canopen.core.faults import (
    CAN_ERR_BUSOFF,
    CAN_ERR_RESTARTED,
    FaultKind,
    FaultMonitor,
    emcy_text,
)


def _monitor() -> FaultMonitor:
    m = FaultMonitor([1, 2], heartbeat_consumer=0.1, late_pdo_limit=3, send_error_limit=3,
                     boot_timeout=1.0)
    m.start(0.0)
    m.expect_operational = True
    return m


def test_emcy_is_a_fault_but_error_reset_is_not() -> None:
    m = _monitor()
    f = m.on_emcy(1, 0x2310, 0x03, 0.5)
    assert f is not None and f.kind is FaultKind.EMCY and f.code == 0x2310
    assert 'over-current' in f.describe() and 'node 1' in f.describe()
    assert m.on_emcy(1, 0x0000, 0x00, 0.6) is None
    assert emcy_text(0x8250) == 'RPDO timeout' and emcy_text(0x4321) == 'temperature'


def test_statusword_fault_states() -> None:
    m = _monitor()
    assert m.on_state(2, State.FAULT, 0.0) is not None
    assert m.on_state(2, State.FAULT_REACTION_ACTIVE, 0.0) is not None
    assert m.on_state(2, State.OPERATION_ENABLED, 0.0) is None


def test_heartbeat_lost_after_the_consumer_time_only() -> None:
    m = _monitor()
    for t in (0.02, 0.04, 0.06):
        m.on_heartbeat(1, 5, t)
        m.on_heartbeat(2, 5, t)
    assert m.end_cycle([1, 2], 0.15) == []          # 90 ms since the last one
    m.on_heartbeat(2, 5, 0.15)
    faults = m.end_cycle([1, 2], 0.161)             # node 1: 101 ms
    assert [(f.kind, f.node_id) for f in faults] == [(FaultKind.HEARTBEAT_LOST, 1)]
    assert m.end_cycle([1, 2], 0.17) == []           # reported once per consumer time


def test_a_node_never_heard_of_counts_from_start() -> None:
    m = _monitor()
    m.on_heartbeat(1, 5, 0.05)
    faults = m.end_cycle([1, 2], 0.11)
    assert [(f.kind, f.node_id) for f in faults] == [(FaultKind.HEARTBEAT_LOST, 2)]


def test_nmt_state_change_after_operational_is_a_fault() -> None:
    m = _monitor()
    assert m.on_heartbeat(1, 0x7F, 0.01) is None     # still pre-operational after start
    assert m.on_heartbeat(1, 0x05, 0.02) is None
    f = m.on_heartbeat(1, 0x00, 0.03)                # rebooted
    assert f is not None and f.kind is FaultKind.NMT_STATE and 'boot-up' in f.text


def test_boot_timeout_names_the_missing_node() -> None:
    m = _monitor()
    for t in (0.3, 0.6, 0.9, 1.05):
        m.on_heartbeat(1, 5, t)
        m.on_heartbeat(2, 0x7F, t)
    faults = m.end_cycle([1, 2], 1.06)
    assert [(f.kind, f.node_id) for f in faults] == [(FaultKind.BOOT, 2)]


def test_bus_off_from_error_frames_and_failed_sends() -> None:
    m = _monitor()
    assert m.on_error_frame(CAN_ERR_RESTARTED, 0.0) is None
    f = m.on_error_frame(CAN_ERR_BUSOFF | 0x4, 0.0)
    assert f is not None and f.kind is FaultKind.BUS_OFF and f.node_id == 0
    assert m.on_send(False, 0.1, 'x') is None
    assert m.on_send(True, 0.1) is None               # a success resets the count
    assert m.on_send(False, 0.2) is None and m.on_send(False, 0.3) is None
    f = m.on_send(False, 0.4, 'ENOBUFS')
    assert f is not None and f.kind is FaultKind.BUS_OFF and 'ENOBUFS' in f.text


def test_late_pdo_needs_consecutive_late_cycles() -> None:
    m = _monitor()
    for t in (0.001, 0.002):
        m.on_heartbeat(1, 5, t)
        m.on_heartbeat(2, 5, t)
        assert m.end_cycle([1], t) == []
    assert m.end_cycle([1, 2], 0.003) == []           # node 2 in time again: count restarts
    assert m.end_cycle([1], 0.004) == [] and m.end_cycle([1], 0.005) == []
    faults = m.end_cycle([1], 0.006)
    assert [(f.kind, f.node_id) for f in faults] == [(FaultKind.LATE_PDO, 2)]
    assert m.late_cycles == 5
