"""The rehab_local inter-process CAN medium: delivery, order, endpoints, bus-off."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from rehab_sim.canopen.localbus import (
    CAN_ERR_BUSOFF,
    CAN_ERR_RESTARTED,
    LocalBus,
    channel_dir,
    inject_bus_off,
)


@pytest.fixture
def channel(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    monkeypatch.setenv('REHAB_CAN_DIR', str(tmp_path))
    yield 'unit'


def _msg(can_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def test_frames_reach_every_other_endpoint_in_order_never_the_sender(channel: str) -> None:
    a, b, c = LocalBus(channel), LocalBus(channel), LocalBus(channel)
    try:
        for i in range(50):
            a.send(_msg(0x180 + (i % 3), bytes([i])))
        for bus in (b, c):
            got = [bus.recv(1.0) for _ in range(50)]
            assert [m.data[0] for m in got if m is not None] == list(range(50))
            assert got[7] is not None and got[7].arbitration_id == 0x181
        assert a.recv(0.05) is None
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_a_new_endpoint_is_reached_at_once_and_a_gone_one_is_dropped(channel: str) -> None:
    a = LocalBus(channel)
    b = LocalBus(channel)
    try:
        assert a.recv(0.05) is None          # b's hello is processed (not a frame)
        a.send(_msg(0x80, b''))
        got = b.recv(1.0)
        assert got is not None and got.arbitration_id == 0x80 and got.dlc == 0
        b.shutdown()
        assert a.recv(0.05) is None          # b's goodbye
        a.send(_msg(0x80, b''))              # nobody left: no error
        assert len(list(channel_dir(channel).glob('*.ep'))) == 1
    finally:
        a.shutdown()
        b.shutdown()


def test_frames_cross_processes(channel: str) -> None:
    a = LocalBus(channel)
    code = ('import can, sys\nfrom rehab_sim.canopen.localbus import LocalBus\n'
            f'b = LocalBus({channel!r})\n'
            'b.send(can.Message(arbitration_id=0x701, data=b"\\x05", is_extended_id=False))\n'
            'b.shutdown()\n')
    try:
        subprocess.run([sys.executable, '-c', code], check=True, env=dict(os.environ),
                       timeout=60)
        got = None
        for _ in range(5):
            got = a.recv(2.0)
            if got is not None:
                break
        assert got is not None and got.arbitration_id == 0x701 and bytes(got.data) == b'\x05'
    finally:
        a.shutdown()


def test_bus_off_error_frames_failed_sends_and_restart(channel: str) -> None:
    a, b = LocalBus(channel), LocalBus(channel)
    try:
        assert inject_bus_off(channel, 0.3) == 2
        err = a.recv(1.0)
        assert err is not None and err.is_error_frame and err.arbitration_id & CAN_ERR_BUSOFF
        with pytest.raises(can.CanOperationError, match='bus-off'):
            a.send(_msg(0x80, b''))
        with pytest.raises(can.CanOperationError, match='bus-off'):
            a.send_raw(0x80, b'')
        restarted = a.recv(2.0)
        assert restarted is not None and restarted.arbitration_id & CAN_ERR_RESTARTED
        b.recv(1.0)                          # b's own bus-off frame
        a.send(_msg(0x80, b''))
        frames = [b.recv(2.0) for _ in range(2)]
        assert any(f is not None and not f.is_error_frame and f.arbitration_id == 0x80
                   for f in frames)
    finally:
        a.shutdown()
        b.shutdown()


def test_channel_names_are_plain(channel: str) -> None:
    with pytest.raises(ValueError, match='plain name'):
        channel_dir('../etc')
