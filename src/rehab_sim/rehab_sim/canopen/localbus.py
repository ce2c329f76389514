"""``rehab_local``: an emulated CAN bus between processes of one machine, for python-can.

Why: SocketCAN's ``vcan`` needs a kernel module that containers and CI machines often
lack (here: ``ip link add dev vcan0 type vcan`` -> "Unknown device type"); python-can's
``virtual`` interface joins buses inside one process only; its ``udp_multicast`` interface
sends to a multicast group, whose route on a machine without a multicast-capable loopback
leaves through the network interface. This bus never leaves the machine: every endpoint is
a UDP socket on 127.0.0.1 registered by a file in one directory per channel, and a frame is
sent to every other endpoint (a broadcast medium, like the wire). UDP rather than AF_UNIX
datagrams: a Unix datagram socket queues at most ``net.unix.max_dgram_qlen`` (10) frames,
so a receiver descheduled for two SYNC cycles of six drives lost frames; a UDP socket
queues by bytes (1 MiB here, thousands of frames). See docs/hardware.md for the measured
figures and when to use SocketCAN instead.

Semantics:

* frames from one endpoint arrive in order at every other endpoint; an endpoint never
  receives its own frames; there is no arbitration and no bit time (the bus load is
  checked by the hardware description, not emulated);
* a new endpoint announces itself, so peers send to it at once; endpoints of dead
  processes are dropped at the first failed send;
* :func:`inject_bus_off` puts every endpoint of a channel into bus-off for a while (a
  short circuit of the wire): each receives an error frame with the SocketCAN bus-off
  class, its transmissions fail with ``can.CanOperationError`` and nothing is received;
  afterwards an error frame with the "restarted" class arrives.
"""

from __future__ import annotations

import logging
import os
import select
import socket
import struct
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import can

__all__ = ['LocalBus', 'channel_dir', 'endpoints', 'inject_bus_off', 'open_bus', 'send_frame']

LOOPBACK = '127.0.0.1'
CAN_ERR_BUSOFF = 0x00000040
CAN_ERR_RESTARTED = 0x00000100

_KIND_DATA, _KIND_HELLO, _KIND_BYE, _KIND_BUSOFF = 0, 1, 2, 3
_FRAME = struct.Struct('<BBIBd8s')     # kind, flags, id, dlc, value (bus-off end), data
_EXTENDED, _REMOTE, _ERROR = 1, 2, 4
_RESCAN_S = 0.5
_COARSE_NS = 20_000_000


def channel_dir(channel: str) -> Path:
    """The directory of a channel's endpoints (``REHAB_CAN_DIR`` overrides the root)."""
    if not channel or '/' in channel or channel.startswith('.'):
        raise ValueError(f'rehab_local channel {channel!r}: a plain name is needed')
    root = Path(os.environ.get('REHAB_CAN_DIR') or
                Path(tempfile.gettempdir()) / f'rehab-can-{os.getuid()}')
    return root / channel


