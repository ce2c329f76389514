"""BagWriter / BagReader: rosbag2-MCAP round trips, chunk policy, damage and bad input."""

from __future__ import annotations

import dataclasses
import errno
import functools
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from mcap.reader import SeekingReader
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rehab_interfaces.msg import Note, NoteArray, RobotState, SessionState
from rehab_metrics.core import bag as bagmod
from rehab_metrics.core.bag import (
    BagError,
    BagReader,
    BagWriter,
    format_qos_profiles,
    parse_qos_profiles,
)
from rehab_metrics.core.msgdefs import SEPARATOR, MsgDefLibrary, field_dependencies

SESSION = {'robot': 'elbow', 'protocol': 'flexion_1', 'mode': 'active_assist',
           'subject_id': 'S017', 'parameters': {'gain': 2.5, 'trials': 3}}
QOS = format_qos_profiles([{
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': {'sec': 0, 'nsec': 0}, 'lifespan': {'sec': 0, 'nsec': 0},
    'liveliness': 'automatic', 'liveliness_lease_duration': {'sec': 0, 'nsec': 200000000},
    'avoid_ros_namespace_conventions': False}])


@functools.cache
def _typestore(msgtype: str) -> Any:
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.msg import get_types_from_msg

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(MsgDefLibrary().definition(msgtype).text, msgtype))
    return store


