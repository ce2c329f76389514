"""Bulk decoding of CDR messages whose byte layout repeats (ROS-free, numpy only).

A topic of a session publishes the same message shape over and over: the same joint names,
the same array lengths, the same strings; only the numbers change. Such messages share one
*layout*: every field sits at the same byte offset. :func:`plan_layout` walks one message
(XCDR1, little endian, as ROS 2 writes it) and records where each numeric field lives and
which bytes every message of the layout must repeat (the encapsulation header, each length
or count word, the bytes of each string). :meth:`Layout.matches` checks a whole matrix of
same-length messages at once against those bytes, and :meth:`Layout.column` reads a field
of all matching messages as one numpy array. So a bag's hundred thousand states cost a few
numpy calls instead of one Python object per message.

The walker is as strict as the per-message decoder of ``rosbags`` (string terminators,
UTF-8, sequence bounds, the message fitting its bytes): a message it cannot plan is left to
the per-message decoder, so the two paths accept and refuse the same messages.

Field definitions come as ``fields(msgtype) -> [(name, desc), ...]`` in the ``rosbags``
typestore form: ``desc`` is ``(1, (base, bound))`` for a primitive or string, ``(2, type)``
for a nested message, ``(3, (desc, length))`` for a fixed array and ``(4, (desc, bound))``
for a sequence.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ['CdrLayoutError', 'FieldDefs', 'Layout', 'Slot', 'plan_layout', 'rows_of']

BASE, NAME, ARRAY, SEQUENCE = 1, 2, 3, 4
HEADER = 4   # encapsulation header: CDR offsets are counted from its end

#: Primitive type -> (size in bytes, little-endian numpy dtype).
PRIMITIVES: dict[str, tuple[int, str]] = {
    'bool': (1, 'u1'), 'byte': (1, 'u1'), 'char': (1, 'u1'), 'int8': (1, 'i1'),
    'uint8': (1, 'u1'), 'int16': (2, '<i2'), 'uint16': (2, '<u2'), 'int32': (4, '<i4'),
    'uint32': (4, '<u4'), 'float32': (4, '<f4'), 'int64': (8, '<i8'), 'uint64': (8, '<u8'),
    'float64': (8, '<f8'),
}

FieldDefs = Callable[[str], Sequence[tuple[str, Any]]]
U8 = NDArray[np.uint8]


class CdrLayoutError(ValueError):
    """A message cannot be planned as a fixed layout (not little-endian CDR, a type the
    planner does not handle, or bytes that do not decode); decode it one by one instead."""


@dataclass(frozen=True)
class Slot:
    """Where a numeric field lives: byte offset from the start of the message (header
    included), primitive type and element count (-1 for a scalar)."""

    offset: int
    base: str
    count: int


@dataclass(frozen=True)
class Layout:
    """The byte layout shared by messages of one type with the same strings and lengths.

    ``size`` is the number of bytes a message of the layout uses (bytes after it, such as
    the padding some serializers leave, are ignored); ``slots`` the numeric fields by dotted
    path (``header.stamp.sec``, ``position``); ``strings`` the string fields by path, the
    same in every message of the layout; ``fixed`` the byte offsets every message of the
    layout repeats and ``template`` their values.
    """

    msgtype: str
    size: int
    slots: dict[str, Slot]
    strings: dict[str, str | tuple[str, ...]]
    fixed: NDArray[np.intp]
    template: U8

    def matches(self, rows: U8) -> NDArray[np.bool_]:
        """Which rows of a (messages, bytes) matrix share this layout (same length assumed
        at least ``size``)."""
        if rows.shape[1] < self.size:
            return np.zeros(rows.shape[0], dtype=bool)
        if self.fixed.size == 0:
            return np.ones(rows.shape[0], dtype=bool)
        ok: NDArray[np.bool_] = np.all(rows[:, self.fixed] == self.template, axis=1)
        return ok

    def column(self, rows: U8, path: str) -> NDArray[Any]:
        """Field ``path`` of every row: shape (rows,) for a scalar, (rows, count) for an
        array or sequence. Booleans come as ``bool``, numbers in their own dtype."""
        slot = self.slots[path]
        size, dtype = PRIMITIVES[slot.base]
        count = 1 if slot.count < 0 else slot.count
        if count == 0:
            out = np.zeros((rows.shape[0], 0), dtype=np.dtype(dtype).newbyteorder('='))
            return out.astype(bool) if slot.base == 'bool' else out
        raw = np.ascontiguousarray(rows[:, slot.offset:slot.offset + size * count])
        vals = raw.view(dtype).astype(np.dtype(dtype).newbyteorder('='))
        if slot.base == 'bool':
            vals = vals != 0
        return vals[:, 0] if slot.count < 0 else vals

    def has(self, path: str) -> bool:
        return path in self.slots or path in self.strings


def rows_of(buffer: bytes, offsets: NDArray[np.int64], length: int) -> U8:
    """The (messages, ``length``) byte matrix of the messages starting at ``offsets``."""
    view = memoryview(buffer)
    joined = b''.join([view[o:o + length] for o in offsets.tolist()])
    out: U8 = np.frombuffer(joined, dtype=np.uint8).reshape(-1, length)
    return out


class _Walker:
    def __init__(self, fields: FieldDefs, data: bytes) -> None:
        self.fields = fields
        self.data = data
        self.end = len(data)
        self.pos = HEADER
        self.slots: dict[str, Slot] = {}
        self.strings: dict[str, str | tuple[str, ...]] = {}
        self.fixed: list[int] = list(range(HEADER))

    def align(self, n: int) -> None:
        rel = self.pos - HEADER
        self.pos = HEADER + ((rel + n - 1) & -n)

    def need(self, n: int) -> None:
        if n < 0 or self.pos + n > self.end:
            raise CdrLayoutError(f'message ends at byte {self.end}, needs {self.pos + n}')

    def word(self) -> int:
        """A uint32 length or count word: part of the layout."""
        self.align(4)
        self.need(4)
        (value,) = struct.unpack_from('<I', self.data, self.pos)
        self.fixed.extend(range(self.pos, self.pos + 4))
        self.pos += 4
        return int(value)

    def string(self) -> str:
        length = self.word()
        if length < 1:
            raise CdrLayoutError(f'string length {length} at byte {self.pos - 4}')
        self.need(length)
        raw = self.data[self.pos:self.pos + length]
        if raw[-1] != 0:
            raise CdrLayoutError(f'string without terminator at byte {self.pos}')
        try:
            text = raw[:-1].decode('utf-8')
        except UnicodeDecodeError as exc:
            raise CdrLayoutError(f'string at byte {self.pos} is not UTF-8: {exc}') from None
        self.fixed.extend(range(self.pos, self.pos + length))
        self.pos += length
        return text

    def primitive(self, base: str, count: int) -> Slot:
        if base not in PRIMITIVES:
            raise CdrLayoutError(f'type {base!r} is not handled in bulk')
        size = PRIMITIVES[base][0]
        n = 1 if count < 0 else count
        if n:
            self.align(size)
        self.need(size * n)
        slot = Slot(self.pos, base, count)
        self.pos += size * n
        return slot

    def element(self, path: str, desc: Any, count: int) -> None:
        """``count`` elements of ``desc`` (-1: one scalar) stored at ``path``."""
        node = desc[0]
        if node == BASE:
            base = desc[1][0]
            if base == 'string':
                if count < 0:
                    self.strings[path] = self.string()
                else:
                    self.strings[path] = tuple(self.string() for _ in range(count))
            else:
                self.slots[path] = self.primitive(base, count)
        elif node == NAME:
            if count < 0:
                self.message(desc[1], path + '.')
            else:
                for i in range(count):
                    self.message(desc[1], f'{path}[{i}].')
        else:
            raise CdrLayoutError(f'nested arrays at {path!r} are not handled in bulk')

    def message(self, msgtype: str, prefix: str) -> None:
        for name, desc in self.fields(msgtype):
            path = prefix + name
            node = desc[0]
            if node in (BASE, NAME):
                self.element(path, desc, -1)
            elif node == ARRAY:
                self.element(path, desc[1][0], int(desc[1][1]))
            elif node == SEQUENCE:
                count = self.word()
                bound = int(desc[1][1])
                if bound and count > bound:
                    raise CdrLayoutError(f'{path}: {count} elements beyond the bound {bound}')
                self.element(path, desc[1][0], count)
            else:
                raise CdrLayoutError(f'{path}: unknown field kind {node!r}')


def plan_layout(fields: FieldDefs, msgtype: str, data: bytes) -> Layout:
    """The layout of ``data``, one CDR message of ``msgtype`` (with its 4-byte header).

    Raises CdrLayoutError when the message is not little-endian CDR, uses a type the planner
    does not handle (wstring, float128) or does not decode.
    """
    if len(data) < HEADER or data[:2] != b'\x00\x01':
        raise CdrLayoutError('not little-endian CDR (encapsulation header)')
    walker = _Walker(fields, data)
    try:
        walker.message(msgtype, '')
    except (KeyError, IndexError, TypeError, struct.error) as exc:
        raise CdrLayoutError(f'{msgtype}: {exc!r}') from None
    fixed = np.asarray(walker.fixed, dtype=np.intp)
    template = np.frombuffer(data, dtype=np.uint8)[fixed].copy()
    return Layout(msgtype, walker.pos, walker.slots, walker.strings, fixed, template)