class LocalBus(can.BusABC):
    """A python-can bus on the ``rehab_local`` emulated medium (module docstring).

    Args:
        channel: the bus name; endpoints with the same name share the medium.
        receive_buffer: socket receive buffer, bytes (frames beyond it are dropped and
            counted in ``dropped``, as a receiver overrun would lose them).
    """

    def __init__(self, channel: str, can_filters: Any = None, receive_buffer: int = 1 << 20,
                 **kwargs: object) -> None:
        self._dir = channel_dir(str(channel))
        self._dir.mkdir(parents=True, exist_ok=True)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, receive_buffer)
        self._sock.bind((LOOPBACK, 0))
        self._port = int(self._sock.getsockname()[1])
        self._sock.setblocking(False)
        self._path = self._dir / f'{os.getpid()}-{self._port}.ep'
        self._path.touch()
        self._lock = threading.Lock()
        self._peers: tuple[tuple[str, int], ...] = ()
        self._scanned = 0.0
        self._dir_mtime = -1
        self._busoff_until = 0.0
        self._busoff_reported = False
        self.dropped = 0
        self.sent = 0
        self.channel = str(channel)
        self.channel_info = f'rehab_local {channel} ({self._path.name})'
        self._scan()
        self._broadcast(_FRAME.pack(_KIND_HELLO, 0, 0, 0, 0.0, b''))
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    # ---------------------------------------------------------------------- the medium
    def _scan(self) -> None:
        try:
            self._dir_mtime = os.stat(self._dir).st_mtime_ns
        except OSError:
            self._dir_mtime = -1
        peers = []
        for p in endpoints(self._dir):
            port = int(p.stem.split('-')[1])
            if port != self._port:
                peers.append((LOOPBACK, port))
        with self._lock:
            self._peers = tuple(sorted(peers))
            self._scanned = time.monotonic()

    def _drop_peer(self, addr: Any) -> None:
        with self._lock:
            self._peers = tuple(p for p in self._peers if p != addr)

    def _add_peer(self, addr: Any) -> None:
        if isinstance(addr, tuple) and addr[1] != self._port:
            peer = (LOOPBACK, int(addr[1]))
            with self._lock:
                if peer not in self._peers:
                    self._peers = (*self._peers, peer)

    def _broadcast(self, payload: bytes) -> int:
        # An endpoint that binds or goes changes the directory: rescan then (file times are
        # coarse, so also while the last change is younger than their granularity).
        try:
            mtime = os.stat(self._dir).st_mtime_ns
        except OSError:
            mtime = -2
        if (mtime != self._dir_mtime or time.time_ns() - mtime < _COARSE_NS
                or time.monotonic() - self._scanned > _RESCAN_S):
            self._scan()
        delivered = 0
        for peer in self._peers:
            try:
                self._sock.sendto(payload, peer)
                delivered += 1
            except BlockingIOError:
                self.dropped += 1          # our send queue is full
            except OSError:
                self._drop_peer(peer)
        return delivered

    # ------------------------------------------------------------------- python-can API
    @property
    def bus_off(self) -> bool:
        return self._busoff_until > 0.0 and time.monotonic() < self._busoff_until

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError('rehab_local: the bus is shut down')
        if self.bus_off:
            raise can.CanOperationError('rehab_local: controller is bus-off', error_code=105)
        flags = ((_EXTENDED if msg.is_extended_id else 0) | (_REMOTE if msg.is_remote_frame
                                                              else 0))
        data = bytes(msg.data)
        self._broadcast(_FRAME.pack(_KIND_DATA, flags, int(msg.arbitration_id), len(data), 0.0,
                                    data))
        self.sent += 1

    def send_raw(self, can_id: int, data: bytes) -> None:
        """Send a standard data frame without building a ``can.Message`` (hot path)."""
        if self.bus_off:
            raise can.CanOperationError('rehab_local: controller is bus-off', error_code=105)
        self._broadcast(_FRAME.pack(_KIND_DATA, 0, can_id, len(data), 0.0, data))
        self.sent += 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            now = time.monotonic()
            if self._busoff_reported and now >= self._busoff_until:
                self._busoff_reported = False
                return self._error_frame(CAN_ERR_RESTARTED), False
            wait = None if deadline is None else max(0.0, deadline - now)
            if self._busoff_reported:
                left = self._busoff_until - now
                wait = left if wait is None else min(wait, left)
            ready, _, _ = select.select([self._sock], [], [], wait)
            if not ready:
                if deadline is not None and time.monotonic() >= deadline:
                    return None, False
                continue
            try:
                payload, sender = self._sock.recvfrom(64)
            except BlockingIOError:
                continue
            except OSError:
                if self._is_shutdown:
                    return None, False
                raise
            kind, flags, can_id, dlc, value, data = _FRAME.unpack(payload)
            if kind == _KIND_HELLO:
                self._add_peer(sender)
                continue
            if kind == _KIND_BYE:
                self._drop_peer((LOOPBACK, int(sender[1])))
                continue
            if kind == _KIND_BUSOFF:
                self._busoff_until = value     # CLOCK_MONOTONIC is one clock per machine
                self._busoff_reported = True
                return self._error_frame(CAN_ERR_BUSOFF), False
            if self.bus_off:
                continue                   # nothing is received while bus-off
            msg = can.Message(timestamp=time.time(), arbitration_id=can_id,
                              is_extended_id=bool(flags & _EXTENDED),
                              is_remote_frame=bool(flags & _REMOTE), dlc=dlc,
                              data=data[:dlc], channel=self.channel)
            return msg, False

    def _error_frame(self, error_class: int) -> can.Message:
        return can.Message(timestamp=time.time(), arbitration_id=error_class,
                           is_error_frame=True, dlc=8, data=bytes(8), channel=self.channel)

    def _send_periodic_internal(self, msgs: Any, period: float, duration: float | None = None,
                                autostart: bool = True, modifier_callback: Any = None) -> Any:
        """Periodic frames (heartbeats) that outlive a bus-off, as a CAN controller's
        cyclic transmissions resume after its recovery: a failed send is skipped, not the
        end of the task (python-can's default thread stops at the first error)."""
        from can.broadcastmanager import ThreadBasedCyclicSendTask
        # The task logs every failed send; during a bus-off that is every period.
        logging.getLogger('can.bcm').setLevel(logging.CRITICAL)
        if not hasattr(self, '_periodic_lock'):
            self._periodic_lock = threading.Lock()
        return ThreadBasedCyclicSendTask(
            bus=self, lock=self._periodic_lock, messages=msgs, period=period,
            duration=duration, on_error=lambda exc: True, autostart=autostart,
            modifier_callback=modifier_callback)

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        try:
            self._broadcast(_FRAME.pack(_KIND_BYE, 0, 0, 0, 0.0, b''))
        except OSError:
            pass
        self._sock.close()
        try:
            self._path.unlink()
        except FileNotFoundError:
            pass