def exact_cdr(msg: Any) -> bytes:
    """CDR bytes of ``msg`` as a DDS subscriber receives them.

    rclpy.serialization.serialize_message returns rmw_serialize's buffer, whose length is
    Fast DDS' size *estimate*: unused bytes follow the message. A publication on the wire
    carries the exact length (padded to 4), which is what the recorder stores; rosbags'
    strict reader refuses the estimate's tail. The exact end is where a CDR decoder stops.
    """
    raw = serialize_message(msg)
    msgtype = type(msg).__module__.split('.')[0] + '/msg/' + type(msg).__name__
    store = _typestore(msgtype)
    msgdef = store.get_msgdef(msgtype)
    _, pos = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, store)
    return raw[:4 + (pos + 3) // 4 * 4]


def as_plain(value: Any) -> Any:
    """A message (rclpy, rosbags or mcap_ros2 object) as nested plain Python values."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {k: as_plain(getattr(value, k)) for k in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value):
        # rosbags: constants are fields too (ROS 2 field names are lower case, constants not)
        return {f.name: as_plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not f.name.startswith('__') and not f.name.isupper()}
    if hasattr(value, '__slots__') and not isinstance(value, (str, bytes)):
        return {k: as_plain(getattr(value, k)) for k in value.__slots__ if not k.startswith('_')}
    if isinstance(value, bytes) and len(value) == 1:
        return value[0]             # rclpy's `byte` fields; rosbags and mcap_ros2 give ints
    if isinstance(value, (str, bytes, int, float, bool)) or value is None:
        return value
    return [as_plain(v) for v in value]


def sample_messages() -> list[tuple[str, str, Any]]:
    """(topic, msgtype, message) covering custom, nested, std and diagnostic types."""
    out: list[tuple[str, str, Any]] = []
    for k in range(30):
        rs = RobotState()
        rs.header.stamp.sec = 100 + k
        rs.header.stamp.nanosec = 1000 * k
        rs.header.frame_id = 'base'
        rs.tick = 1_000_000 + k
        rs.robot = 'elbow'
        rs.name = ['elbow']
        rs.position = [0.01 * k]
        rs.velocity = [-0.5 * k]
        rs.effort = [1.5]
        rs.interaction = [0.25]
        rs.sensor_name = ['f_e', 'f_x']
        rs.sensor_value = [3.0, -4.0]
        rs.status = RobotState.STATUS_LIMIT | RobotState.STATUS_WATCHDOG
        rs.deadline_misses = k
        out.append(('/station1/robot_state', 'rehab_interfaces/msg/RobotState', rs))
        if k % 5 == 0:
            na = NoteArray()
            na.header.stamp.sec = 100 + k
            na.lookahead = 2.5
            na.notes = [Note(id=k, time=1.5 * k, lane=Note.LANE_BOTH, target=0.02, hold=0.4,
                             blocked=bool(k % 2)), Note(id=k + 1, lane=Note.LANE_INDEX)]
            out.append(('/station1/notes', 'rehab_interfaces/msg/NoteArray', na))
            ss = SessionState(state=SessionState.STATE_RUNNING, mode=SessionState.MODE_RESISTIVE,
                              reason='start', subject_id='S017', trial=k, blend=0.5)
            out.append(('/station1/supervisor/state', 'rehab_interfaces/msg/SessionState', ss))
            js = JointState(name=['a', 'b'], position=[1.0, 2.0], velocity=[], effort=[0.5, 0.25])
            out.append(('/station1/joint_states', 'sensor_msgs/msg/JointState', js))
            ws = WrenchStamped()
            ws.wrench.force.x = 1.25
            ws.wrench.torque.z = -2.0
            out.append(('/station1/interaction_wrench', 'geometry_msgs/msg/WrenchStamped', ws))
            da = DiagnosticArray(status=[DiagnosticStatus(
                level=DiagnosticStatus.WARN, name='recorder', message='ok',
                values=[KeyValue(key='written', value=str(k))])])
            out.append(('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', da))
            clk = Clock()
            clk.clock.sec = k
            out.append(('/clock', 'rosgraph_msgs/msg/Clock', clk))
            out.append(('/station1/text', 'std_msgs/msg/String', String(data=f'note {k} ü')))
    return out


def write_bag(path: Path, messages: list[tuple[str, str, Any]], *, raw: bool = False,
              **kwargs: Any) -> list[tuple[str, int, Any]]:
    """Write ``messages`` 1 ms apart; returns (topic, log_time_ns, message) as written."""
    written = []
    with BagWriter(path, metadata=SESSION, **kwargs) as writer:
        for k, (topic, msgtype, msg) in enumerate(messages):
            writer.add_topic(topic, msgtype, QOS)
            t = 1_700_000_000_000_000_000 + k * 1_000_000
            data = serialize_message(msg) if raw else exact_cdr(msg)
            assert writer.write(topic, t, data)
            written.append((topic, t, msg))
    return written


def by_topic(items: Iterator[tuple[str, int, Any]] | list[tuple[str, int, Any]]
             ) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}
    for topic, t, msg in items:
        out.setdefault(topic, []).append((t, as_plain(msg)))
    return out


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_round_trip_through_three_readers(tmp_path: Path, compression: str) -> None:
    path = tmp_path / 'session'
    written = write_bag(path, sample_messages(), compression=compression, chunk_size=2048)
    expected = by_topic(written)

    reader = BagReader(path)
    got = by_topic((m.topic, m.log_time_ns, m.msg) for m in reader.messages())
    assert got == expected
    assert reader.report.truncated is False and reader.report.errors == []
    assert reader.report.messages_read == len(written)
    assert reader.metadata['subject_id'] == 'S017'
    assert reader.metadata['parameters'] == '{"gain": 2.5, "trials": 3}'
    assert reader.topics['/station1/notes'] == 'rehab_interfaces/msg/NoteArray'

    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as any_reader:
        got_any = by_topic((c.topic, t, any_reader.deserialize(raw, c.msgtype))
                           for c, t, raw in any_reader.messages())
        assert any_reader.duration > 0
    assert got_any == expected

    from mcap_ros2.reader import read_ros2_messages
    mcap_file = path / 'session_0.mcap'
    got_mcap = by_topic((m.channel.topic, m.log_time_ns, m.ros_msg)
                        for m in read_ros2_messages(str(mcap_file)))
    assert got_mcap == expected

    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == len(written)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == {topic: len(items) for topic, items in expected.items()}
    assert info['relative_file_paths'] == ['session_0.mcap']
    assert info['files'][0]['message_count'] == len(written)
    assert info['starting_time']['nanoseconds_since_epoch'] == written[0][1]
    assert info['duration']['nanoseconds'] == written[-1][1] - written[0][1]
    assert info['custom_data']['robot'] == 'elbow'
    qos = info['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles']
    assert qos[0]['reliability'] == 'reliable' and qos[0]['depth'] == 10
    for entry in info['topics_with_message_count']:
        assert entry['topic_metadata']['type_description_hash'].startswith('RIHS01_')

    # The rosbags rosbag2 reader parses the metadata.yaml as ros2 bag info would.
    from rosbags.rosbag2 import Reader
    with Reader(path) as rb:
        assert rb.message_count == len(written)
        assert {c.topic: c.msgcount for c in rb.connections} == counts


def test_serialize_message_tail_is_tolerated(tmp_path: Path) -> None:
    """Bytes straight from rclpy.serialization (with rmw's unused tail) still decode."""
    path = tmp_path / 'raw'
    written = write_bag(path, sample_messages()[:12], raw=True)
    got = by_topic((m.topic, m.log_time_ns, m.msg) for m in BagReader(path).messages())
    assert got == by_topic(written)


def test_schema_holds_full_definition_and_mcap_records(tmp_path: Path) -> None:
    path = tmp_path / 'defs'
    write_bag(path, sample_messages()[:8])
    with open(path / 'defs_0.mcap', 'rb') as fh:
        reader = SeekingReader(fh)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name: s for s in summary.schemas.values()}
        notes = schemas['rehab_interfaces/msg/NoteArray']
        assert notes.encoding == 'ros2msg'
        text = notes.data.decode()
        for dep in ('builtin_interfaces/Time', 'rehab_interfaces/Note', 'std_msgs/Header'):
            assert text.count(f'{SEPARATOR}\nMSG: {dep}\n') == 1
        assert text.index('MSG: rehab_interfaces/Note') < text.index('MSG: std_msgs/Header')
        channel = next(c for c in summary.channels.values() if c.topic == '/station1/notes')
        assert channel.message_encoding == 'cdr'
        assert parse_qos_profiles(channel.metadata['offered_qos_profiles'])[0]['depth'] == 10
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert records['rehab_session']['protocol'] == 'flexion_1'
    rosbag2 = yaml.safe_load(records['rosbag2']['serialized_metadata'])
    assert rosbag2['message_count'] == 8


def test_msg_dependencies_parser() -> None:
    text = ('# comment Foo/Bar x\nstd_msgs/Header header\nuint8 A = 1\nNote[] notes\n'
            'string<=8 s\nfloat64[3] v\ngeometry_msgs/Point[<=2] p  # trailing\n')
    assert field_dependencies(text, 'rehab_interfaces') == [
        'geometry_msgs/Point', 'rehab_interfaces/Note', 'std_msgs/Header']


def test_chunks_close_on_duration_and_size(tmp_path: Path) -> None:
    path = tmp_path / 'timed'
    data = exact_cdr(JointState(name=['a'], position=[1.0]))
    with BagWriter(path, chunk_size=1 << 24, chunk_max_duration_s=0.2) as writer:
        writer.add_topic('/js', 'sensor_msgs/msg/JointState', QOS)
        for k in range(2000):       # 2 s at 1 kHz
            writer.write('/js', k * 1_000_000, data)
    with open(path / 'timed_0.mcap', 'rb') as fh:
        summary = SeekingReader(fh).get_summary()
    assert summary is not None
    spans = [c.message_end_time - c.message_start_time for c in summary.chunk_indexes]
    assert len(spans) == 10
    assert max(spans) < 200_000_000

    path2 = tmp_path / 'sized'
    with BagWriter(path2, chunk_size=4096, chunk_max_duration_s=100.0) as writer:
        writer.add_topic('/js', 'sensor_msgs/msg/JointState', QOS)
        for k in range(1000):
            writer.write('/js', k * 1_000_000, data)
    with open(path2 / 'sized_0.mcap', 'rb') as fh:
        summary = SeekingReader(fh).get_summary()
    assert summary is not None
    # The first chunk also holds the schema and channel records.
    assert all(c.uncompressed_size <= 4096 for c in summary.chunk_indexes[1:])
    assert len(summary.chunk_indexes) >= 1000 * len(data) // 4096


def test_tick_closes_an_idle_chunk(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'idle', chunk_max_duration_s=0.2, metadata_interval_s=0.0)
    writer.add_topic('/s', 'std_msgs/msg/String', '')
    writer.write('/s', 1_000_000_000, exact_cdr(String(data='x')))
    assert writer.counts()['/s'].pending == 1
    assert not writer.tick(1_100_000_000)
    assert writer.tick(1_200_000_000)
    assert writer.counts()['/s'].written == 1
    info = yaml.safe_load((tmp_path / 'idle' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == 1
    writer.close()


def test_abandoned_writer_leaves_flushed_chunks_readable(tmp_path: Path) -> None:
    """A writer that is never closed (process killed) loses only its open chunk."""
    path = tmp_path / 'crashed'
    data = exact_cdr(String(data='payload'))
    writer = BagWriter(path, chunk_max_duration_s=0.2, metadata_interval_s=0.0, metadata=SESSION)
    writer.add_topic('/s', 'std_msgs/msg/String', QOS)
    for k in range(1150):           # 1.15 s at 1 kHz: 5 closed chunks + 150 ms open
        writer.write('/s', k * 1_000_000, data)
    flushed = writer.counts()['/s'].written
    assert flushed == 1000 and writer.counts()['/s'].pending == 150
    # No close(): the state a SIGKILL leaves on disk.
    reader = BagReader(path)
    messages = list(reader.messages())
    assert len(messages) == flushed
    assert [m.log_time_ns for m in messages] == [k * 1_000_000 for k in range(flushed)]
    assert reader.report.truncated is True
    assert reader.metadata['robot'] == 'elbow'
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == flushed
    assert info['topics_with_message_count'][0]['message_count'] == flushed


def test_truncated_file_reads_up_to_the_damage(tmp_path: Path) -> None:
    path = tmp_path / 'full'
    data = exact_cdr(String(data='payload'))
    with BagWriter(path, chunk_size=1 << 24, chunk_max_duration_s=0.1) as writer:
        writer.add_topic('/s', 'std_msgs/msg/String', QOS)
        for k in range(1000):
            writer.write('/s', k * 1_000_000, data)
    mcap_file = path / 'full_0.mcap'
    with open(mcap_file, 'rb') as fh:
        summary = SeekingReader(fh).get_summary()
    assert summary is not None
    chunks = summary.chunk_indexes
    # Cut in the middle of the fourth chunk: the first three survive.
    cut = chunks[3].chunk_start_offset + chunks[3].chunk_length // 2
    damaged = tmp_path / 'cut.mcap'
    damaged.write_bytes(mcap_file.read_bytes()[:cut])
    reader = BagReader(damaged)
    times = [m.log_time_ns for m in reader.messages()]
    expected = sum(1 for k in range(1000) if k * 1_000_000 <= chunks[2].message_end_time)
    assert len(times) == expected == 300
    assert reader.report.truncated is True
    assert reader.report.lost_bytes == cut - (chunks[3].chunk_start_offset)
    assert any('cut.mcap' in e for e in reader.report.errors)
    assert list(reader.raw_messages())[0].data == data


def test_corrupt_chunk_in_the_middle_is_skipped(tmp_path: Path) -> None:
    path = tmp_path / 'flip'
    data = exact_cdr(String(data='payload'))
    with BagWriter(path, chunk_max_duration_s=0.1, compression='none') as writer:
        writer.add_topic('/s', 'std_msgs/msg/String', QOS)
        for k in range(500):
            writer.write('/s', k * 1_000_000, data)
    mcap_file = path / 'flip_0.mcap'
    with open(mcap_file, 'rb') as fh:
        summary = SeekingReader(fh).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[2]
    raw = bytearray(mcap_file.read_bytes())
    raw[chunk.chunk_start_offset + chunk.chunk_length - 20] ^= 0xFF   # inside its records
    del raw[-40:]                                                     # and no footer
    damaged = tmp_path / 'flip.mcap'
    damaged.write_bytes(bytes(raw))
    reader = BagReader(damaged)
    count = sum(1 for _ in reader.messages())
    assert count == 500 - 100
    assert any('skipped' in e for e in reader.report.errors)


def test_split_continues_in_a_new_file(tmp_path: Path) -> None:
    path = tmp_path / 'split'
    data = exact_cdr(String(data='x'))
    with BagWriter(path) as writer:
        writer.add_topic('/s', 'std_msgs/msg/String', QOS)
        for k in range(10):
            writer.write('/s', k, data)
        assert writer.split() == path / 'split_1.mcap'
        for k in range(10, 25):
            writer.write('/s', k, data)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == ['split_0.mcap', 'split_1.mcap']
    assert [f['message_count'] for f in info['files']] == [10, 15]
    assert info['message_count'] == 25
    reader = BagReader(path)
    assert [m.log_time_ns for m in reader.messages()] == list(range(25))
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as any_reader:
        assert sum(1 for _ in any_reader.messages()) == 25


class _QuotaFile(bagmod._DurableFile):
    """A file on a disk with ``room`` bytes left: the OS writes what fits, then ENOSPC."""

    room = 0

    def _os_write(self, view: memoryview) -> int:
        left = self.room - self.tell()
        if left <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return super()._os_write(view[:left])


def test_disk_full_stops_cleanly_and_keeps_data(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    _QuotaFile.room = 60_000
    monkeypatch.setattr(bagmod, '_open_storage', _QuotaFile)
    path = tmp_path / 'full'
    data = exact_cdr(JointState(name=['a', 'b'], position=[1.0, 2.0]))
    writer = BagWriter(path, compression='none', chunk_max_duration_s=0.05,
                       metadata_interval_s=0.0)
    writer.add_topic('/js', 'sensor_msgs/msg/JointState', QOS)
    results = [writer.write('/js', k * 1_000_000, data) for k in range(3000)]
    assert writer.error is not None and 'disk full' in writer.error
    assert 'full_0.mcap' in writer.error
    assert results[-1] is False
    counts = writer.counts()['/js']
    assert counts.received == 3000
    assert counts.written + counts.dropped == 3000 and counts.dropped > 0
    writer.close()            # must not raise
    reader = BagReader(path)
    times = [m.log_time_ns for m in reader.messages()]
    assert times == [k * 1_000_000 for k in range(counts.written)]
    assert reader.report.truncated is True
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == counts.written


def test_unknown_type_is_skipped_with_a_notice(tmp_path: Path) -> None:
    from mcap.writer import Writer
    file = tmp_path / 'mixed.mcap'
    with open(file, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
        good = w.register_channel('/good', 'cdr', sid, {'offered_qos_profiles': ''})
        xid = w.register_schema('vendor/msg/Blob', 'jsonschema', b'{}')
        bad = w.register_channel('/blob', 'cdr', xid, {'offered_qos_profiles': ''})
        w.add_message(good, 1, exact_cdr(String(data='hi')), 1)
        w.add_message(bad, 2, b'\x00\x01\x00\x00xxxx', 2)
        w.finish()
    reader = BagReader(file)
    msgs = list(reader.messages())
    assert [(m.topic, m.msg.data) for m in msgs] == [('/good', 'hi')]
    assert any('/blob' in e and 'skipped' in e for e in reader.report.errors)
    assert len(list(reader.raw_messages())) == 2


def test_bad_input_names_the_file(tmp_path: Path) -> None:
    missing = tmp_path / 'nope'
    with pytest.raises(BagError, match='nope'):
        BagReader(missing)
    empty_dir = tmp_path / 'empty'
    empty_dir.mkdir()
    with pytest.raises(BagError, match='no .mcap file'):
        BagReader(empty_dir)
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(os.urandom(4096))
    with pytest.raises(BagError, match='garbage.mcap.*not an MCAP file'):
        BagReader(garbage)
    tiny = tmp_path / 'tiny.mcap'
    tiny.write_bytes(b'\x89MCA')
    with pytest.raises(BagError, match='tiny.mcap.*too short'):
        BagReader(tiny)
    cut_header = tmp_path / 'cut_header.mcap'
    good = tmp_path / 'good'
    write_bag(good, sample_messages()[:2])
    cut_header.write_bytes((good / 'good_0.mcap').read_bytes()[:20])
    with pytest.raises(BagError, match='cut_header.mcap.*truncated inside its MCAP header'):
        BagReader(cut_header)
    headless = tmp_path / 'headless.mcap'
    headless.write_bytes(bagmod.MCAP_MAGIC + b'\x05' + (4).to_bytes(8, 'little') + b'abcd')
    with pytest.raises(BagError, match='headless.mcap.*no header'):
        BagReader(headless)
    bad_meta = tmp_path / 'badmeta'
    write_bag(bad_meta, sample_messages()[:2])
    (bad_meta / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
    with pytest.raises(BagError, match='metadata.yaml.*not valid YAML'):
        BagReader(bad_meta)


def test_writer_refuses_bad_arguments(tmp_path: Path) -> None:
    existing = tmp_path / 'exists'
    existing.mkdir()
    with pytest.raises(BagError, match='exists already, not overwriting'):
        BagWriter(existing)
    with pytest.raises(BagError, match='would hold a name'):
        BagWriter(tmp_path / 'a', metadata={'patient_name': 'Jane Doe'})
    with pytest.raises(BagError, match='not a pseudonymous code'):
        BagWriter(tmp_path / 'b', metadata={'subject_id': 'Jane Doe'})
    with pytest.raises(BagError, match='unknown compression'):
        BagWriter(tmp_path / 'c', compression='bz2')
    writer = BagWriter(tmp_path / 'd')
    with pytest.raises(BagError, match='no definition nosuch_msgs/msg/Thing.msg'):
        writer.add_topic('/x', 'nosuch_msgs/msg/Thing')
    with pytest.raises(BagError, match='not added'):
        writer.write('/y', 0, b'')
    writer.add_topic('/s', 'std_msgs/msg/String')
    with pytest.raises(BagError, match='recorded as std_msgs/msg/String'):
        writer.add_topic('/s', 'sensor_msgs/msg/JointState')
    writer.close()
    assert writer.write('/s', 1, b'\x00\x01\x00\x00') is False
    assert writer.counts()['/s'].dropped == 1
    shutil.rmtree(tmp_path / 'd')
