"""The driver's side of the bus: configure the nodes, then run the SYNC cycle.

:class:`MasterBus` owns a canopen ``Network`` on a python-can bus and a
:class:`~rehab_sim.canopen.core.master.CyclicMaster`. Start-up (:meth:`MasterBus.configure`)
is SDO work, each step checked with the node and the object in the message: device type
(CiA 402 for drives, 401 for I/O nodes), supported modes (cyclic synchronous torque and
profile position), the motor rated torque 0x6076 against the description, then the limits
(0x6072 max torque, 0x607D software position limits, 0x6081 hold velocity), the quick stop
option code, the mode (cyclic synchronous torque), the communication cycle period 0x1006,
the PDO mapping (disable, map, enable, CiA 301 order), the heartbeat producer 0x1017, and
finally NMT start. The cycle (:meth:`MasterBus.sync`) sends the RPDOs the master prepared
and the SYNC; TPDOs, EMCYs, heartbeats and error frames come in on the canopen notifier
thread and go to the master under one lock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import can
import canopen

from .core.hardware import Hardware, JointHardware
from .core.master import CyclicMaster, DriveFrame
from .core.pdo import IO_TPDO1, RPDO1, RPDO2, TPDO1, TPDO2, PdoLayout
from .localbus import open_bus, send_frame

__all__ = ['ConfigurationError', 'MasterBus']

DEVICE_PROFILE_DRIVE = 402
DEVICE_PROFILE_IO = 401
MODE_BITS_NEEDED = {'cyclic synchronous torque': 1 << 9, 'profile position': 1 << 0}
QUICK_STOP_OPTION = 6        # slow down, stay in QUICK STOP ACTIVE (re-enable possible)
SDO_TIMEOUT = 1.0            # s per SDO response


class ConfigurationError(RuntimeError):
    """A node could not be configured: which node, which object, why."""


class _ErrorFrames(can.Listener):
    """Error frames (canopen's own listener drops them) -> the master."""

    def __init__(self, on_error: Callable[[int], None]) -> None:
        self.on_error = on_error

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.on_error(int(msg.arbitration_id))

    def stop(self) -> None:
        pass


class MasterBus:
    """The bus of one robot as the driver sees it (module docstring).

    Args:
        hw: the validated hardware description.
        master: the cyclic master (its ``period`` is the SYNC period).
        channel: overrides the description's bus channel ('' keeps it).
        bus: a python-can bus to use instead of opening one (tests, benchmarks).
    """

    def __init__(self, hw: Hardware, master: CyclicMaster, channel: str = '',
                 bus: can.BusABC | None = None) -> None:
        self.hw = hw
        self.master = master
        self.channel = channel or hw.bus.channel
        self.lock = threading.Lock()
        self.cond = threading.Condition(self.lock)
        self._bus = bus
        self.network = canopen.Network(bus)
        self.network.listeners.append(_ErrorFrames(self._on_error_frame))
        self.nodes: dict[int, canopen.RemoteNode] = {}
        for j in hw.joints:
            self.nodes[j.node_id] = self.network.add_node(j.node_id, str(j.eds))
        for s in hw.sensors:
            if s.source == 'io_node' and s.node_id not in self.nodes:
                assert s.eds is not None
                self.nodes[s.node_id] = self.network.add_node(s.node_id, str(s.eds))
        for node in self.nodes.values():
            # canopen's 0.3 s default is tight for a node busy at boot (and a loaded host).
            node.sdo.RESPONSE_TIMEOUT = SDO_TIMEOUT
        self._drives = {j.node_id for j in hw.joints}
        self._tpdo2 = hw.velocity_source == 'tpdo2'
        self.heartbeats: dict[int, float] = {}
        self.emcys: list[tuple[int, int, int]] = []
        self.sent_syncs = 0
        self.send_failures = 0
        self.sync_times: list[float] = []      # optional record (benchmarks)
        #: set-point watchdog written to the drives (a lock-step driver waits longer)
        self.drive_watchdog_ms = hw.drive_rpdo_timeout_ms
        self.record_syncs = False

    # ------------------------------------------------------------------------- start-up
    def connect(self) -> None:
        if self.network.bus is None:
            self.network.bus = open_bus(self.hw.bus.interface, self.channel,
                                        self.hw.bus.bitrate)
        self.network.connect()
        for nid in self.nodes:
            self.network.subscribe(0x700 + nid, self._on_heartbeat)
            self.network.subscribe(0x80 + nid, self._on_emcy)
            if nid in self._drives:
                self.network.subscribe(TPDO1.cob_id(nid), self._on_tpdo1)
                if self._tpdo2:
                    self.network.subscribe(TPDO2.cob_id(nid), self._on_tpdo2)
            else:
                self.network.subscribe(IO_TPDO1.cob_id(nid), self._on_io)

    def wait_for_nodes(self, timeout: float) -> None:
        """Every node answers an SDO read of its device type within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        missing = set(self.nodes)
        while missing:
            for nid in sorted(missing):
                try:
                    self.nodes[nid].sdo.upload(0x1000, 0)
                    missing.discard(nid)
                except (canopen.SdoCommunicationError, canopen.SdoAbortedError):
                    pass
            if missing and time.monotonic() > deadline:
                raise ConfigurationError(
                    f'node(s) {", ".join(str(n) for n in sorted(missing))} did not answer on '
                    f'{self.hw.bus.interface} {self.channel} within {timeout:g} s (powered, '
                    'wired, right node id and bitrate?)')
            if missing:
                time.sleep(0.05)

    def _sdo(self, nid: int, index: int, sub: int, value: int | None = None,
             what: str = '') -> int:
        node = self.nodes[nid]
        label = f'node {nid} 0x{index:04X}:{sub:02X}' + (f' ({what})' if what else '')
        try:
            obj = node.sdo[index] if sub == 0 and not isinstance(
                node.object_dictionary[index], (canopen.objectdictionary.ODRecord,
                                                canopen.objectdictionary.ODArray)) \
                else node.sdo[index][sub]
            if value is None:
                return int(obj.raw)
            obj.raw = value
            return int(value)
        except KeyError:
            raise ConfigurationError(f'{label}: not in the EDS of the node') from None
        except canopen.SdoAbortedError as exc:
            raise ConfigurationError(f'{label}: the node refused ({exc})') from None
        except canopen.SdoCommunicationError as exc:
            raise ConfigurationError(f'{label}: no answer ({exc})') from None

    def _map(self, nid: int, layout: PdoLayout, enabled: bool = True) -> None:
        """CiA 301 order: disable the PDO, clear the mapping, write it, count it, enable."""
        comm, mapping = layout.communication_index, layout.mapping_index
        cob = layout.cob_id(nid)
        self._sdo(nid, comm, 1, cob | 0x80000000, f'{layout.name} disable')
        if not enabled:
            return
        self._sdo(nid, comm, 2, layout.transmission_type, f'{layout.name} transmission type')
        self._sdo(nid, mapping, 0, 0, f'{layout.name} mapping count')
        for k, value in enumerate(layout.mapping_values(), start=1):
            self._sdo(nid, mapping, k, value, f'{layout.name} mapping {k}')
        self._sdo(nid, mapping, 0, len(layout.objects), f'{layout.name} mapping count')
        self._sdo(nid, comm, 1, cob, f'{layout.name} enable')

    def configure(self, log: Callable[[str], None] = lambda _: None) -> None:
        """SDO configuration of every node, then NMT start (module docstring).

        The nodes are configured in parallel (one SDO channel each), as a master does at
        boot; the first error is raised.
        """
        self.wait_for_nodes(self.hw.boot_timeout)
        self.network.nmt.send_command(0x80)          # everyone PRE-OPERATIONAL
        jobs: list[Callable[[], str]] = [
            lambda j=j: self._configure_drive(j) for j in self.hw.joints]
        jobs += [lambda nid=nid: self._configure_io(nid) for nid in self.hw.io_nodes]
        with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
            results = [pool.submit(job) for job in jobs]
            for r in results:
                log(r.result())
        self.network.nmt.send_command(0x01)          # NMT start, all nodes
        self.master.start(time.monotonic())

    def _configure_drive(self, j: JointHardware) -> str:
        period_us = int(round(self.master.period * 1e6))
        nid = j.node_id
        device = self._sdo(nid, 0x1000, 0, what='device type')
        if device & 0xFFFF != DEVICE_PROFILE_DRIVE:
            raise ConfigurationError(f'node {nid} ({j.name}): device type 0x{device:08X} '
                                     f'is not a CiA {DEVICE_PROFILE_DRIVE} drive')
        modes = self._sdo(nid, 0x6502, 0, what='supported drive modes')
        for mode, bit in MODE_BITS_NEEDED.items():
            if not modes & bit:
                raise ConfigurationError(f'node {nid} ({j.name}): 0x6502 = 0x{modes:08X} '
                                         f'has no {mode} mode')
        rated = self._sdo(nid, 0x6076, 0, what='motor rated torque')
        want = int(round(j.scaling.rated_torque * 1e3))
        if rated != want:
            raise ConfigurationError(
                f'joints[{self.hw.joints.index(j)}].rated_torque: the drive of {j.name} '
                f'(node {nid}) has 0x6076 = {rated} mN*m, the description says {want} '
                'mN*m: torque set-points would be scaled wrong')
        self._sdo(nid, 0x6072, 0, j.max_torque_permille(), 'max torque')
        lo, hi = j.position_limit_counts()
        self._sdo(nid, 0x607D, 1, lo, 'min position limit')
        self._sdo(nid, 0x607D, 2, hi, 'max position limit')
        self._sdo(nid, 0x6081, 0, abs(j.scaling.velocity_counts(j.hold_velocity)),
                  'profile velocity')
        self._sdo(nid, 0x605A, 0, QUICK_STOP_OPTION, 'quick stop option code')
        self._sdo(nid, 0x6060, 0, 10, 'modes of operation: cyclic synchronous torque')
        self._sdo(nid, 0x1006, 0, period_us, 'communication cycle period')
        if 0x2F10 in self.nodes[nid].object_dictionary:
            self._sdo(nid, 0x2F10, 0, min(self.drive_watchdog_ms, 65535), 'set-point watchdog')
        self._map(nid, RPDO1)
        self._map(nid, RPDO2)
        self._map(nid, TPDO1)
        self._map(nid, TPDO2, enabled=self._tpdo2)
        self._sdo(nid, 0x1017, 0, self.hw.heartbeat_producer_ms, 'producer heartbeat')
        return (f'node {nid} ({j.name}): CiA 402 drive configured (max torque '
                f'{j.max_torque_permille()} per mille, limits {lo}..{hi} counts)')

    def _configure_io(self, nid: int) -> str:
        device = self._sdo(nid, 0x1000, 0, what='device type')
        if device & 0xFFFF != DEVICE_PROFILE_IO:
            raise ConfigurationError(f'node {nid}: device type 0x{device:08X} is not a '
                                     f'CiA {DEVICE_PROFILE_IO} I/O node')
        self._map(nid, IO_TPDO1)
        self._sdo(nid, 0x1017, 0, self.hw.heartbeat_producer_ms, 'producer heartbeat')
        return f'node {nid}: CiA 401 I/O node configured'

    # ---------------------------------------------------------------------------- cycle
    def send(self, frames: list[DriveFrame]) -> bool:
        ok = True
        for f in frames:
            ok = self._send(f.cob_id, f.data) and ok
        return ok

    def _send(self, cob_id: int, data: bytes) -> bool:
        now = time.monotonic()
        try:
            send_frame(self.network, cob_id, data)
        except (can.CanError, OSError, RuntimeError) as exc:
            self.send_failures += 1
            with self.lock:
                self.master.on_send(False, now, str(exc))
            return False
        with self.lock:
            self.master.on_send(True, now)
        return True

    def sync(self) -> None:
        """Send the SYNC and open the master's TPDO window."""
        with self.lock:
            self.master.begin_cycle()
        t = time.monotonic()
        self._send(0x80, b'')
        self.sent_syncs += 1
        if self.record_syncs:
            self.sync_times.append(t)

    def wait_delivered(self, deadline: float) -> bool:
        """Wait until every TPDO of this SYNC is in or the monotonic ``deadline``."""
        with self.cond:
            while not self.master.delivered():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return False
                self.cond.wait(left)
        return True

    def shutdown(self) -> None:
        """Zero torque and brakes, power stages off, NMT pre-operational, disconnect."""
        try:
            if self.network.bus is not None:
                with self.lock:
                    frames = self.master.shutdown_frames()
                for _ in range(3):           # RPDO1 acts at SYNC: send it, then SYNC
                    self.send(frames)
                    self._send(0x80, b'')
                self.network.nmt.send_command(0x80)
        finally:
            try:
                self.network.disconnect()
            except Exception:  # noqa: BLE001 - never hide the original error
                pass

    # ----------------------------------------------------------------- notifier thread
    def _on_tpdo1(self, can_id: int, data: bytearray, timestamp: float) -> None:
        try:
            values = TPDO1.unpack(data)
        except ValueError:
            return
        with self.cond:
            self.master.on_tpdo1(can_id - TPDO1.cob_base, values, time.monotonic())
            if self.master.delivered():
                self.cond.notify_all()

    def _on_tpdo2(self, can_id: int, data: bytearray, timestamp: float) -> None:
        try:
            values = TPDO2.unpack(data)
        except ValueError:
            return
        with self.cond:
            self.master.on_tpdo2(can_id - TPDO2.cob_base, values, time.monotonic())
            if self.master.delivered():
                self.cond.notify_all()

    def _on_io(self, can_id: int, data: bytearray, timestamp: float) -> None:
        try:
            values = IO_TPDO1.unpack(data)
        except ValueError:
            return
        with self.cond:
            self.master.on_io(can_id - IO_TPDO1.cob_base, values, time.monotonic())
            if self.master.delivered():
                self.cond.notify_all()

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not data:
            return
        nid = can_id - 0x700
        now = time.monotonic()
        self.heartbeats[nid] = now
        with self.lock:
            self.master.on_heartbeat(nid, int(data[0]), now)

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 3:
            return
        code = int(data[0]) | int(data[1]) << 8
        register = int(data[2])
        nid = can_id - 0x80
        self.emcys.append((nid, code, register))
        with self.lock:
            self.master.on_emcy(nid, code, register, time.monotonic())

    def _on_error_frame(self, error_class: int) -> None:
        with self.lock:
            self.master.on_error_frame(error_class, time.monotonic())
