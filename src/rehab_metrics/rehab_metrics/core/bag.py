"""rosbag2 bags with MCAP storage: a crash-tolerant writer and a recovering reader (no rclpy).

Layout of a bag directory ``<dir>/``::

    metadata.yaml        rosbag2 metadata, version 9 (``ros2 bag info`` reads it)
    <dir>_0.mcap         MCAP, profile ros2, one channel per topic, CDR messages
    <dir>_1.mcap         after a split, and so on

Crash policy of :class:`BagWriter`: messages collect in the open chunk, which is closed,
compressed, written and fsync'ed before it would exceed ``chunk_size`` bytes or span
``chunk_max_duration_s`` of log time (checked on every write and on :meth:`BagWriter.tick`,
which a recorder calls from a timer). After a closed chunk ``metadata.yaml`` is rewritten
atomically with the counts on disk, at most every ``metadata_interval_s`` (and always at
split and close). A process killed at any moment therefore loses only the open chunk (at
most ``chunk_max_duration_s`` of data plus the timer period), and leaves a metadata.yaml that
is valid for everything it counts. A full disk (or any other write error)
stops writing; what was on disk before stays readable and :attr:`BagWriter.error` says why.

:class:`BagReader` reads complete files through their MCAP index and falls back to a linear
scan of the records for files without a valid footer (a crashed recorder), reading every
complete chunk up to the damage.

Session metadata (robot, protocol, mode, parameters, a pseudonymous subject id) is stored
twice: in metadata.yaml ``custom_data`` and as an MCAP metadata record named
``rehab_session`` at the start of every file, so a lone ``.mcap`` still carries it.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import struct
import zlib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from .msgdefs import MsgDefError, MsgDefLibrary, normalize_msgtype

MCAP_MAGIC = b'\x89MCAP0\r\n'
METADATA_FILE = 'metadata.yaml'
SESSION_RECORD = 'rehab_session'
ROSBAG2_RECORD = 'rosbag2'
ROSBAG2_VERSION = 9
LIBRARY = 'rehab_metrics.core.bag'

#: Session metadata keys that would hold a person's name: refused (pseudonymous ids only).
FORBIDDEN_METADATA_KEYS = frozenset({
    'name', 'patient', 'patient_name', 'subject_name', 'first_name', 'last_name',
    'full_name', 'surname'})
_SUBJECT_ID_RE = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$')

# Opcodes of the MCAP records read here (MCAP specification).
_OP_HEADER = 0x01
_OP_FOOTER = 0x02
_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07
_OP_METADATA = 0x0C
_OP_DATA_END = 0x0F
# Bytes a message record adds to its payload inside a chunk: opcode, length, channel id,
# sequence, log time, publish time.
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8


class BagError(ValueError):
    """A bag cannot be written or read; the text names the file and what is wrong."""


class Compression(str, Enum):
    """Chunk compression of the MCAP files."""

    NONE = 'none'
    LZ4 = 'lz4'
    ZSTD = 'zstd'


_MCAP_COMPRESSION = {
    Compression.NONE: CompressionType.NONE,
    Compression.LZ4: CompressionType.LZ4,
    Compression.ZSTD: CompressionType.ZSTD,
}


# --------------------------------------------------------------------------------------------
# QoS profiles as rosbag2 stores them (version 9: policy names as lower-case strings).

def format_qos_profiles(profiles: Iterable[Mapping[str, Any]]) -> str:
    """Serialize offered QoS profiles (rosbag2 v9 dicts) to the YAML text rosbag2 stores."""
    items = [dict(p) for p in profiles]
    if not items:
        return ''
    return str(yaml.safe_dump(items, default_flow_style=False, sort_keys=False)).strip()


def parse_qos_profiles(text: str, where: str = 'offered_qos_profiles') -> list[dict[str, Any]]:
    """Parse the YAML text of offered QoS profiles; '' is an empty list."""
    if not text.strip():
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f'{where}: offered_qos_profiles is not valid YAML: {exc}') from None
    if not isinstance(data, list) or not all(isinstance(p, dict) for p in data):
        raise BagError(f'{where}: offered_qos_profiles must be a YAML list of mappings')
    return data


# --------------------------------------------------------------------------------------------
# Session metadata


def session_metadata(metadata: Mapping[str, Any] | None) -> dict[str, str]:
    """Check and stringify session metadata: values JSON-encoded unless already strings.

    Refuses keys that would hold a person's name and a ``subject_id`` that is not a short
    pseudonymous code (letters, digits, ``_ . -``; no spaces).
    """
    out: dict[str, str] = {}
    for key, value in (metadata or {}).items():
        if not isinstance(key, str) or not key:
            raise BagError(f'session metadata key {key!r} must be a non-empty string')
        if key.lower() in FORBIDDEN_METADATA_KEYS:
            raise BagError(f'session metadata key {key!r} would hold a name; '
                           'store a pseudonymous subject_id instead')
        out[key] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    subject = out.get('subject_id', '')
    if subject and not _SUBJECT_ID_RE.match(subject):
        raise BagError(f'subject_id {subject!r} is not a pseudonymous code '
                       '(1-64 letters, digits, _ . -; no spaces)')
    return out


# --------------------------------------------------------------------------------------------
# Writer


@dataclass
class TopicCounts:
    """Messages of one topic: handed to :meth:`BagWriter.write`, on disk, and dropped."""

    received: int = 0
    written: int = 0
    dropped: int = 0

    @property
    def pending(self) -> int:
        """In the open chunk, not yet on disk."""
        return self.received - self.written - self.dropped


@dataclass
class _Topic:
    name: str
    msgtype: str
    qos_yaml: str
    definition: str
    type_hash: str
    counts: TopicCounts = field(default_factory=TopicCounts)
    channel_id: int = 0
    sequence: int = 0
    pending: int = 0


@dataclass
class _FileStats:
    path: Path
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None


class _DurableFile:
    """Unbuffered append-only file for the MCAP writer: every write goes to the OS at once
    (so a failed write never leaves bytes in a Python buffer), and :meth:`sync` fsyncs.

    ``completed`` lists the first byte (the MCAP opcode) of every write call that reached
    the file whole since :meth:`mark`, so that after a failed flush the writer knows whether
    the chunk record itself made it to disk (only its message index failed).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self.completed: list[int] = []

    def _os_write(self, view: memoryview) -> int:
        return os.write(self._fd, view)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        size = len(view)
        while view:
            n = self._os_write(view)
            self._pos += n
            view = view[n:]
        if size:
            self.completed.append(int(memoryview(data)[0]))
        return size

    def mark(self) -> None:
        self.completed = []

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here; see :meth:`sync`."""

    def sync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            os.close(fd)


def _dump_yaml(data: Any) -> str:
    dumper = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)  # libyaml: ~20x faster
    return str(yaml.dump(data, Dumper=dumper, default_flow_style=False, sort_keys=False))


def _open_storage(path: Path) -> _DurableFile:
    """Open one new MCAP file (a seam for tests that simulate a full disk)."""
    return _DurableFile(path)


class BagWriter:
    """Write a rosbag2 directory with MCAP storage, closing chunks on size or age.

    ``chunk_size`` is in bytes of uncompressed chunk data, ``chunk_max_duration_s`` in
    seconds of log time between the first message of a chunk and its closing. Log times are
    nanoseconds on the recorder's clock (rosbag2: receive time). ``metadata`` is the session
    metadata (see :func:`session_metadata`).
    """

    def __init__(self, path: str | os.PathLike[str], *,
                 compression: str | Compression = Compression.ZSTD,
                 chunk_size: int = 1 << 20, chunk_max_duration_s: float = 0.2,
                 metadata: Mapping[str, Any] | None = None,
                 msgdefs: MsgDefLibrary | None = None, fsync: bool = True,
                 metadata_interval_s: float = 1.0, ros_distro: str = 'jazzy') -> None:
        self.path = Path(path)
        try:
            self.compression = Compression(compression)
        except ValueError:
            raise BagError(f'{self.path}: unknown compression {compression!r}; use '
                           + ', '.join(c.value for c in Compression)) from None
        if chunk_size < 1024:
            raise BagError(f'{self.path}: chunk_size {chunk_size} B is below 1024 B')
        if not chunk_max_duration_s > 0.0:
            raise BagError(f'{self.path}: chunk_max_duration_s must be > 0 s')
        self.chunk_size = int(chunk_size)
        self.chunk_max_duration_ns = int(chunk_max_duration_s * 1e9)
        self.metadata_interval_ns = int(metadata_interval_s * 1e9)
        self._metadata_written_ns: int | None = None
        self.metadata = session_metadata(metadata)
        self._msgdefs = msgdefs or MsgDefLibrary()
        self._fsync = fsync
        self.ros_distro = ros_distro
        if self.path.exists():
            raise BagError(f'{self.path} exists already, not overwriting.')
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create the bag directory: {exc}') from None
        self._topics: dict[str, _Topic] = {}
        self._files: list[_FileStats] = []
        self._stream: _DurableFile | None = None
        self._writer: McapWriter | None = None
        self._schema_ids: dict[str, int] = {}
        self._chunk_bytes = 0
        self._chunk_start_ns: int | None = None
        self._chunk_end_ns = 0
        self.chunks_written = 0
        self.error: str | None = None
        self.closed = False
        self._open_file()
        self._write_metadata_yaml()

    # -- files -----------------------------------------------------------------------------

    @property
    def files(self) -> list[Path]:
        """The MCAP files of the bag so far."""
        return [f.path for f in self._files]

    @property
    def current_file(self) -> Path:
        return self._files[-1].path

    def _open_file(self) -> None:
        index = len(self._files)
        path = self.path / f'{self.path.name}_{index}.mcap'
        try:
            stream = _open_storage(path)
        except OSError as exc:
            raise BagError(f'{path}: cannot create: {exc}') from None
        self._files.append(_FileStats(path))
        self._stream = stream
        # The library's own size check is disabled (huge chunk_size): chunks close only here,
        # so that every closed chunk is known, fsync'ed and counted.
        writer = McapWriter(stream, chunk_size=1 << 62,  # type: ignore[arg-type]
                            compression=_MCAP_COMPRESSION[self.compression],
                            enable_crcs=True)
        self._writer = writer
        self._schema_ids = {}
        try:
            writer.start(profile='ros2', library=LIBRARY)
            writer.add_metadata(SESSION_RECORD, dict(self.metadata))
            for topic in self._topics.values():
                self._register(topic)
            self._sync()
        except OSError as exc:
            self._fail(exc)

    def _register(self, topic: _Topic) -> None:
        assert self._writer is not None
        schema_id = self._schema_ids.get(topic.msgtype)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                topic.msgtype, 'ros2msg', topic.definition.encode('utf-8'))
            self._schema_ids[topic.msgtype] = schema_id
        channel_meta = {'offered_qos_profiles': topic.qos_yaml}
        if topic.type_hash:
            channel_meta['topic_type_hash'] = topic.type_hash
        topic.channel_id = self._writer.register_channel(
            topic.name, 'cdr', schema_id, channel_meta)

    def _sync(self) -> None:
        assert self._stream is not None
        if self._fsync:
            self._stream.sync()

    def _fail(self, exc: OSError) -> None:
        """Stop writing after a write error; the data already on disk stays readable."""
        name = errno.errorcode.get(exc.errno or 0, 'error')
        reason = 'disk full' if exc.errno in (errno.ENOSPC, errno.EDQUOT) else name
        where = self._files[-1].path if self._files else self.path
        self.error = f'{where}: {reason} ({exc.strerror or exc}); recording stopped'
        for topic in self._topics.values():
            topic.counts.dropped += topic.pending
            topic.pending = 0
        self._chunk_bytes = 0
        self._chunk_start_ns = None
        self._chunk_end_ns = 0
        self._writer = None
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError:
                pass
            self._stream = None

    # -- topics and messages ---------------------------------------------------------------

    def add_topic(self, name: str, msgtype: str, qos_profiles_yaml: str = '') -> None:
        """Register a topic of ``msgtype`` (``pkg/msg/Type``) with the publishers' QoS YAML.

        The schema holds the full concatenated ``.msg`` definition. Raises BagError when the
        type's definition is not installed or the topic exists with another type.
        """
        try:
            full = normalize_msgtype(msgtype)
        except MsgDefError as exc:
            raise BagError(f'{self.path}: topic {name}: {exc}') from None
        known = self._topics.get(name)
        if known is not None:
            if known.msgtype != full:
                raise BagError(f'{self.path}: topic {name} is recorded as {known.msgtype}, '
                               f'cannot add it again as {full}')
            return
        parse_qos_profiles(qos_profiles_yaml, f'{self.path}: topic {name}')
        try:
            definition = self._msgdefs.definition(full)
        except (MsgDefError, OSError) as exc:
            raise BagError(f'{self.path}: topic {name}: {exc}') from None
        topic = _Topic(name, full, qos_profiles_yaml, definition.text, definition.type_hash)
        self._topics[name] = topic
        if self._writer is not None:
            try:
                self._register(topic)
            except OSError as exc:
                self._fail(exc)

    @property
    def topics(self) -> dict[str, str]:
        """topic -> msgtype of every registered topic."""
        return {t.name: t.msgtype for t in self._topics.values()}

    def counts(self) -> dict[str, TopicCounts]:
        """Per topic: received (handed to write), written (on disk), dropped."""
        return {name: TopicCounts(t.counts.received, t.counts.written, t.counts.dropped)
                for name, t in self._topics.items()}

    def write(self, topic: str, log_time_ns: int, cdr_bytes: bytes,
              publish_time_ns: int | None = None) -> bool:
        """Add one serialized message; False when it was dropped (bag closed or failed)."""
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f'{self.path}: topic {topic} was not added before writing')
        t.counts.received += 1
        writer = self._writer
        if writer is None or self.closed:
            t.counts.dropped += 1
            return False
        size = len(cdr_bytes) + _MESSAGE_OVERHEAD
        # Close the open chunk first if this message would make it too old or too big, so a
        # chunk never spans more than chunk_max_duration_s nor holds more than chunk_size.
        if self._chunk_start_ns is not None and (
                log_time_ns - self._chunk_start_ns >= self.chunk_max_duration_ns
                or self._chunk_bytes + size > self.chunk_size):
            self.flush()
            writer = self._writer
            if writer is None:
                t.counts.dropped += 1
                return False
        t.sequence += 1
        writer.add_message(t.channel_id, log_time_ns, cdr_bytes,
                           log_time_ns if publish_time_ns is None else publish_time_ns,
                           t.sequence & 0xFFFFFFFF)
        t.pending += 1
        if self._chunk_start_ns is None:
            self._chunk_start_ns = log_time_ns
        if log_time_ns > self._chunk_end_ns:
            self._chunk_end_ns = log_time_ns
        self._chunk_bytes += size
        return True

    def tick(self, now_ns: int) -> bool:
        """Close the open chunk if its first message is ``chunk_max_duration_s`` old at
        ``now_ns`` (same clock as the log times). Returns True when a chunk was closed."""
        if self._chunk_start_ns is not None and (
                now_ns - self._chunk_start_ns >= self.chunk_max_duration_ns):
            return self.flush()
        return False

    def flush(self) -> bool:
        """Close the open chunk now: compress, write, fsync, rewrite metadata.yaml."""
        writer = self._writer
        if writer is None or self._chunk_start_ns is None:
            return False
        assert self._stream is not None
        self._stream.mark()
        try:
            writer.flush()  # type: ignore[no-untyped-call]
            self._sync()
        except OSError as exc:
            if self._stream is not None and _OP_CHUNK in self._stream.completed:
                self._commit_pending()       # the chunk is in the file; its index is not
            self._fail(exc)
            self._write_metadata_yaml()
            return False
        chunk_end = self._chunk_end_ns
        self._commit_pending()
        self.chunks_written += 1
        if (self._metadata_written_ns is None
                or chunk_end - self._metadata_written_ns >= self.metadata_interval_ns):
            self._write_metadata_yaml()
            self._metadata_written_ns = chunk_end
        return True

    def _commit_pending(self) -> None:
        stats = self._files[-1]
        for t in self._topics.values():
            t.counts.written += t.pending
            stats.message_count += t.pending
            t.pending = 0
        # The chunk's time range: from its first message to the last one written.
        if self._chunk_start_ns is not None:
            start = self._chunk_start_ns
            stats.start_ns = start if stats.start_ns is None else min(stats.start_ns, start)
        stats.end_ns = max(stats.end_ns or 0, self._chunk_end_ns)
        self._chunk_bytes = 0
        self._chunk_start_ns = None
        self._chunk_end_ns = 0

    def split(self) -> Path:
        """Finish the current MCAP file and continue in the next one; returns its path."""
        if self.closed:
            raise BagError(f'{self.path}: cannot split a closed bag')
        if self._writer is None:
            raise BagError(self.error or f'{self.path}: bag is not writable')
        self.flush()
        self._finish_file()
        if self.error is None:
            self._open_file()
        self._write_metadata_yaml()
        return self.current_file

    def _finish_file(self) -> None:
        writer, stream = self._writer, self._stream
        if writer is None or stream is None:
            return
        try:
            writer.add_metadata(ROSBAG2_RECORD, {
                'serialized_metadata': _dump_yaml(self._bag_info())})
            writer.finish()  # type: ignore[no-untyped-call]
            self._sync()
            stream.close()
        except OSError as exc:
            self._fail(exc)
            return
        self._writer = None
        self._stream = None

    def close(self) -> None:
        """Write the open chunk, the index and summary, and the final metadata.yaml."""
        if self.closed:
            return
        self.flush()
        self._finish_file()
        self.closed = True
        self._write_metadata_yaml()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- metadata.yaml ---------------------------------------------------------------------

    def _bag_info(self) -> dict[str, Any]:
        starts = [f.start_ns for f in self._files if f.start_ns is not None]
        ends = [f.end_ns for f in self._files if f.end_ns is not None]
        start = min(starts) if starts else 0
        duration = max(ends) - start if ends else 0
        total = sum(f.message_count for f in self._files)
        return {
            'version': ROSBAG2_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': total,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.name,
                        'type': t.msgtype,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': parse_qos_profiles(t.qos_yaml),
                        'type_description_hash': t.type_hash,
                    },
                    'message_count': t.counts.written,
                }
                for t in self._topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [f.path.name for f in self._files],
            'files': [
                {
                    'path': f.path.name,
                    'starting_time': {'nanoseconds_since_epoch': f.start_ns or 0},
                    'duration': {'nanoseconds': (f.end_ns or 0) - (f.start_ns or 0)},
                    'message_count': f.message_count,
                }
                for f in self._files
            ],
            'custom_data': dict(self.metadata),
            'ros_distro': self.ros_distro,
        }

    def _write_metadata_yaml(self) -> None:
        text = _dump_yaml({'rosbag2_bagfile_information': self._bag_info()})
        target = self.path / METADATA_FILE
        tmp = self.path / (METADATA_FILE + '.tmp')
        try:
            with open(tmp, 'w', encoding='utf-8') as fh:
                fh.write(text)
                fh.flush()
                if self._fsync:
                    os.fsync(fh.fileno())
            os.replace(tmp, target)
        except OSError as exc:
            # The previous metadata.yaml stays in place and valid for what it counts.
            if self.error is None:
                self.error = f'{target}: cannot rewrite: {exc.strerror or exc}'
            try:
                tmp.unlink()
            except OSError:
                pass


# --------------------------------------------------------------------------------------------
# Reader


@dataclass
class ReadReport:
    """What reading a bag found: damage, how many messages were read, what was skipped."""

    truncated: bool = False
    messages_read: int = 0
    errors: list[str] = field(default_factory=list)
    lost_bytes: int = 0


class BagMessage(NamedTuple):
    """One deserialized message (``msg`` is a rosbags message dataclass)."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


