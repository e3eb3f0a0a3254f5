"""BagWriter output read back by mcap's own reader and mcap-ros2-support's CDR decoder."""

from __future__ import annotations

import errno
import os
import struct
from pathlib import Path
from typing import IO, Any

import pytest
import yaml
from bag_helpers import cdr_string, definitions_of
from jamming_control.bag.msgdefs import MessageDefinitionSource
from jamming_control.bag.qos import QosProfile
from jamming_control.bag.reader import BagReader
from jamming_control.bag.writer import BagWriter, ExperimentMetadata
from jamming_control.errors import (
    BagFormatError,
    BagUsageError,
    BagWriteError,
)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROOT = Path(__file__).resolve().parents[3]
T0 = 1_700_000_000_000_000_000


@pytest.fixture
def definitions() -> MessageDefinitionSource:
    return definitions_of('sensor_msgs')


def cdr_fluid_pressure(sec: int, nanosec: int, frame: str, pressure: float, variance: float
                       ) -> bytes:
    """sensor_msgs/FluidPressure by hand: Header{Time{int32, uint32}, string}, 2 x float64."""
    raw = frame.encode() + b'\x00'
    body = struct.pack('<iII', sec, nanosec, len(raw)) + raw
    body += b'\x00' * (-len(body) % 8)  # float64 alignment, relative to the body start
    body += struct.pack('<dd', pressure, variance)
    return b'\x00\x01\x00\x00' + body


def decoded(path: Path) -> list[tuple[str, str, int, int, Any]]:
    """(topic, schema name, log time, publish time, decoded) with mcap's reader."""
    out = []
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, value in reader.iter_decoded_messages():
            out.append((channel.topic, schema.name, message.log_time, message.publish_time,
                        value))
    return out


