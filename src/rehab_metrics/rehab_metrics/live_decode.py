"""Live messages decoded in batches by the bulk decoder of bags (rehab_metrics.core.offline).

The metrics node takes its topics raw (CDR bytes, no Python message object per message) and
collects them in arrival order; :class:`LiveBatch` turns a batch into a ``RawBlock`` and
decodes it with :class:`rehab_metrics.core.offline` 's decoder: every message of a fixed
layout (the 1 kHz ``robot_state``, ``target``, ``effort_command``) becomes events through a
few numpy calls, any other message is deserialized one by one. The analyzer then gets the
events in arrival order (``SessionAnalyzer.feed_parsed``), exactly what
``SessionAnalyzer.feed`` of each message would give (tests/metrics/test_offline_bulk.py).

ROS glue (rclpy's deserializer and message classes), hence outside ``core``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
from rclpy.serialization import deserialize_message

from rehab_metrics.core.bag import RawBlock
from rehab_metrics.core.offline import BulkStats, _Decoder
from rehab_metrics.core.session import Kind, classify_topic
from rehab_sim.fixed_cdr import field_defs

__all__ = ['LiveBatch']


class _FieldDefs:
    """``store.fielddefs[msgtype] -> (constants, fields)`` from the rclpy message classes."""

    def __getitem__(self, msgtype: str) -> tuple[tuple[()], tuple[tuple[str, Any], ...]]:
        return (), field_defs(msgtype)


class _LiveTypes:
    """What the bulk decoder asks of a bag reader, answered for live messages."""

    def __init__(self) -> None:
        self.path = 'live'
        self.report = SimpleNamespace(errors=[])
        self._store = (SimpleNamespace(fielddefs=_FieldDefs()), set())
        self._classes: dict[str, Any] = {}

    def _typestore(self) -> tuple[Any, set[str]]:
        return self._store

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        cls = self._classes.get(msgtype)
        if cls is None:
            pkg, _, name = msgtype.split('/')
            cls = self._classes[msgtype] = getattr(importlib.import_module(f'{pkg}.msg'),
                                                   name)
        return deserialize_message(data, cls)


class LiveBatch:
    """Raw messages of ``topics`` (types ``msgtypes``) collected and decoded in batches."""

    def __init__(self, topics: Sequence[str], msgtypes: Sequence[str]) -> None:
        self.topics = tuple(topics)
        self.msgtypes = tuple(msgtypes)
        self.stats = BulkStats()
        self._types = _LiveTypes()
        self._decoder = _Decoder(self._types, self.stats)   # type: ignore[arg-type]
        self.wanted: dict[int, Kind] = {}
        for i, topic in enumerate(self.topics):
            kind = classify_topic(topic)
            if kind is not None:
                self.wanted[i] = kind
        self._ids: list[int] = []
        self._data: list[bytes] = []

    def __len__(self) -> int:
        return len(self._data)

    def add(self, topic_id: int, data: bytes) -> None:
        self._ids.append(topic_id)
        self._data.append(data)

    def take(self) -> list[Any]:
        """The ``(topic, kind, event | reason)`` items of the messages collected so far, in
        arrival order (undecodable messages are left out and counted in ``stats``)."""
        if not self._data:
            return []
        lengths = np.fromiter((len(d) for d in self._data), dtype=np.int64,
                              count=len(self._data))
        offsets = np.zeros(lengths.size, dtype=np.int64)
        np.cumsum(lengths[:-1], out=offsets[1:])
        block = RawBlock(self.topics, self.msgtypes, np.asarray(self._ids, dtype=np.int32),
                         np.zeros(lengths.size, dtype=np.int64), offsets, lengths,
                         b''.join(self._data))
        self._ids, self._data = [], []
        return self._decoder.block_items(block, self.wanted)

    def errors(self) -> list[str]:
        """Messages that could not be deserialized (the first of each topic), then cleared."""
        out = list(self._types.report.errors)
        self._types.report.errors.clear()
        return out