class RawMessage(NamedTuple):
    """One message as recorded: CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


class RawBlock(NamedTuple):
    """Many recorded messages at once: their CDR bytes live in one buffer.

    Message ``i`` is ``buffer[offset[i]:offset[i] + length[i]]``, recorded on
    ``topics[topic[i]]`` (type ``msgtypes[topic[i]]``) at ``log_time[i]`` ns. Messages are
    in the order :meth:`BagReader.raw_messages` yields them.
    """

    topics: tuple[str, ...]
    msgtypes: tuple[str, ...]
    topic: npt.NDArray[np.int32]
    log_time: npt.NDArray[np.int64]
    offset: npt.NDArray[np.int64]
    length: npt.NDArray[np.int64]
    buffer: bytes

    def __len__(self) -> int:
        return int(self.topic.size)

    def data(self, i: int) -> bytes:
        o = int(self.offset[i])
        return self.buffer[o:o + int(self.length[i])]


class _BlockBuilder:
    """Collects decompressed chunks (or single messages) into :class:`RawBlock` s."""

    def __init__(self, topics: tuple[str, ...], msgtypes: tuple[str, ...]) -> None:
        self.topics, self.msgtypes = topics, msgtypes
        self._clear()

    def _clear(self) -> None:
        self.buffers: list[bytes] = []
        self.size = 0
        self.parts: list[tuple[npt.NDArray[np.int32], npt.NDArray[np.int64],
                               npt.NDArray[np.int64], npt.NDArray[np.int64]]] = []
        self.count = 0
        self.singles: list[tuple[int, int, bytes]] = []

    def add_chunk(self, buffer: bytes, topic: npt.NDArray[np.int32],
                  log_time: npt.NDArray[np.int64], offset: npt.NDArray[np.int64],
                  length: npt.NDArray[np.int64]) -> None:
        self._flush_singles()
        self.parts.append((topic, log_time, offset + self.size, length))
        self.buffers.append(buffer)
        self.size += len(buffer)
        self.count += int(topic.size)

    def add_message(self, topic: int, log_time: int, data: bytes) -> None:
        self.singles.append((topic, log_time, data))
        self.count += 1

    def _flush_singles(self) -> None:
        if not self.singles:
            return
        lengths = np.array([len(d) for _, _, d in self.singles], dtype=np.int64)
        starts = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
        self.parts.append((np.array([t for t, _, _ in self.singles], dtype=np.int32),
                           np.array([t for _, t, _ in self.singles], dtype=np.int64),
                           starts + self.size, lengths))
        buf = b''.join(d for _, _, d in self.singles)
        self.buffers.append(buf)
        self.size += len(buf)
        self.singles = []

    def take(self) -> RawBlock | None:
        self._flush_singles()
        if not self.parts:
            return None
        cols = [np.concatenate([p[k] for p in self.parts]) for k in range(4)]
        block = RawBlock(self.topics, self.msgtypes, cols[0].astype(np.int32),
                         cols[1].astype(np.int64), cols[2].astype(np.int64),
                         cols[3].astype(np.int64), b''.join(self.buffers))
        self._clear()
        return block


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == 'zstd':
        import zstandard
        out: bytes = zstandard.decompress(data, size)
        return out
    if compression == 'lz4':
        import lz4.frame
        out = lz4.frame.decompress(data)
        return out
    if compression == '':
        return data
    raise BagError(f'unknown chunk compression {compression!r}')


def _chunk_records(buffer: bytes, start: int = 0) -> Iterator[tuple[int, int, int]]:
    """(opcode, body offset, body length) of each record in a decompressed chunk."""
    pos, end = start, len(buffer)
    unpack = struct.Struct('<BQ').unpack_from
    while pos + 9 <= end:
        opcode, length = unpack(buffer, pos)
        if pos + 9 + length > end:
            raise BagError(f'chunk record at byte {pos} runs past the chunk end')
        yield opcode, pos + 9, length
        pos += 9 + length
    if pos != end:
        raise BagError(f'chunk ends inside a record header at byte {pos}')


def _message_index(data: bytes) -> dict[int, npt.NDArray[np.uint64]]:
    """Channel id -> (n, 2) array of (log time, record offset) from MessageIndex records."""
    out: dict[int, npt.NDArray[np.uint64]] = {}
    pos, end = 0, len(data)
    while pos + 9 <= end:
        opcode, length = struct.unpack_from('<BQ', data, pos)
        body = pos + 9
        if body + length > end:
            raise BagError('message index record runs past its region')
        if opcode == _OP_MESSAGE_INDEX:
            channel, size = struct.unpack_from('<HI', data, body)
            if size % 16 or body + 6 + size > body + length:
                raise BagError('malformed message index record')
            pairs = np.frombuffer(data, dtype='<u8', count=size // 8, offset=body + 6)
            out[int(channel)] = pairs.reshape(-1, 2)
        pos = body + length
    return out


@dataclass
class _SchemaInfo:
    name: str
    encoding: str
    data: bytes


@dataclass
class _ChannelInfo:
    topic: str
    schema_id: int
    encoding: str
    metadata: dict[str, str]


@dataclass
class _McapFile:
    path: Path
    size: int
    indexed: bool
    schemas: dict[int, _SchemaInfo] = field(default_factory=dict)
    channels: dict[int, _ChannelInfo] = field(default_factory=dict)
    records: dict[str, dict[str, str]] = field(default_factory=dict)
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None


class _Scan:
    """Linear scan of an MCAP file's records, stopping cleanly at the first damage.

    Yields Schema, Channel, Message and Metadata records (messages from inside chunks).
    After the scan: ``good_end`` is the offset after the last intact record, ``footer``
    whether the file ended properly, ``error`` what stopped it early.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.good_end = 0
        self.footer = False
        self.error: str | None = None
        self.skipped: list[str] = []

    def records(self) -> Iterator[Any]:
        with open(self.path, 'rb') as fh:
            size = os.fstat(fh.fileno()).st_size
            magic = fh.read(len(MCAP_MAGIC))
            if magic != MCAP_MAGIC:
                raise BagError(f'{self.path}: not an MCAP file (bad magic)')
            self.good_end = len(MCAP_MAGIC)
            first = True
            while True:
                head = fh.read(9)
                if not head:
                    self.error = 'file ends without footer'
                    return
                opcode = head[0] if head else 0
                length = int.from_bytes(head[1:], 'little') if len(head) == 9 else 0
                if first and (len(head) < 9 or length > size - self.good_end - 9):
                    raise BagError(f'{self.path}: truncated inside its MCAP header record; '
                                   'nothing to recover')
                if len(head) < 9:
                    self.error = f'truncated record header at byte {self.good_end}'
                    return
                if length > size - self.good_end - 9:
                    self.error = (f'record (opcode 0x{opcode:02x}) at byte {self.good_end} '
                                  f'runs past the end of the file')
                    return
                body = fh.read(length)
                if first and opcode != _OP_HEADER:
                    raise BagError(f'{self.path}: not an MCAP file (no header record)')
                first = False
                try:
                    parsed = list(self._parse(opcode, body))
                except BagError:
                    raise
                except Exception as exc:  # noqa: BLE001 - any decoding failure is damage
                    self.error = (f'damaged record (opcode 0x{opcode:02x}) at byte '
                                  f'{self.good_end}: {exc}')
                    return
                self.good_end += 9 + length
                yield from parsed
                if opcode == _OP_FOOTER:
                    self.footer = True
                    return

    def _parse(self, opcode: int, body: bytes) -> Iterator[Any]:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == _OP_HEADER:
            header = Header.read(stream)
            if header.profile not in ('ros2', ''):
                raise BagError(f'{self.path}: MCAP profile {header.profile!r} is not ros2')
        elif opcode == _OP_SCHEMA:
            yield Schema.read(stream)
        elif opcode == _OP_CHANNEL:
            yield Channel.read(stream)
        elif opcode == _OP_MESSAGE:
            yield Message.read(stream, len(body))
        elif opcode == _OP_METADATA:
            yield Metadata.read(stream)
        elif opcode == _OP_CHUNK:
            chunk = Chunk.read(stream)
            try:
                inner = breakup_chunk(chunk, validate_crc=True)
            except Exception as exc:  # noqa: BLE001 - an intact record with bad content
                self.skipped.append(f'chunk at byte {self.good_end} skipped: {exc}')
                return
            yield from inner
        elif opcode == _OP_FOOTER:
            Footer.read(stream)


