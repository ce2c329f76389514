"""PDO layouts: mapping entries, packing, worst-case frame bits and bus load."""

from __future__ import annotations

import pytest

from rehab_sim.canopen.core.pdo import (
    IO_TPDO1,
    RPDO1,
    RPDO2,
    TPDO1,
    TPDO2,
    MappedObject,
    PdoError,
    PdoLayout,
    bus_load,
    frame_bits,
)


def test_mapping_values_are_index_subindex_bits() -> None:
    assert TPDO1.mapping_values() == (0x60410010, 0x60640020, 0x60770010)
    assert RPDO2.mapping_values() == (0x60FE0120, 0x607A0020)
    assert IO_TPDO1.mapping_values()[3] == 0x64010410
    assert (RPDO1.mapping_index, RPDO1.communication_index) == (0x1600, 0x1400)
    assert (TPDO2.mapping_index, TPDO2.communication_index) == (0x1A01, 0x1801)


def test_pack_is_little_endian_and_round_trips() -> None:
    data = TPDO1.pack(0x0637, -123456, -250)
    assert data == bytes([0x37, 0x06]) + (-123456).to_bytes(4, 'little', signed=True) + \
        (-250).to_bytes(2, 'little', signed=True)
    assert TPDO1.unpack(data) == (0x0637, -123456, -250)
    assert RPDO1.size == 5 and TPDO1.size == 8 and TPDO2.size == 7


def test_out_of_range_and_wrong_length_are_refused() -> None:
    with pytest.raises(PdoError, match='RPDO1'):
        RPDO1.pack(0x1_0000, 0, 10)        # controlword is 16 bits
    with pytest.raises(PdoError, match='7 bytes received'):
        TPDO1.unpack(bytes(7))


def test_a_layout_longer_than_a_frame_is_refused() -> None:
    objs = tuple(MappedObject(f'o{i}', 0x6064, 0, 32, True) for i in range(3))
    with pytest.raises(PdoError, match='96 bits'):
        PdoLayout('TPDO9', 0x180, 1, False, 1, objs)


def test_frame_bits_worst_case_formula() -> None:
    # 8 n + 47 + floor((34 + 8 n - 1) / 4) (Tindell / Davis worst-case stuffing)
    assert frame_bits(0) == 55
    assert frame_bits(8) == 135
    assert frame_bits(5) == 40 + 47 + 18


def test_bus_load_of_the_elbow_cycle() -> None:
    # SYNC + RPDO1 + TPDO1 + TPDO2 + I/O TPDO at 1 kHz on 1 Mbit/s
    load = bus_load([0, 5, 8, 7, 8], 1000.0, 1_000_000)
    assert load == pytest.approx((55 + 105 + 135 + 125 + 135) / 1000.0)