def test_fluid_pressure_round_trips_field_by_field_through_an_independent_decoder(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 'run1'
    with BagWriter(bag, definitions=definitions) as writer:
        writer.add_topic('/vacuum/pressure', 'sensor_msgs/msg/FluidPressure', [QosProfile()])
        writer.write('/vacuum/pressure', cdr_fluid_pressure(12, 345, 'vac', 61325.5, 2.25),
                     T0 + 10, T0 + 3)
        writer.write('/vacuum/pressure', cdr_fluid_pressure(13, 7, 'vacuum_sensor', -1.0, 0.0),
                     T0 + 20)
    rows = decoded(bag / 'run1_0.mcap')
    assert [row[:4] for row in rows] == [
        ('/vacuum/pressure', 'sensor_msgs/msg/FluidPressure', T0 + 10, T0 + 3),
        ('/vacuum/pressure', 'sensor_msgs/msg/FluidPressure', T0 + 20, T0 + 20),
    ]
    first, second = rows[0][4], rows[1][4]
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (12, 345)
    assert first.header.frame_id == 'vac'
    assert (first.fluid_pressure, first.variance) == (61325.5, 2.25)
    assert (second.header.stamp.sec, second.header.frame_id) == (13, 'vacuum_sensor')
    assert (second.fluid_pressure, second.variance) == (-1.0, 0.0)


def test_the_file_has_profile_ros2_and_schema_and_channel_as_rosbag2_writes_them(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 'b'
    offered = [QosProfile(depth=1, durability='transient_local')]
    with BagWriter(bag, definitions=definitions) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String', offered)
        writer.write('/chatter', cdr_string('hi'), T0)
    with open(bag / 'b_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == 'ros2'
    assert summary is not None
    (schema,) = summary.schemas.values()
    (channel,) = summary.channels.values()
    assert (schema.name, schema.encoding) == ('std_msgs/msg/String', 'ros2msg')
    assert schema.data.decode().endswith('\nstring data\n')
    assert channel.message_encoding == 'cdr'
    assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    assert channel.metadata['offered_qos_profiles'] == (
        '- history: keep_last\n  depth: 1\n  reliability: reliable\n'
        '  durability: transient_local\n  deadline:\n    sec: 0\n    nsec: 0\n'
        '  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: system_default\n'
        '  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
        '  avoid_ros_namespace_conventions: false'
    )
    assert summary.statistics is not None
    assert summary.statistics.message_count == 1
    assert summary.chunk_indexes and summary.chunk_indexes[0].message_index_offsets


def test_metadata_yaml_has_the_rosbag2_version_9_layout(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 'exp'
    with BagWriter(bag, definitions=definitions, custom_data={'operator': 'ada'}) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String', [QosProfile(depth=3)])
        writer.add_topic('/idle', 'std_msgs/msg/String')
        for index in range(3):
            writer.write('/chatter', cdr_string(f'm{index}'), T0 + index * 1_000_000)
    document = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = document['rosbag2_bagfile_information']
    assert list(info) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro',
    ]
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['duration'] == {'nanoseconds': 2_000_000}
    assert info['starting_time'] == {'nanoseconds_since_epoch': T0}
    assert info['message_count'] == 3
    chatter, idle = info['topics_with_message_count']
    assert chatter['message_count'] == 3 and idle['message_count'] == 0
    assert list(chatter['topic_metadata']) == [
        'name', 'type', 'serialization_format', 'offered_qos_profiles', 'type_description_hash',
    ]
    assert chatter['topic_metadata']['name'] == '/chatter'
    assert chatter['topic_metadata']['type'] == 'std_msgs/msg/String'
    assert chatter['topic_metadata']['serialization_format'] == 'cdr'
    assert chatter['topic_metadata']['offered_qos_profiles'][0]['depth'] == 3
    assert chatter['topic_metadata']['offered_qos_profiles'][0]['history'] == 'keep_last'
    assert idle['topic_metadata']['offered_qos_profiles'] == []
    assert (info['compression_format'], info['compression_mode']) == ('', '')
    assert info['relative_file_paths'] == ['exp_0.mcap']
    assert info['files'] == [{
        'path': 'exp_0.mcap', 'starting_time': {'nanoseconds_since_epoch': T0},
        'duration': {'nanoseconds': 2_000_000}, 'message_count': 3,
    }]
    assert info['custom_data'] == {'operator': 'ada'}
    assert info['ros_distro'] == 'jazzy'


def test_a_size_limit_splits_into_numbered_files_that_keep_every_message_in_order(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 's'
    with BagWriter(bag, definitions=definitions, chunk_size=2048,
                   max_bagfile_size=8192) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
        for index in range(600):
            writer.write('/chatter', cdr_string(f'message number {index:04d}'), T0 + index)
    files = sorted(bag.glob('*.mcap'))
    assert len(files) >= 3
    assert [file.name for file in files[:3]] == ['s_0.mcap', 's_1.mcap', 's_2.mcap']
    texts = [row[4].data for file in files for row in decoded(file)]
    assert texts == [f'message number {index:04d}' for index in range(600)]
    for file in files[:-1]:
        assert file.stat().st_size < 8192 + 2 * 2048 + 4096
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [file.name for file in files]
    assert sum(entry['message_count'] for entry in info['files']) == 600


def test_a_duration_limit_starts_a_new_file_once_the_span_is_reached(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 'd'
    with BagWriter(bag, definitions=definitions, max_bagfile_duration_ns=1_000) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
        for index in range(5):
            writer.write('/chatter', cdr_string(str(index)), T0 + index * 600)
    # times 0, 600 | 1200, 1800 | 2400: a file closes when a message is >= 1000 ns after
    # the file's first message.
    counts = [len(decoded(file)) for file in sorted(bag.glob('*.mcap'))]
    assert counts == [2, 2, 1]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_every_chunk_compression_reads_back_with_mcap(
    tmp_path: Path, definitions: MessageDefinitionSource, compression: str
) -> None:
    bag = tmp_path / compression
    with BagWriter(bag, definitions=definitions, compression=compression,
                   chunk_size=256) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
        for index in range(50):
            writer.write('/chatter', cdr_string('x' * index), T0 + index)
    assert [row[4].data for row in decoded(bag / f'{compression}_0.mcap')] == [
        'x' * index for index in range(50)
    ]
    with open(bag / f'{compression}_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    expected = {'zstd': 'zstd', 'lz4': 'lz4', 'none': ''}[compression]
    assert {index.compression for index in summary.chunk_indexes} == {expected}


def test_experiment_metadata_is_stored_as_mcap_metadata_records(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    experiment = ExperimentMetadata(
        rig_description='lines:\n  - finger_left\n', parameter_files={'rig.yaml': 'a: 1\n'},
        git_revision='8731d06', operator_note='pinch test, soft sponge',
        start_time_ns=1_700_000_000_123_456_000,
    )
    bag = tmp_path / 'm'
    with BagWriter(bag, definitions=definitions, experiment=experiment) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
        writer.write('/chatter', cdr_string('a'), T0)
    with open(bag / 'm_0.mcap', 'rb') as stream:
        records = {record.name: record.metadata for record in make_reader(stream).iter_metadata()}
    assert records['jamming_experiment'] == {
        'rig_description': 'lines:\n  - finger_left\n',
        'git_revision': '8731d06',
        'operator_note': 'pinch test, soft sponge',
        'start_time_ns': '1700000000123456000',
        'start_time': '2023-11-14T22:13:20.123456+00:00',
        'parameter_file:rig.yaml': 'a: 1\n',
    }
    rosbag2 = yaml.safe_load(records['rosbag2']['serialized_metadata'])
    assert rosbag2['message_count'] == 1 and rosbag2['version'] == 9
    reader = BagReader(bag)
    reader.open()
    assert reader.experiment['operator_note'] == 'pinch test, soft sponge'


def test_the_reader_gives_topics_counts_times_and_filters(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 'r'
    with BagWriter(bag, definitions=definitions) as writer:
        writer.add_topic('/a', 'std_msgs/msg/String', [QosProfile(reliability='best_effort')])
        writer.add_topic('/p', 'sensor_msgs/msg/FluidPressure')
        for index in range(10):
            writer.write('/a', cdr_string(str(index)), T0 + index * 100)
            writer.write('/p', cdr_fluid_pressure(0, index, 'f', 1.0 * index, 0.0),
                         T0 + index * 100 + 50)
    with BagReader(bag) as reader:
        assert reader.message_count == 20
        assert (reader.start_ns, reader.end_ns, reader.duration_ns) == (T0, T0 + 950, 950)
        assert reader.complete and reader.problems == []
        assert reader.topics['/a'].message_count == 10
        assert reader.topics['/a'].offered_qos == (QosProfile(reliability='best_effort'),)
        assert reader.topics['/p'].type_name == 'sensor_msgs/msg/FluidPressure'
        window = list(reader.messages(topics=['/a'], start_ns=T0 + 200, end_ns=T0 + 500))
        assert [message.log_time_ns - T0 for message in window] == [200, 300, 400]
        assert window[0].data == cdr_string('2')
        everything = [message.log_time_ns - T0 for message in reader.messages()]
        assert everything == sorted(everything) and len(everything) == 20
        with pytest.raises(BagUsageError, match=r'has no topic /nope; it has /a, /p'):
            list(reader.messages(topics=['/nope']))


def test_an_existing_bag_directory_is_refused(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    (tmp_path / 'taken').mkdir()
    with pytest.raises(BagWriteError, match=r'taken: it already exists'):
        BagWriter(tmp_path / 'taken', definitions=definitions).open()


def test_an_unwritable_path_is_a_clear_bag_write_error(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    with pytest.raises(BagWriteError, match=r'cannot create bag directory .*file/bag: Not a dir'):
        BagWriter(blocker / 'bag', definitions=definitions).open()


class QuotaFile:
    """A real file that refuses writes beyond ``quota`` bytes with ENOSPC, like a full disk."""

    def __init__(self, path: Path, quota: int) -> None:
        self._file: IO[bytes] = open(path, 'xb')  # noqa: SIM115
        self._quota = quota

    def write(self, data: bytes) -> int:
        room = self._quota - self._file.tell()
        if len(data) > room:
            self._file.write(bytes(data[:max(room, 0)]))
            self._file.flush()
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self._file.write(data)

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def fileno(self) -> int:
        return self._file.fileno()

    def close(self) -> None:
        self._file.close()


def test_a_full_disk_raises_and_the_chunks_already_written_stay_readable(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 'full'
    writer = BagWriter(bag, definitions=definitions, chunk_size=512,
                       opener=lambda path: QuotaFile(path, 6000))  # type: ignore[arg-type,return-value]
    writer.open()
    writer.add_topic('/chatter', 'std_msgs/msg/String')
    written = 0
    with pytest.raises(BagWriteError, match=r'no space left on device; the file keeps every'):
        for index in range(10_000):
            writer.write('/chatter', cdr_string(f'{index:08d}'), T0 + index)
            written += 1
    with pytest.raises(BagWriteError, match=r'failed earlier: writing a message of /chatter'):
        writer.write('/chatter', cdr_string('late'), T0)
    summary = writer.close()
    assert not summary.complete and 'no space left on device' in summary.problem
    reader = BagReader(bag / 'full_0.mcap')
    reader.open()
    assert not reader.complete
    read = [message.data for message in reader.messages()]
    # The write that raised may have landed its chunk before the index write failed.
    assert 0 < len(read) <= written + 1
    assert read == [cdr_string(f'{index:08d}') for index in range(len(read))]


def test_writer_refuses_unregistered_topics_conflicting_types_and_bad_options(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    with pytest.raises(BagUsageError, match=r"unknown compression 'gzip'"):
        BagWriter(tmp_path / 'x', compression='gzip')
    writer = BagWriter(tmp_path / 'y', definitions=definitions)
    writer.open()
    writer.add_topic('/chatter', 'std_msgs/msg/String')
    with pytest.raises(BagUsageError, match=r'topic /other is not registered'):
        writer.write('/other', b'', T0)
    with pytest.raises(BagUsageError, match=r'already recorded as std_msgs/msg/String'):
        writer.add_topic('/chatter', 'sensor_msgs/msg/FluidPressure')
    with pytest.raises(BagUsageError, match=r'must be absolute'):
        writer.add_topic('chatter', 'std_msgs/msg/String')
    assert writer.close().complete


def test_record_registers_on_first_sight_like_the_recorder_node_will_call_it(
    tmp_path: Path, definitions: MessageDefinitionSource
) -> None:
    bag = tmp_path / 'node'
    with BagWriter(bag, definitions=definitions) as writer:
        writer.record('/chatter', 'std_msgs/msg/String', cdr_string('a'), T0 + 5, T0 + 1,
                      [QosProfile()], 'RIHS01_' + '0' * 64)
        writer.record('/chatter', 'std_msgs/msg/String', cdr_string('b'), T0 + 6, T0 + 2)
    with BagReader(bag) as reader:
        assert reader.topics['/chatter'].type_description_hash == 'RIHS01_' + '0' * 64
        assert [(m.log_time_ns - T0, m.publish_time_ns - T0) for m in reader.messages()] == [
            (5, 1), (6, 2),
        ]


PNG_HEAD = b'\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR'


@pytest.mark.parametrize(
    ('content', 'message'),
    [
        (PNG_HEAD, r'is not an MCAP file: it starts with 89 50 4e 47 0d 0a 1a 0a \(a PNG image\)'),
        (bytes(range(200, 250)), r'is not an MCAP file: .*\(unrecognised data\), not the MCAP '
                                 r'magic 89 4d 43 41 50 30 0d 0a'),
        (b'', r'is empty: not an MCAP file'),
        (b'\x89MCA', r'is truncated: it ends after 4 bytes, inside the MCAP magic'),
        (b'SQLite format 3\x00' + b'\x00' * 84, r'an SQLite database'),
    ],
)
def test_a_foreign_file_is_refused_with_a_message_naming_what_it_is(
    tmp_path: Path, content: bytes, message: str
) -> None:
    path = tmp_path / 'thing.mcap'
    path.write_bytes(content)
    with pytest.raises(BagFormatError, match=message):
        BagReader(path).open()


def test_a_missing_bag_and_a_bad_metadata_yaml_are_refused(tmp_path: Path) -> None:
    with pytest.raises(BagFormatError, match=r'nothere does not exist'):
        BagReader(tmp_path / 'nothere').open()
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n'
        '  relative_file_paths: [a.db3]\n'
    )
    with pytest.raises(BagFormatError, match=r"describes a 'sqlite3' bag; only 'mcap'"):
        BagReader(tmp_path / 'bag').open()
