"""Offline analysis in bulk: a bag's messages decoded many at a time into analyzer events.

:func:`feed_bag` is what ``rehab-analyze`` runs. It reads the bag in blocks of raw messages
(:meth:`BagReader.raw_blocks`), groups each topic's messages by byte length and layout
(:mod:`rehab_sim.core.cdr`: one layout per shape of message, e.g. the robot's joint
names and array lengths), reads every field of a layout's messages as one numpy array,
validates them with the analyzer's own row rules (:func:`state_events` and its siblings,
the rules :meth:`SessionAnalyzer.feed` applies to one message) and feeds the events, in the
bag's order, through :meth:`SessionAnalyzer.feed_parsed`. A message that fits no layout
(another shape, a note chart, big-endian CDR, damage) is deserialized on its own and goes
the per-message way. The result is the analysis of :meth:`SessionAnalyzer.feed` over every
message, without a Python message object per message.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rehab_metrics.core.bag import BagReader, RawBlock
from rehab_metrics.core.session import (
    Kind,
    SessionAnalyzer,
    classify_topic,
    effort_events,
    parse_message,
    stamps,
    state_events,
    status_events,
    supervisor_events,
    target_events,
)
from rehab_metrics.errors import MalformedMessageError, MetricInputError
from rehab_sim.core.cdr import CdrLayoutError, Layout, plan_layout, rows_of

__all__ = ['BlockDecoder', 'BulkStats', 'feed_bag']

#: Layouts tried per topic and message length before the rest goes message by message.
MAX_LAYOUTS = 16

_STAMP = ('header.stamp.sec', 'header.stamp.nanosec')
_NEEDS: dict[Kind, tuple[str, ...]] = {
    Kind.ROBOT_STATE: (*_STAMP, 'tick', 'robot', 'name', 'position', 'velocity', 'effort',
                       'interaction', 'sensor_name', 'sensor_value', 'task_name',
                       'task_position'),
    Kind.TARGET: (*_STAMP, 'name', 'position', 'active', 'segment', 'trial', 'space', 'kind'),
    Kind.EFFORT_COMMAND: (*_STAMP, 'name', 'effort'),
    Kind.STATUS: (*_STAMP, 'name', 'assistance_effort'),
    Kind.SUPERVISOR: (*_STAMP, 'state', 'assistance_count', 'assistance_time', 'session_id',
                      'protocol', 'subject_id'),
}


@dataclass
class BulkStats:
    """How the messages of the analysed topics were decoded."""

    bulk: int = 0                  # decoded through a layout
    single: int = 0                # deserialized one by one
    undecodable: dict[str, int] = field(default_factory=dict)
    layouts: int = 0


def _f64(layout: Layout, rows: Any, path: str) -> Any:
    return layout.column(rows, path).astype(np.float64, copy=False)


def _events(kind: Kind, layout: Layout, rows: Any) -> list[Any]:
    """Events (or malformation reasons) of messages sharing one layout."""
    col = layout.column
    t = stamps(col(rows, _STAMP[0]), col(rows, _STAMP[1]))
    st = layout.strings
    if kind is Kind.ROBOT_STATE:
        return state_events(t, col(rows, 'tick').tolist(), str(st['robot']),
                            tuple(st['name']), _f64(layout, rows, 'position'),
                            _f64(layout, rows, 'velocity'), _f64(layout, rows, 'effort'),
                            _f64(layout, rows, 'interaction'), tuple(st['sensor_name']),
                            _f64(layout, rows, 'sensor_value'), tuple(st['task_name']),
                            _f64(layout, rows, 'task_position'))
    if kind is Kind.TARGET:
        return target_events(t, tuple(st['name']), _f64(layout, rows, 'position'),
                             col(rows, 'active').tolist(), col(rows, 'segment').tolist(),
                             col(rows, 'trial').tolist(), col(rows, 'space').tolist(),
                             kind=str(st['kind']))
    if kind is Kind.EFFORT_COMMAND:
        return effort_events(t, tuple(st['name']), _f64(layout, rows, 'effort'))
    if kind is Kind.STATUS:
        return status_events(t, tuple(st['name']), _f64(layout, rows, 'assistance_effort'))
    return supervisor_events(t, col(rows, 'state').tolist(),
                             col(rows, 'assistance_count').tolist(),
                             col(rows, 'assistance_time').tolist(), str(st['session_id']),
                             str(st['protocol']), str(st['subject_id']))


class _Decoder:
    def __init__(self, reader: BagReader, stats: BulkStats) -> None:
        self.reader = reader
        self.stats = stats
        self.layouts: dict[tuple[str, int], list[Layout]] = {}
        self.left: list[int] = []
        self._store: Any = None
        self.unknown: set[str] = set()

    def _types(self) -> None:
        # Built at the first analysed message, as the per-message path builds it at its
        # first deserialize (building it reports the bag's unusable schemas).
        if self._store is None:
            self._store, self.unknown = self.reader._typestore()

    def _fields(self, msgtype: str) -> Any:
        return self._store.fielddefs[msgtype][1]

    def _layouts_for(self, topic: str, msgtype: str, kind: Kind, length: int, rows: Any,
                     pending: Any) -> list[tuple[Layout, Any]]:
        """Split ``pending`` rows (indices into ``rows``) by layout; rows left over are
        returned under a None layout by the caller."""
        known = self.layouts.setdefault((topic, length), [])
        out: list[tuple[Layout, Any]] = []
        for layout in known:
            if not pending.size:
                break
            hit = layout.matches(rows[pending])
            if hit.any():
                out.append((layout, pending[hit]))
                pending = pending[~hit]
        tries = 0
        while pending.size and len(known) < MAX_LAYOUTS and tries < MAX_LAYOUTS:
            tries += 1
            first = int(pending[0])
            try:
                layout = plan_layout(self._fields, msgtype, rows[first].tobytes())
            except CdrLayoutError:
                self.left.append(first)
                pending = pending[1:]
                continue
            if not all(layout.has(p) for p in _NEEDS[kind]):
                self.left.extend(pending.tolist())
                return out
            known.append(layout)
            self.stats.layouts += 1
            hit = layout.matches(rows[pending])
            out.append((layout, pending[hit]))
            pending = pending[~hit]
        self.left.extend(pending.tolist())
        return out

    def block_items(self, block: RawBlock, wanted: dict[int, Kind]) -> list[Any]:
        """(topic, kind, event | reason) of the block's analysed messages, in bag order."""
        items: list[Any] = [None] * len(block)
        single: list[int] = []
        for tid, kind in wanted.items():
            sel = np.flatnonzero(block.topic == tid)
            if not sel.size:
                continue
            self._types()
            topic, msgtype = block.topics[tid], block.msgtypes[tid]
            if kind is Kind.NOTES or msgtype in self.unknown:
                single += sel.tolist()
                continue
            lengths = block.length[sel]
            for length in np.unique(lengths).tolist():
                idx = sel[lengths == length]
                rows = rows_of(block.buffer, block.offset[idx], int(length))
                self.left = []
                groups = self._layouts_for(topic, msgtype, kind, int(length), rows,
                                           np.arange(idx.size))
                for layout, which in groups:
                    evs = _events(kind, layout, rows[which])
                    for i, ev in zip(idx[which].tolist(), evs, strict=True):
                        items[i] = (topic, kind, ev)
                    self.stats.bulk += len(evs)
                single += idx[self.left].tolist() if self.left else []
        for i in sorted(single):
            items[i] = self._single(block, i, wanted[int(block.topic[i])])
        return [it for it in items if it is not None]

    def _single(self, block: RawBlock, i: int, kind: Kind) -> Any:
        """One message the per-message way (deserialize, then the analyzer's parse)."""
        topic, msgtype = block.topics[int(block.topic[i])], block.msgtypes[int(block.topic[i])]
        if msgtype in self.unknown:
            return None
        self.stats.single += 1
        try:
            msg = self.reader.deserialize(block.data(i), msgtype)
        except Exception as exc:  # noqa: BLE001 - one bad message must not stop a read
            n = self.stats.undecodable[topic] = self.stats.undecodable.get(topic, 0) + 1
            if n == 1:
                self.reader.report.errors.append(
                    f'{self.reader.path}: {topic} at {int(block.log_time[i])} ns: cannot '
                    f'deserialize: {exc}')
            return None
        try:
            return topic, kind, parse_message(kind, msg)
        except (MalformedMessageError, MetricInputError) as exc:
            return topic, kind, str(exc)


