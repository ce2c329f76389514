"""PDO layouts of the driver and the emulated drives: mapping, packing, bus load.

ROS-free and CAN-free. One :class:`PdoLayout` describes a PDO: its COB-ID base (the node
id is added), its transmission type and its mapped objects. The same layout gives the
mapping parameters the master writes by SDO (0x1600.. / 0x1A00..), the ``struct`` format
that packs and unpacks the frame on the hot path, and its share of the bus load.

Layouts (CiA 402 objects, little endian as CANopen is):

* RPDO1 ``0x200 + id``, synchronous (type 1, acted on at the next SYNC): controlword
  0x6040 u16, target torque 0x6071 i16 (per mille of the motor rated torque 0x6076),
  modes of operation 0x6060 i8.
* RPDO2 ``0x300 + id``, event driven (type 255): digital outputs 0x60FE:01 u32 (bit 0 =
  set brake), target position 0x607A i32 (profile position fallback).
* TPDO1 ``0x180 + id``, synchronous (type 1, sampled at each SYNC): statusword 0x6041 u16,
  position actual value 0x6064 i32 (encoder counts), torque actual value 0x6077 i16.
* TPDO2 ``0x280 + id``, synchronous, optional: velocity actual value 0x606C i32 (counts/s),
  error code 0x603F u16, modes of operation display 0x6061 i8.
* IO_TPDO1 ``0x180 + id`` of a CiA 401 I/O node, synchronous: analogue inputs 0x6401:01..04
  i16 (the force/torque sensor channels).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = [
    'IO_TPDO1',
    'RPDO1',
    'RPDO2',
    'TPDO1',
    'TPDO2',
    'MappedObject',
    'PdoLayout',
    'PdoError',
    'bus_load',
    'frame_bits',
]


class PdoError(ValueError):
    """A PDO layout or payload that cannot be used (says which and why)."""


@dataclass(frozen=True)
class MappedObject:
    """One object mapped into a PDO."""

    name: str
    index: int
    subindex: int
    bits: int
    signed: bool

    @property
    def mapping_value(self) -> int:
        """The 32-bit mapping entry: index << 16 | subindex << 8 | length in bits."""
        return (self.index << 16) | (self.subindex << 8) | self.bits

    @property
    def code(self) -> str:
        codes = {8: 'b', 16: 'h', 32: 'i'}
        if self.bits not in codes:
            raise PdoError(f'{self.name}: {self.bits}-bit objects are not supported')
        c = codes[self.bits]
        return c if self.signed else c.upper()


@dataclass(frozen=True)
class PdoLayout:
    """A PDO: COB-ID base, transmission type and its mapped objects, in frame order.

    Args:
        name: RPDO1, TPDO1, ...
        cob_base: COB-ID without the node id (0x180, 0x200, ...).
        number: PDO number 1..4 (parameter indexes 0x1400 / 0x1800 + number - 1).
        receive: True for an RPDO (the device receives it).
        transmission_type: 1..240 synchronous every n-th SYNC, 254 / 255 event driven.
        objects: the mapped objects.
    """

    name: str
    cob_base: int
    number: int
    receive: bool
    transmission_type: int
    objects: tuple[MappedObject, ...]

    def __post_init__(self) -> None:
        if sum(o.bits for o in self.objects) > 64:
            raise PdoError(f'{self.name}: {sum(o.bits for o in self.objects)} bits mapped, '
                           'a CAN frame holds 64')
        if not 1 <= self.number <= 4:
            raise PdoError(f'{self.name}: PDO number {self.number} is not 1..4')
        object.__setattr__(self, '_struct', struct.Struct('<' + ''.join(
            o.code for o in self.objects)))

    @property
    def size(self) -> int:
        """Payload length, bytes."""
        return sum(o.bits for o in self.objects) // 8

    def cob_id(self, node_id: int) -> int:
        return self.cob_base + int(node_id)

    @property
    def communication_index(self) -> int:
        """0x1400.. (RPDO) or 0x1800.. (TPDO) communication parameter."""
        return (0x1400 if self.receive else 0x1800) + self.number - 1

    @property
    def mapping_index(self) -> int:
        """0x1600.. (RPDO) or 0x1A00.. (TPDO) mapping parameter."""
        return (0x1600 if self.receive else 0x1A00) + self.number - 1

    def mapping_values(self) -> tuple[int, ...]:
        return tuple(o.mapping_value for o in self.objects)

    @property
    def synchronous(self) -> bool:
        return 0 <= self.transmission_type <= 240

    def pack(self, *values: int) -> bytes:
        """The frame payload of the values, in mapping order. Raises PdoError on a value
        out of its object's range."""
        try:
            return bytes(self._s.pack(*values))
        except struct.error as exc:
            raise PdoError(f'{self.name}: cannot pack {values}: {exc}') from None

    def unpack(self, data: bytes | bytearray) -> tuple[int, ...]:
        """The mapped values of a received payload. Raises PdoError on a wrong length
        (an EMCY 0x8210 "PDO not processed due to length error" on a device)."""
        if len(data) != self.size:
            raise PdoError(f'{self.name}: {len(data)} bytes received, the mapping has '
                           f'{self.size}')
        return tuple(int(v) for v in self._s.unpack(bytes(data)))

    @property
    def _s(self) -> struct.Struct:
        s: struct.Struct = self.__dict__['_struct']
        return s


