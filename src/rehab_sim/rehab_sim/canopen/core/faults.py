"""Fault rules of the CANopen driver: what on the bus is a fault, and when.

ROS-free and CAN-free; times are seconds on the caller's monotonic clock, passed in.
:class:`FaultMonitor` is fed every event the bus shell sees and answers with the
:class:`Fault` it amounts to (or None). The driver latches the first fault: torque off,
brakes on, ``STATUS_FAULT`` until an explicit reset with the limb at rest.

Rules:

* **EMCY** with an error code other than 0x00xx ("error reset / no error") -> fault.
  A drive that signals an error is not trusted with torque, warnings included.
* **drive fault**: a statusword in FAULT or FAULT REACTION ACTIVE -> fault (a drive that
  faulted without its EMCY getting through).
* **heartbeat lost**: no heartbeat of a node for ``heartbeat_consumer`` s -> fault (CiA 301
  heartbeat consumer). Until a node's first heartbeat the clock runs from :meth:`start`.
* **NMT state**: once a node has reported OPERATIONAL, a heartbeat reporting anything
  else (a node that rebooted, 0x00, or was stopped, 0x04) -> fault; a node that has not
  reached OPERATIONAL ``boot_timeout`` s after :meth:`start` -> fault.
* **bus-off**: an error frame with the bus-off class (SocketCAN ``CAN_ERR_BUSOFF``), or
  ``send_error_limit`` consecutive failed transmissions -> fault.
* **late PDO**: a node whose synchronous TPDO for a SYNC did not arrive inside the cycle's
  window ``late_pdo_limit`` cycles in a row -> fault (each late cycle is also counted as a
  deadline miss by the driver).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from .cia402 import State

__all__ = ['CAN_ERR_BUSOFF', 'CAN_ERR_RESTARTED', 'Fault', 'FaultKind', 'FaultMonitor',
           'emcy_text']

#: SocketCAN error classes (linux/can/error.h) carried in an error frame's identifier.
CAN_ERR_BUSOFF = 0x00000040
CAN_ERR_RESTARTED = 0x00000100

NMT_OPERATIONAL = 0x05
NMT_NAMES = {0x00: 'boot-up', 0x04: 'stopped', 0x05: 'operational', 0x7F: 'pre-operational'}

#: Error code classes of CiA 301 / 402 (code & mask == value), most specific first.
_EMCY_TEXT: tuple[tuple[int, int, str], ...] = (
    (0x2310, 0xFFFF, 'continuous over-current'),
    (0x3210, 0xFFFF, 'DC link over-voltage'),
    (0x3220, 0xFFFF, 'DC link under-voltage'),
    (0x4310, 0xFFFF, 'drive over-temperature'),
    (0x7305, 0xFFFF, 'incremental encoder fault'),
    (0x8130, 0xFFFF, 'life guard or heartbeat error'),
    (0x8140, 0xFFFF, 'recovered from bus-off'),
    (0x8210, 0xFFFF, 'PDO not processed: length error'),
    (0x8250, 0xFFFF, 'RPDO timeout'),
    (0x8611, 0xFFFF, 'following error'),
    (0x1000, 0xFF00, 'generic error'),
    (0x2000, 0xF000, 'current'),
    (0x3000, 0xF000, 'voltage'),
    (0x4000, 0xF000, 'temperature'),
    (0x5000, 0xFF00, 'device hardware'),
    (0x6000, 0xF000, 'device software'),
    (0x7000, 0xFF00, 'additional modules'),
    (0x8000, 0xF000, 'monitoring / communication'),
    (0x9000, 0xFF00, 'external error'),
    (0xFF00, 0xFF00, 'device specific'),
)


def emcy_text(code: int) -> str:
    """A short description of an EMCY error code."""
    for value, mask, text in _EMCY_TEXT:
        if code & mask == value:
            return text
    return 'unknown error code'


class FaultKind(enum.Enum):
    EMCY = 'EMCY'
    DRIVE_FAULT = 'drive fault'
    HEARTBEAT_LOST = 'heartbeat lost'
    NMT_STATE = 'unexpected NMT state'
    BUS_OFF = 'bus-off'
    LATE_PDO = 'late PDO'
    BOOT = 'start-up'


@dataclass(frozen=True)
class Fault:
    """One fault: what, which node (0: the bus), when, and the details."""

    kind: FaultKind
    node_id: int
    time: float
    code: int = 0
    text: str = ''

    def describe(self) -> str:
        where = f'node {self.node_id}' if self.node_id else 'bus'
        code = f' 0x{self.code:04X}' if self.code else ''
        detail = f': {self.text}' if self.text else ''
        return f'{self.kind.value}{code} ({where}){detail}'


class FaultMonitor:
    """The fault rules of the module docstring for one bus.

    Args:
        node_ids: every node that must deliver heartbeats and synchronous TPDOs.
        heartbeat_consumer: s without a heartbeat before a node counts as lost.
        late_pdo_limit: consecutive late cycles of one node before a fault.
        send_error_limit: consecutive failed transmissions before a bus-off fault.
        boot_timeout: s after :meth:`start` for every node to report OPERATIONAL.
    """

    def __init__(self, node_ids: Sequence[int], heartbeat_consumer: float,
                 late_pdo_limit: int, send_error_limit: int = 3,
                 boot_timeout: float = 2.0) -> None:
        self.node_ids = tuple(node_ids)
        self.heartbeat_consumer = float(heartbeat_consumer)
        self.late_pdo_limit = int(late_pdo_limit)
        self.send_error_limit = int(send_error_limit)
        self.boot_timeout = float(boot_timeout)
        self._operational: set[int] = set()
        self._boot_reported = False
        self.late_cycles = 0                 # cycles with at least one late node (total)
        self._last_hb: dict[int, float] = {}
        self._late: dict[int, int] = {n: 0 for n in self.node_ids}
        self._send_errors = 0
        self._started: float | None = None
        self.expect_operational = False

    def start(self, now: float) -> None:
        """The heartbeat clocks start (nodes not heard from yet get a consumer time)."""
        self._started = now
        self._operational = set()
        self._boot_reported = False
        self._late = {n: 0 for n in self.node_ids}
        self._send_errors = 0

    def on_heartbeat(self, node_id: int, nmt_state: int, now: float) -> Fault | None:
        self._last_hb[node_id] = now
        state = nmt_state & 0x7F
        if state == NMT_OPERATIONAL:
            self._operational.add(node_id)
            return None
        if self.expect_operational and node_id in self._operational:
            self._operational.discard(node_id)
            return Fault(FaultKind.NMT_STATE, node_id, now, state,
                         f'node reports {NMT_NAMES.get(state, hex(state))}, expected '
                         'operational')
        return None

    def on_emcy(self, node_id: int, code: int, register: int, now: float) -> Fault | None:
        if code & 0xFF00 == 0:
            return None                      # error reset / no error
        return Fault(FaultKind.EMCY, node_id, now, code,
                     f'{emcy_text(code)}, error register 0x{register:02X}')

    def on_state(self, node_id: int, state: State | None, now: float) -> Fault | None:
        if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            return Fault(FaultKind.DRIVE_FAULT, node_id, now, 0, f'statusword says {state.value}')
        return None

    def on_error_frame(self, error_class: int, now: float) -> Fault | None:
        if error_class & CAN_ERR_BUSOFF:
            return Fault(FaultKind.BUS_OFF, 0, now, 0, 'the CAN controller reports bus-off')
        return None

    def on_send(self, ok: bool, now: float, detail: str = '') -> Fault | None:
        if ok:
            self._send_errors = 0
            return None
        self._send_errors += 1
        if self._send_errors >= self.send_error_limit:
            return Fault(FaultKind.BUS_OFF, 0, now, 0,
                         f'{self._send_errors} transmissions failed in a row: {detail}')
        return None

    def end_cycle(self, delivered: Iterable[int], now: float) -> list[Fault]:
        """One SYNC cycle ended: ``delivered`` are the nodes whose TPDOs arrived in time.

        Returns the late-PDO and heartbeat faults of this cycle.
        """
        got = set(delivered)
        faults: list[Fault] = []
        late_now = False
        for n in self.node_ids:
            if n in got:
                self._late[n] = 0
                continue
            late_now = True
            self._late[n] += 1
            if self._late[n] == self.late_pdo_limit:
                faults.append(Fault(FaultKind.LATE_PDO, n, now, 0,
                                    f'no TPDO in time for {self._late[n]} SYNC cycles'))
        if late_now:
            self.late_cycles += 1
        if self._started is not None:
            waiting = [n for n in self.node_ids if n not in self._operational]
            if (self.expect_operational and waiting and not self._boot_reported
                    and now - self._started > self.boot_timeout):
                self._boot_reported = True
                faults.append(Fault(FaultKind.BOOT, waiting[0], now, 0,
                                    f'node(s) {", ".join(str(n) for n in waiting)} not '
                                    f'OPERATIONAL {self.boot_timeout:g} s after NMT start'))
            for n in self.node_ids:
                last = self._last_hb.get(n, self._started)
                if now - last > self.heartbeat_consumer:
                    faults.append(Fault(FaultKind.HEARTBEAT_LOST, n, now, 0,
                                        f'no heartbeat for {1e3 * (now - last):.0f} ms '
                                        f'(consumer time {1e3 * self.heartbeat_consumer:.0f} '
                                        'ms)'))
                    self._last_hb[n] = now     # report once per consumer time
        return faults

    def late_count(self, node_id: int) -> int:
        return self._late.get(node_id, 0)