#: The decoder of raw blocks: ``BlockDecoder(reader, stats).block_items(block, wanted)`` ->
#: the ``(topic, kind, event | reason)`` items of a block in its order, for
#: :meth:`SessionAnalyzer.feed_parsed`. ``reader`` needs ``_typestore()``, ``deserialize``,
#: ``path`` and ``report.errors`` (a BagReader, or the live node's stand-in in
#: ``rehab_metrics.live_decode``).
BlockDecoder = _Decoder


def feed_bag(reader: BagReader, analyzer: SessionAnalyzer, topics: Iterable[str],
             progress: Callable[[int], None] | None = None,
             min_messages: int = 50_000) -> BulkStats:
    """Feed the messages of ``topics`` (analysed topics of the bag, see
    :func:`classify_topic`) to ``analyzer`` in bag order, decoded in bulk.

    ``progress(n)`` is called with the number of raw messages read after each block.
    Undecodable messages are counted in the returned stats and, the first of each topic,
    in ``reader.report.errors``, as the per-message path does.
    """
    stats = BulkStats()
    decoder = _Decoder(reader, stats)
    names = tuple(sorted(reader.topics))
    wanted: dict[int, Kind] = {}
    for topic in topics:
        kind = classify_topic(topic)
        if kind is not None and topic in names:
            wanted[names.index(topic)] = kind
    for block in reader.raw_blocks(min_messages):
        if progress is not None:
            progress(len(block))
        analyzer.feed_parsed(decoder.block_items(block, wanted))
    return stats