def _obj(name: str, index: int, subindex: int, bits: int, signed: bool) -> MappedObject:
    return MappedObject(name, index, subindex, bits, signed)


RPDO1 = PdoLayout('RPDO1', 0x200, 1, True, 1, (
    _obj('controlword', 0x6040, 0, 16, False),
    _obj('target_torque', 0x6071, 0, 16, True),
    _obj('modes_of_operation', 0x6060, 0, 8, True),
))
RPDO2 = PdoLayout('RPDO2', 0x300, 2, True, 255, (
    _obj('digital_outputs', 0x60FE, 1, 32, False),
    _obj('target_position', 0x607A, 0, 32, True),
))
TPDO1 = PdoLayout('TPDO1', 0x180, 1, False, 1, (
    _obj('statusword', 0x6041, 0, 16, False),
    _obj('position_actual', 0x6064, 0, 32, True),
    _obj('torque_actual', 0x6077, 0, 16, True),
))
TPDO2 = PdoLayout('TPDO2', 0x280, 2, False, 1, (
    _obj('velocity_actual', 0x606C, 0, 32, True),
    _obj('error_code', 0x603F, 0, 16, False),
    _obj('modes_of_operation_display', 0x6061, 0, 8, True),
))
IO_TPDO1 = PdoLayout('IO_TPDO1', 0x180, 1, False, 1, tuple(
    _obj(f'analog_input_{k}', 0x6401, k, 16, True) for k in range(1, 5)))

#: Digital output bit of 0x60FE:01 that engages the holding brake (CiA 402 "set brake").
BRAKE_OUTPUT_BIT = 1 << 0


def frame_bits(data_bytes: int) -> int:
    """Worst-case bits of a classic CAN frame with an 11-bit identifier, bit stuffing and
    the 3-bit interframe space: ``8 n + 47 + floor((34 + 8 n - 1) / 4)`` (135 bits for
    8 data bytes, 55 for an empty SYNC)."""
    if not 0 <= data_bytes <= 8:
        raise PdoError(f'a classic CAN frame carries 0..8 bytes, not {data_bytes}')
    return 8 * data_bytes + 47 + (34 + 8 * data_bytes - 1) // 4


def bus_load(frames_per_cycle: list[int], rate_hz: float, bitrate: int) -> float:
    """Worst-case fraction of the bus a cycle takes: ``frames_per_cycle`` lists the
    payload sizes (bytes) of the frames sent each cycle (SYNC, RPDOs, TPDOs)."""
    if rate_hz <= 0 or bitrate <= 0:
        raise PdoError('rate and bitrate must be > 0')
    return sum(frame_bits(n) for n in frames_per_cycle) * rate_hz / bitrate