def _chunks_in_time_order(summary: Any) -> bool:
    """True when the file's chunks, in file order, cover disjoint, ascending log-time
    ranges: then file order is log-time order (the recorder writes messages in receive
    order) and the reader can skip its log-time merge of every message, the largest single
    cost of reading a bag (about 20 % of rehab-analyze in a profile)."""
    if summary is None or not summary.chunk_indexes:
        return False
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    return all(b.message_start_time >= a.message_end_time for a, b in zip(chunks, chunks[1:],
                                                                   strict=False))


def _msgtype_of(schema: _SchemaInfo | None) -> str:
    if schema is None or not schema.name:
        return ''
    try:
        return normalize_msgtype(schema.name)
    except MsgDefError:
        return schema.name


class BagReader:
    """Read a rosbag2 directory (or one ``.mcap`` file) written by any rosbag2-MCAP writer.

    ``topics`` maps topic -> msgtype, ``metadata`` is the session metadata, ``report`` says
    what was damaged or skipped. Types are registered from the bag's own schemas, so no ROS
    install is needed to deserialize.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.report = ReadReport()
        self.bag_info: dict[str, Any] = {}
        self._files = [self._open_file(p) for p in self._file_paths()]
        self.topics: dict[str, str] = {}
        self.offered_qos: dict[str, str] = {}
        self.message_counts: dict[str, int] = {}
        for f in self._files:
            for ch in f.channels.values():
                msgtype = _msgtype_of(f.schemas.get(ch.schema_id))
                self.topics.setdefault(ch.topic, msgtype)
                self.offered_qos.setdefault(ch.topic, ch.metadata.get('offered_qos_profiles', ''))
        self.metadata = self._session_metadata()
        starts = [f.start_ns for f in self._files if f.start_ns is not None]
        ends = [f.end_ns for f in self._files if f.end_ns is not None]
        self.start_ns: int = min(starts) if starts else 0
        self.end_ns: int = max(ends) if ends else 0
        self.message_count = sum(f.message_count for f in self._files)
        # Built on first use: parsing the definitions costs ~0.1 s per type, and raw
        # readers (replay) never need it.
        self._types: tuple[Any, set[str]] | None = None

    # -- opening ---------------------------------------------------------------------------

    def _file_paths(self) -> list[Path]:
        path = self.path
        if not path.exists():
            raise BagError(f'{path}: no such bag directory or file')
        if path.is_file():
            return [path]
        meta_path = path / METADATA_FILE
        listed: list[Path] = []
        if meta_path.is_file():
            try:
                doc = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
            except (yaml.YAMLError, UnicodeDecodeError) as exc:
                raise BagError(f'{meta_path}: not valid YAML: {exc}') from None
            info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
            if not isinstance(info, dict):
                raise BagError(f'{meta_path}: no rosbag2_bagfile_information mapping')
            storage = info.get('storage_identifier')
            if storage != 'mcap':
                raise BagError(f'{meta_path}: storage {storage!r} is not mcap')
            self.bag_info = info
            for name in info.get('relative_file_paths') or []:
                candidate = path / str(name)
                if candidate.is_file():
                    listed.append(candidate)
                else:
                    self.report.errors.append(f'{candidate}: listed in metadata.yaml, missing')
        else:
            self.report.errors.append(f'{meta_path}: missing; reading the .mcap files found')
        extra = sorted((p for p in path.glob('*.mcap') if p not in listed),
                       key=lambda p: (len(p.name), p.name))
        if extra and meta_path.is_file():
            self.report.errors.append(
                f'{path}: files not listed in metadata.yaml (crashed after a split?): '
                + ', '.join(p.name for p in extra))
        files = listed + extra
        if not files:
            raise BagError(f'{path}: no .mcap file in the bag directory')
        return files

    def _open_file(self, path: Path) -> _McapFile:
        try:
            size = path.stat().st_size
        except OSError as exc:
            raise BagError(f'{path}: cannot read: {exc.strerror}') from None
        if size < len(MCAP_MAGIC):
            raise BagError(f'{path}: {size} bytes, too short to be an MCAP file')
        indexed = self._try_index(path, size)
        if indexed is not None:
            return indexed
        return self._recover(path, size)

    def _try_index(self, path: Path, size: int) -> _McapFile | None:
        try:
            with open(path, 'rb') as fh:
                reader = SeekingReader(fh, validate_crcs=True)
                header = reader.get_header()
                summary = reader.get_summary()
                if summary is None or not summary.chunk_indexes:
                    return None
                if header.profile not in ('ros2', ''):
                    raise BagError(f'{path}: MCAP profile {header.profile!r} is not ros2')
                f = _McapFile(path, size, indexed=True)
                for sid, s in summary.schemas.items():
                    f.schemas[sid] = _SchemaInfo(s.name, s.encoding, bytes(s.data))
                for cid, c in summary.channels.items():
                    f.channels[cid] = _ChannelInfo(c.topic, c.schema_id, c.message_encoding,
                                                   dict(c.metadata))
                for record in reader.iter_metadata():
                    f.records[record.name] = dict(record.metadata)
                stats = summary.statistics
                if stats is not None:
                    f.message_count = stats.message_count
                    if stats.message_count:
                        f.start_ns = stats.message_start_time
                        f.end_ns = stats.message_end_time
                return f
        except BagError:
            raise
        except Exception:  # noqa: BLE001 - any index failure means: scan the records instead
            return None

    def _recover(self, path: Path, size: int) -> _McapFile:
        f = _McapFile(path, size, indexed=False)
        scan = _Scan(path)
        for record in scan.records():
            if isinstance(record, Schema):
                f.schemas[record.id] = _SchemaInfo(record.name, record.encoding,
                                                   bytes(record.data))
            elif isinstance(record, Channel):
                f.channels[record.id] = _ChannelInfo(record.topic, record.schema_id,
                                                     record.message_encoding,
                                                     dict(record.metadata))
            elif isinstance(record, Metadata):
                f.records[record.name] = dict(record.metadata)
            elif isinstance(record, Message):
                f.message_count += 1
                t = record.log_time
                f.start_ns = t if f.start_ns is None else min(f.start_ns, t)
                f.end_ns = t if f.end_ns is None else max(f.end_ns, t)
        for text in scan.skipped:
            self.report.errors.append(f'{path}: {text}')
        if not scan.footer:
            self.report.truncated = True
            lost = size - scan.good_end
            self.report.lost_bytes += lost
            self.report.errors.append(
                f'{path}: {scan.error}; recovered {f.message_count} messages, '
                f'{lost} bytes after byte {scan.good_end} unreadable')
        f.size = scan.good_end
        return f

    def _session_metadata(self) -> dict[str, str]:
        for f in self._files:
            if SESSION_RECORD in f.records:
                return dict(f.records[SESSION_RECORD])
        custom = self.bag_info.get('custom_data')
        if isinstance(custom, dict):
            return {str(k): str(v) for k, v in custom.items()}
        return {}

    def _typestore(self) -> tuple[Any, set[str]]:
        if self._types is None:
            self._types = self._build_typestore()
        return self._types

    def _build_typestore(self) -> tuple[Any, set[str]]:
        from rosbags.typesys import Stores, get_typestore
        from rosbags.typesys.msg import get_types_from_msg

        store = get_typestore(Stores.EMPTY)
        unknown: set[str] = set()
        done: set[str] = set()
        for f in self._files:
            for schema in f.schemas.values():
                msgtype = _msgtype_of(schema)
                if msgtype in done or msgtype in unknown:
                    continue
                if schema.encoding != 'ros2msg':
                    unknown.add(msgtype)
                    continue
                try:
                    store.register(get_types_from_msg(schema.data.decode('utf-8'), msgtype))
                    done.add(msgtype)
                except Exception as exc:  # noqa: BLE001 - a bad schema skips its topics only
                    unknown.add(msgtype)
                    self.report.errors.append(f'{f.path}: schema {schema.name}: {exc}')
        for topic, msgtype in self.topics.items():
            if msgtype not in done:
                unknown.add(msgtype)
                self.report.errors.append(
                    f'{self.path}: topic {topic}: type {msgtype or "(no schema)"} has no '
                    'usable ros2msg definition; its messages are skipped')
        return store, unknown

    # -- reading ---------------------------------------------------------------------------

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def _iter_file(self, f: _McapFile, topics: set[str] | None,
                   start_ns: int | None) -> Iterator[RawMessage]:
        if f.indexed:
            try:
                with open(f.path, 'rb') as fh:
                    reader = SeekingReader(fh, validate_crcs=True)
                    in_order = _chunks_in_time_order(reader.get_summary())
                    types: dict[int, str] = {}
                    for schema, channel, message in reader.iter_messages(
                            topics=sorted(topics) if topics is not None else None,
                            starting_at=start_ns, log_time_order=not in_order):
                        msgtype = types.get(channel.id)
                        if msgtype is None:
                            msgtype = types[channel.id] = _msgtype_of(
                                _SchemaInfo(schema.name, schema.encoding, b'') if schema
                                else None)
                        yield RawMessage(channel.topic, msgtype, message.log_time,
                                         bytes(message.data))
            except Exception as exc:  # noqa: BLE001 - report damage, keep what was read
                self.report.errors.append(f'{f.path}: read failed: {exc}')
            return
        channels: dict[int, _ChannelInfo] = {}
        schemas: dict[int, _SchemaInfo] = {}
        scan = _Scan(f.path)
        for record in scan.records():
            if isinstance(record, Schema):
                schemas[record.id] = _SchemaInfo(record.name, record.encoding, b'')
            elif isinstance(record, Channel):
                channels[record.id] = _ChannelInfo(record.topic, record.schema_id,
                                                   record.message_encoding, {})
            elif isinstance(record, Message):
                ch = channels.get(record.channel_id)
                if ch is None or (topics is not None and ch.topic not in topics):
                    continue
                if start_ns is not None and record.log_time < start_ns:
                    continue
                # Recorded order: for a recorder that logs receive times this is log-time
                # order; no sort, so a damaged multi-GB file streams in constant memory.
                yield RawMessage(ch.topic, _msgtype_of(schemas.get(ch.schema_id)),
                                 record.log_time, bytes(record.data))

    def _raw(self, topics: Iterable[str] | str | None,
             start_ns: int | None) -> Iterator[RawMessage]:
        wanted = {topics} if isinstance(topics, str) else (
            set(topics) if topics is not None else None)
        for f in self._files:
            yield from self._iter_file(f, wanted, start_ns)

    def raw_messages(self, topics: Iterable[str] | str | None = None, *,
                     start_ns: int | None = None) -> Iterator[RawMessage]:
        """(topic, msgtype, log_time_ns, cdr bytes) in log-time order within each file,
        files in recorded order; ``start_ns`` skips messages logged before it."""
        for m in self._raw(topics, start_ns):
            self.report.messages_read += 1
            yield m

    def raw_blocks(self, min_messages: int = 50_000) -> Iterator[RawBlock]:
        """Every message of the bag, as :meth:`raw_messages` yields them, in blocks of at
        least ``min_messages`` (the last may be smaller).

        The fast path for offline analysis: an indexed file whose chunks are in log-time
        order is read chunk by chunk, each decompressed once (CRC checked) and its messages
        located through the chunk's message index (checked against the records), without a
        Python object per message. Other files (recovered, unordered chunks) go through the
        per-message reader. Damage is reported in :attr:`report` as :meth:`raw_messages`
        does; ``report.messages_read`` counts the messages of each yielded block.
        """
        names = tuple(sorted(self.topics))
        builder = _BlockBuilder(names, tuple(self.topics[n] for n in names))
        ids = {n: i for i, n in enumerate(names)}
        for f in self._files:
            for done in self._file_blocks(f, builder, ids):
                if done and builder.count >= min_messages:
                    block = builder.take()
                    if block is not None:
                        self.report.messages_read += len(block)
                        yield block
        block = builder.take()
        if block is not None:
            self.report.messages_read += len(block)
            yield block

    def _file_blocks(self, f: _McapFile, builder: _BlockBuilder,
                     ids: dict[str, int]) -> Iterator[bool]:
        """Adds the messages of one file to ``builder``; yields True whenever a block may be
        taken (after each chunk or message)."""
        if f.indexed:
            try:
                with open(f.path, 'rb') as fh:
                    reader = SeekingReader(fh, validate_crcs=True)
                    summary = reader.get_summary()
                    if _chunks_in_time_order(summary):
                        assert summary is not None
                        lut = np.full(1 << 16, -1, dtype=np.int32)
                        for cid, c in summary.channels.items():
                            if c.topic in ids:
                                lut[cid] = ids[c.topic]
                        for ci in sorted(summary.chunk_indexes,
                                         key=lambda c: c.chunk_start_offset):
                            self._read_chunk(fh, ci, lut, builder)
                            yield True
                        return
            except Exception as exc:  # noqa: BLE001 - report damage, keep what was read
                self.report.errors.append(f'{f.path}: read failed: {exc}')
                return
        for m in self._iter_file(f, None, None):
            tid = ids.get(m.topic)
            if tid is not None:
                builder.add_message(tid, m.log_time_ns, m.data)
                yield True

    @staticmethod
    def _read_chunk(fh: Any, ci: Any, lut: npt.NDArray[np.int32],
                    builder: _BlockBuilder) -> None:
        """One chunk's messages into ``builder``; ``lut`` maps channel id -> topic id (-1:
        not read)."""
        fh.seek(ci.chunk_start_offset + 1 + 8)
        chunk = Chunk.read(ReadDataStream(fh))
        data = _decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
        if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
            raise BagError(f'chunk at byte {ci.chunk_start_offset}: CRC mismatch')
        index: dict[int, npt.NDArray[np.uint64]] = {}
        if ci.message_index_length:
            fh.seek(ci.chunk_start_offset + ci.chunk_length)
            index = _message_index(fh.read(ci.message_index_length))
        if index:
            chans = [np.full(len(v), cid, dtype=np.int64) for cid, v in index.items()]
            pairs = np.concatenate(list(index.values())).astype(np.int64)
            chan = np.concatenate(chans)
            order = np.argsort(pairs[:, 1], kind='stable')
            pairs, chan = pairs[order], chan[order]
            offs = pairs[:, 1]
            flat = np.frombuffer(data, dtype=np.uint8)
            if offs.size and (offs.min() < 0 or offs.max() + 9 + 22 > len(data)):
                raise BagError(f'chunk at byte {ci.chunk_start_offset}: message index '
                               'points outside the chunk')
            head = flat[offs[:, None] + np.arange(9 + 2 + 4 + 8, dtype=np.int64)]
            rec_len = head[:, 1:9].copy().view('<u8')[:, 0].astype(np.int64)
            rec_chan = head[:, 9:11].copy().view('<u2')[:, 0].astype(np.int64)
            rec_time = head[:, 15:23].copy().view('<u8')[:, 0].astype(np.int64)
            if not (np.all(head[:, 0] == _OP_MESSAGE) and np.all(rec_chan == chan)
                    and np.all(rec_time == pairs[:, 0]) and np.all(rec_len >= 22)
                    and np.all(offs + 9 + rec_len <= len(data))):
                raise BagError(f'chunk at byte {ci.chunk_start_offset}: message index does '
                               'not match the records')
            offset, length, times = offs + 9 + 22, rec_len - 22, rec_time
        else:
            rows = []
            for opcode, body, length_ in _chunk_records(data):
                if opcode == _OP_MESSAGE:
                    cid, _seq, log_time = struct.unpack_from('<HIQ', data, body)
                    rows.append((cid, log_time, body + 22, length_ - 22))
            arr = np.array(rows, dtype=np.int64).reshape(-1, 4)
            chan, times, offset, length = arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3]
        topic = lut[chan]
        keep = topic >= 0
        builder.add_chunk(data, topic[keep], times[keep], offset[keep], length[keep])

    def messages(self, topics: Iterable[str] | str | None = None, *,
                 start_ns: int | None = None) -> Iterator[BagMessage]:
        """Deserialized messages (rosbags dataclasses); unknown types are skipped (see
        ``report.errors``)."""
        _, unknown = self._typestore()
        for m in self._raw(topics, start_ns):
            if m.msgtype in unknown:
                continue
            try:
                msg = self._decode(m.data, m.msgtype)
            except Exception as exc:  # noqa: BLE001 - one bad message must not stop a read
                self.report.errors.append(
                    f'{self.path}: {m.topic} at {m.log_time_ns} ns: cannot deserialize: {exc}')
                continue
            self.report.messages_read += 1
            yield BagMessage(m.topic, m.msgtype, m.log_time_ns, msg)

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        """Deserialize CDR bytes of a type this bag defines."""
        return self._decode(data, normalize_msgtype(msgtype))

    def _decode(self, data: bytes, msgtype: str) -> Any:
        # Trailing bytes are tolerated: rmw_serialize (rclpy.serialization) reports its size
        # estimate as the length, so bags written from it carry unused bytes after the
        # message; rosbags' own deserialize_cdr refuses those.
        if len(data) < 4 or data[:2] not in (b'\x00\x00', b'\x00\x01'):
            raise ValueError('not CDR: bad encapsulation header')
        store, _ = self._typestore()
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        msg, pos = func(data[4:], 0, msgdef.cls, store)
        if pos + 4 > len(data):
            raise ValueError(f'{len(data)} bytes are shorter than a {msgtype}')
        return msg
