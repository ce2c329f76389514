"""Publishing fixed-layout messages as pre-serialized CDR bytes (the hot path of a station).

A station publishes ``robot_state``, ``target`` and ``effort_command`` every tick, and each
message of a topic has the same shape: the same joint names, the same array lengths, the
same strings; only the numbers change. rclpy converts a Python message to C and serializes
it on every publish (about 30 us for a RobotState on this machine kind); publishing bytes
costs a small fraction of that. :class:`FixedMessage` serializes one prototype with rclpy
itself, plans its byte layout with :func:`rehab_sim.core.cdr.plan_layout` (the planner the
offline bulk decoder uses), and then writes each tick's numbers into that buffer through
numpy views. Subscribers receive ordinary messages: the bytes are what rclpy would have
written for the same values (tested field by field against ``serialize_message``).

A field whose length would change (a sequence of another size, another string) cannot be
written into the layout: :meth:`FixedMessage.set` refuses it, and the caller publishes a
message object instead.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Sequence
from functools import cache
from typing import Any

import numpy as np
from rclpy.serialization import serialize_message

from rehab_sim.core.cdr import BASE, NAME, PRIMITIVES, SEQUENCE, Layout, plan_layout

__all__ = ['FixedMessage', 'field_defs']

ARRAY = 3
#: rosidl type names -> the planner's primitive names.
_ROSIDL = {'boolean': 'bool', 'octet': 'byte', 'char': 'char', 'float': 'float32',
           'double': 'float64', 'int8': 'int8', 'uint8': 'uint8', 'int16': 'int16',
           'uint16': 'uint16', 'int32': 'int32', 'uint32': 'uint32', 'int64': 'int64',
           'uint64': 'uint64', 'string': 'string'}
_SEQ = re.compile(r'^sequence<(.+?)(?:, *(\d+))?>$')
_ARR = re.compile(r'^(.+)\[(\d+)\]$')


def _message_class(msgtype: str) -> Any:
    """``pkg/msg/Type`` (or ``pkg/Type``) -> the rclpy message class."""
    parts = msgtype.split('/')
    pkg, name = parts[0], parts[-1]
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def _desc(rosidl: str) -> tuple[int, Any]:
    seq = _SEQ.match(rosidl)
    if seq:
        return (SEQUENCE, (_desc(seq.group(1)), int(seq.group(2) or 0)))
    arr = _ARR.match(rosidl)
    if arr:
        return (ARRAY, (_desc(arr.group(1)), int(arr.group(2))))
    base = rosidl.split('<')[0]   # bounded strings: string<N>
    if base in _ROSIDL:
        return (BASE, (_ROSIDL[base], 0))
    pkg, _, name = rosidl.partition('/')
    return (NAME, f'{pkg}/msg/{name}')


@cache
def field_defs(msgtype: str) -> tuple[tuple[str, Any], ...]:
    """The fields of ``msgtype`` in the planner's form, from the rclpy message class."""
    cls = _message_class(msgtype)
    return tuple((name, _desc(kind)) for name, kind in cls.get_fields_and_field_types().items())


class FixedMessage:
    """One message type of a fixed layout, written in place and published as bytes.

    ``prototype`` fixes the layout (strings and lengths); :meth:`set` writes a numeric field
    (dotted path, e.g. ``header.stamp.sec``, ``position``) and :meth:`data` is the message.
    """

    def __init__(self, prototype: Any) -> None:
        cls = type(prototype)
        module = cls.__module__.split('.')[0]
        self.msgtype = f'{module}/msg/{cls.__name__}'
        raw = serialize_message(prototype)
        self.layout: Layout = plan_layout(field_defs, self.msgtype, raw)
        self._buf = bytearray(raw)
        # Alignment padding: rclpy leaves whatever was in memory there; zeros make the same
        # values give the same bytes (bags of the same run compare equal).
        used = np.zeros(len(raw), dtype=bool)
        used[self.layout.fixed] = True
        self._views: dict[str, np.ndarray] = {}
        for path, slot in self.layout.slots.items():
            size, dtype = PRIMITIVES[slot.base]
            count = 1 if slot.count < 0 else slot.count
            used[slot.offset:slot.offset + size * count] = True
            self._views[path] = np.frombuffer(self._buf, dtype=np.dtype(dtype), count=count,
                                              offset=slot.offset)
        for i in np.flatnonzero(~used).tolist():
            self._buf[i] = 0
        #: Byte positions that carry content (not padding).
        self.used = used
        self._u8 = np.frombuffer(self._buf, dtype=np.uint8)

    def float_positions(self, paths: Sequence[str]) -> np.ndarray:
        """The byte positions of the float64 fields ``paths`` (scalars or sequences), in
        order: :meth:`set_floats` writes them all from one concatenated array."""
        parts = []
        for path in paths:
            slot = self.layout.slots[path]
            if slot.base != 'float64':
                raise ValueError(f'{self.msgtype}.{path} is {slot.base}, not float64')
            n = 1 if slot.count < 0 else slot.count
            parts.append(np.arange(slot.offset, slot.offset + 8 * n))
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.intp)

    def set_floats(self, positions: np.ndarray, values: np.ndarray) -> None:
        """Write the concatenated float64 ``values`` of the fields of ``positions`` (one
        numpy assignment instead of one per field). Raises ValueError on a length the
        layout does not have."""
        raw = np.ascontiguousarray(values, dtype=np.float64).view(np.uint8)
        if raw.size != positions.size:
            raise ValueError(f'{self.msgtype}: {raw.size // 8} float64 values for '
                             f'{positions.size // 8} in the layout')
        self._u8[positions] = raw

    def has(self, path: str) -> bool:
        return path in self._views

    def set(self, path: str, value: float | int | bool | Sequence[float] | np.ndarray) -> None:
        """Write ``value`` into field ``path``; a sequence must keep its length.

        Raises ValueError for a length the layout does not have."""
        view = self._views[path]
        arr = np.asarray(value)
        if arr.ndim == 0:
            view[0] = arr
        elif arr.shape == view.shape:
            view[:] = arr
        else:
            raise ValueError(f'{self.msgtype}.{path}: {arr.size} values, the layout has '
                             f'{view.size}')

    def data(self) -> bytes:
        """The serialized message as it is now."""
        return bytes(self._buf)