def endpoints(directory: Path) -> list[Path]:
    """The live endpoints of a channel directory; files of ended processes are removed
    (so a port the system gives to someone else later is never sent to)."""
    out = []
    try:
        files = list(directory.glob('*.ep'))
    except OSError:
        return out
    for p in files:
        try:
            pid = int(p.stem.split('-')[0])
            int(p.stem.split('-')[1])
        except (ValueError, IndexError):
            continue
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            try:
                p.unlink()
            except OSError:
                pass
            continue
        except PermissionError:
            pass
        out.append(p)
    return out


def inject_bus_off(channel: str, duration: float) -> int:
    """Put every endpoint of ``channel`` into bus-off for ``duration`` s (a wire short);
    returns the number of endpoints reached."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    until = time.monotonic() + float(duration)
    reached = 0
    try:
        for peer in endpoints(channel_dir(channel)):
            try:
                sock.sendto(_FRAME.pack(_KIND_BUSOFF, 0, 0, 0, until, b''),
                            (LOOPBACK, int(peer.stem.split('-')[1])))
                reached += 1
            except OSError:
                pass
    finally:
        sock.close()
    return reached


def send_frame(network: Any, can_id: int, data: bytes) -> None:
    """Send one standard frame on a canopen network: the raw path of :class:`LocalBus`,
    ``Network.send_message`` on any other bus. Raises ``can.CanError`` when it fails."""
    bus = network.bus
    if isinstance(bus, LocalBus):
        bus.send_raw(can_id, data)
    else:
        network.send_message(can_id, data)


def open_bus(interface: str, channel: str, bitrate: int) -> can.BusABC:
    """A python-can bus: ``rehab_local`` here, any other interface through ``can.Bus``."""
    if interface == 'rehab_local':
        return LocalBus(channel)
    return can.Bus(interface=interface, channel=channel, bitrate=bitrate)
