"""A strict, streaming MCAP record scanner that stops cleanly where a file stops being valid.

Used by the reader (files with and without a summary) and by recovery. It reads records in
file order, checks every chunk (size, CRC, compression) and every record length against the
file size, and reports the first problem in plain words instead of raising mid-iteration.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import lz4.frame  # type: ignore[import-untyped]
import zstandard

from jamming_control.errors import BagFormatError

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
_NAMES = {
    OP_HEADER: 'Header', OP_FOOTER: 'Footer', OP_SCHEMA: 'Schema', OP_CHANNEL: 'Channel',
    OP_MESSAGE: 'Message', OP_CHUNK: 'Chunk', OP_MESSAGE_INDEX: 'MessageIndex',
    OP_CHUNK_INDEX: 'ChunkIndex', OP_ATTACHMENT: 'Attachment',
    OP_ATTACHMENT_INDEX: 'AttachmentIndex', OP_STATISTICS: 'Statistics',
    OP_METADATA: 'Metadata', OP_METADATA_INDEX: 'MetadataIndex',
    OP_SUMMARY_OFFSET: 'SummaryOffset', OP_DATA_END: 'DataEnd',
}
_SIGNATURES = (
    (b'\x89PNG\r\n\x1a\n', 'a PNG image'),
    (b'SQLite format 3\x00', 'an SQLite database (a rosbag2 sqlite3 bag? only mcap is read)'),
    (b'#ROSBAG V2.0', 'a ROS 1 bag'),
    (b'\x1f\x8b', 'gzip data'),
    (b'PK\x03\x04', 'a ZIP archive'),
    (b'%PDF', 'a PDF document'),
    (b'\x28\xb5\x2f\xfd', 'a zstd frame'),
    (b'\x7fELF', 'an ELF executable'),
)


class RecordError(Exception):
    """A record's body does not parse (internal; turned into a problem string)."""


class _Body:
    """Cursor over one record body."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, size: int) -> memoryview:
        end = self.pos + size
        if size < 0 or end > len(self.data):
            raise RecordError(f'field needs {size} bytes at offset {self.pos}, record ends')
        view = self.data[self.pos:end]
        self.pos = end
        return view

    def u16(self) -> int:
        return int(struct.unpack_from('<H', self.take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack_from('<I', self.take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack_from('<Q', self.take(8))[0])

    def string(self) -> str:
        raw = bytes(self.take(self.u32()))
        try:
            return raw.decode('utf-8')
        except UnicodeDecodeError as exc:
            raise RecordError(f'string is not UTF-8: {exc}') from exc

    def string_map(self) -> dict[str, str]:
        size = self.u32()
        inner = _Body(self.take(size))
        result: dict[str, str] = {}
        while inner.pos < len(inner.data):
            key = inner.string()
            result[key] = inner.string()
        return result

    def rest(self) -> bytes:
        return bytes(self.take(len(self.data) - self.pos))


@dataclass(frozen=True)
class SchemaRecord:
    """An MCAP Schema."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRecord:
    """An MCAP Channel."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class MessageRecord:
    """An MCAP Message."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class MetadataRecord:
    """An MCAP Metadata record."""

    name: str
    metadata: dict[str, str]


Record = SchemaRecord | ChannelRecord | MessageRecord | MetadataRecord


def parse_schema(body: _Body) -> SchemaRecord:
    """Schema: id u16, name, encoding, data (u32-prefixed)."""
    schema_id = body.u16()
    name = body.string()
    encoding = body.string()
    data = bytes(body.take(body.u32()))
    return SchemaRecord(schema_id, name, encoding, data)


def parse_channel(body: _Body) -> ChannelRecord:
    """Channel: id u16, schema id u16, topic, message encoding, metadata map."""
    channel_id = body.u16()
    schema_id = body.u16()
    topic = body.string()
    encoding = body.string()
    return ChannelRecord(channel_id, schema_id, topic, encoding, body.string_map())


def parse_message(body: _Body) -> MessageRecord:
    """Message: channel id u16, sequence u32, log time u64, publish time u64, data."""
    channel_id = body.u16()
    sequence = body.u32()
    log_time = body.u64()
    publish_time = body.u64()
    return MessageRecord(channel_id, sequence, log_time, publish_time, body.rest())


def parse_metadata(body: _Body) -> MetadataRecord:
    """Metadata: name, map."""
    name = body.string()
    return MetadataRecord(name, body.string_map())


def describe_foreign(head: bytes) -> str:
    """Name what a file that is not MCAP seems to be, from its first bytes."""
    for signature, what in _SIGNATURES:
        if head.startswith(signature):
            return what
    if head and all(32 <= byte < 127 or byte in (9, 10, 13) for byte in head):
        return 'text'
    return 'unrecognised data'


def check_magic(path: Path, head: bytes) -> None:
    """Raise BagFormatError naming the problem unless ``head`` starts with the MCAP magic.

    ``head`` is the first (up to 16) bytes of the file, enough to name common foreign files.
    """
    if not head:
        raise BagFormatError(f'{path} is empty: not an MCAP file')
    if head[:len(MAGIC)] == MAGIC:
        return
    if MAGIC.startswith(head):
        raise BagFormatError(
            f'{path} is truncated: it ends after {len(head)} bytes, inside the MCAP magic'
        )
    shown = ' '.join(f'{byte:02x}' for byte in head[:8])
    raise BagFormatError(
        f'{path} is not an MCAP file: it starts with {shown} ({describe_foreign(head)}), '
        f'not the MCAP magic 89 4d 43 41 50 30 0d 0a'
    )


def decompress_chunk(compression: str, data: bytes, uncompressed_size: int) -> bytes:
    """Decompress chunk records; raises RecordError on any mismatch."""
    if compression == '':
        result = data
    elif compression == 'zstd':
        try:
            result = zstandard.ZstdDecompressor().decompress(
                data, max_output_size=uncompressed_size
            )
        except zstandard.ZstdError as exc:
            raise RecordError(f'zstd data does not decompress: {exc}') from exc
    elif compression == 'lz4':
        try:
            result = lz4.frame.decompress(data)
        except RuntimeError as exc:
            raise RecordError(f'lz4 data does not decompress: {exc}') from exc
    else:
        raise RecordError(f'unsupported chunk compression {compression!r}')
    if len(result) != uncompressed_size:
        raise RecordError(
            f'decompressed to {len(result)} bytes, the chunk header says {uncompressed_size}'
        )
    return result


@dataclass(frozen=True)
class ChunkInfo:
    """Time range of a chunk (what a chunk filter sees)."""

    offset: int
    message_start_time: int
    message_end_time: int


@dataclass
class ScanState:
    """What a scan learned; filled while :func:`scan` iterates."""

    path: Path
    profile: str = ''
    library: str = ''
    chunks: int = 0
    skipped_chunks: int = 0
    messages: int = 0
    has_footer: bool = False
    valid_end: int = 0
    problem: str = ''
    schemas: dict[int, SchemaRecord] = field(default_factory=dict)
    channels: dict[int, ChannelRecord] = field(default_factory=dict)


def _parse_inner(data: bytes, state: ScanState) -> list[Record]:
    records: list[Record] = []
    body = _Body(data)
    while body.pos < len(body.data):
        opcode = body.take(1)[0]
        inner = _Body(body.take(body.u64()))
        if opcode == OP_SCHEMA:
            schema = parse_schema(inner)
            state.schemas[schema.id] = schema
            records.append(schema)
        elif opcode == OP_CHANNEL:
            channel = parse_channel(inner)
            state.channels[channel.id] = channel
            records.append(channel)
        elif opcode == OP_MESSAGE:
            records.append(parse_message(inner))
        else:
            raise RecordError(f'a chunk cannot hold a {_NAMES.get(opcode, hex(opcode))} record')
    return records


def scan(
    path: Path,
    state: ScanState,
    chunk_filter: Callable[[ChunkInfo], bool] | None = None,
) -> Iterator[Record]:
    """Yield Schema, Channel, Message and Metadata records of ``path`` in file order.

    Stops at the footer, or at the first record that is incomplete or invalid, leaving the
    reason in ``state.problem`` and the end of the last good record in ``state.valid_end``.
    A chunk rejected by ``chunk_filter`` is skipped without decompressing it. Raises
    BagFormatError only when the file cannot be opened or does not start with the MCAP magic.
    """
    try:
        stream: BinaryIO = open(path, 'rb')  # noqa: SIM115 - closed in finally
    except OSError as exc:
        raise BagFormatError(f'cannot open {path}: {exc.strerror or exc}') from exc
    try:
        size = stream.seek(0, 2)
        stream.seek(0)
        check_magic(path, stream.read(16))
        stream.seek(len(MAGIC))
        offset = len(MAGIC)
        state.valid_end = offset
        first = True
        while True:
            head = stream.read(9)
            if len(head) < 9:
                state.problem = (
                    f'{path} ends at byte {size} without a summary and footer '
                    f'(the recording was interrupted)'
                    if not head
                    else f'{path} is truncated at byte {size}: a record header at byte '
                    f'{offset} is incomplete'
                )
                return
            opcode = head[0]
            length = int(struct.unpack_from('<Q', head, 1)[0])
            name = _NAMES.get(opcode, f'opcode 0x{opcode:02x}')
            if first and opcode != OP_HEADER:
                state.problem = f'{path} is corrupt: the first record is a {name}, not a Header'
                return
            if opcode not in _NAMES and opcode < 0x80:
                state.problem = f'{path} is corrupt at byte {offset}: unknown record {name}'
                return
            if offset + 9 + length > size:
                state.problem = (
                    f'{path} is truncated at byte {size}: the {name} record at byte {offset} '
                    f'needs {length} bytes, only {size - offset - 9} remain'
                )
                return
            if opcode == OP_CHUNK and chunk_filter is not None:
                chunk_head = stream.read(min(length, 16))
                times = struct.unpack_from('<QQ', chunk_head) if len(chunk_head) == 16 else (0, 0)
                if not chunk_filter(ChunkInfo(offset, int(times[0]), int(times[1]))):
                    stream.seek(offset + 9 + length)
                    offset += 9 + length
                    state.valid_end = offset
                    state.chunks += 1
                    state.skipped_chunks += 1
                    continue
                stream.seek(offset + 9)
            body = _Body(stream.read(length))
            try:
                records = _record(opcode, body, state)
            except RecordError as exc:
                state.problem = f'{path} is corrupt: the {name} record at byte {offset}: {exc}'
                return
            first = False
            offset += 9 + length
            if opcode == OP_FOOTER:
                tail = stream.read(len(MAGIC))
                if tail != MAGIC:
                    state.problem = f'{path} is truncated or corrupt after its footer'
                    return
                state.valid_end = offset + len(MAGIC)
                state.has_footer = True
                return
            state.valid_end = offset
            if opcode == OP_CHUNK:
                state.chunks += 1
            for record in records:
                if isinstance(record, MessageRecord):
                    state.messages += 1
                yield record
    finally:
        stream.close()


def _record(opcode: int, body: _Body, state: ScanState) -> list[Record]:
    if opcode == OP_HEADER:
        state.profile = body.string()
        state.library = body.string()
        return []
    if opcode == OP_SCHEMA:
        schema = parse_schema(body)
        state.schemas[schema.id] = schema
        return [schema]
    if opcode == OP_CHANNEL:
        channel = parse_channel(body)
        state.channels[channel.id] = channel
        return [channel]
    if opcode == OP_MESSAGE:
        return [parse_message(body)]
    if opcode == OP_METADATA:
        return [parse_metadata(body)]
    if opcode == OP_CHUNK:
        body.u64()
        body.u64()
        uncompressed_size = body.u64()
        crc = body.u32()
        compression = body.string()
        data = bytes(body.take(body.u64()))
        raw = decompress_chunk(compression, data, uncompressed_size)
        if crc and zlib.crc32(raw) != crc:
            raise RecordError('its CRC does not match its data')
        return _parse_inner(raw, state)
    return []


@dataclass
class Summary:
    """What a complete file's summary section says."""

    schemas: dict[int, SchemaRecord] = field(default_factory=dict)
    channels: dict[int, ChannelRecord] = field(default_factory=dict)
    message_count: int = 0
    start_time: int = 0
    end_time: int = 0
    chunk_count: int = 0
    channel_counts: dict[int, int] = field(default_factory=dict)
    metadata_offsets: list[tuple[int, int]] = field(default_factory=list)
    has_statistics: bool = False


def read_summary(path: Path) -> Summary | None:
    """Read the summary section through the footer; ``None`` if there is no valid one.

    Raises BagFormatError if the file cannot be opened or is not MCAP.
    """
    try:
        stream: BinaryIO = open(path, 'rb')  # noqa: SIM115 - closed in finally
    except OSError as exc:
        raise BagFormatError(f'cannot open {path}: {exc.strerror or exc}') from exc
    try:
        size = stream.seek(0, 2)
        stream.seek(0)
        check_magic(path, stream.read(16))
        stream.seek(len(MAGIC))
        footer_size = 1 + 8 + 20
        if size < len(MAGIC) * 2 + footer_size:
            return None
        stream.seek(size - len(MAGIC) - footer_size)
        tail = stream.read(footer_size + len(MAGIC))
        if tail[-len(MAGIC):] != MAGIC or tail[0] != OP_FOOTER:
            return None
        summary_start, _offsets, _crc = struct.unpack_from('<QQI', tail, 9)
        footer_at = size - len(MAGIC) - footer_size
        if summary_start == 0 or not len(MAGIC) <= summary_start <= footer_at:
            return None
        stream.seek(summary_start)
        data = stream.read(footer_at - summary_start)
        summary = Summary()
        body = _Body(data)
        try:
            while body.pos < len(body.data):
                opcode = body.take(1)[0]
                inner = _Body(body.take(body.u64()))
                if opcode == OP_SCHEMA:
                    schema = parse_schema(inner)
                    summary.schemas[schema.id] = schema
                elif opcode == OP_CHANNEL:
                    channel = parse_channel(inner)
                    summary.channels[channel.id] = channel
                elif opcode == OP_STATISTICS:
                    summary.has_statistics = True
                    summary.message_count = inner.u64()
                    inner.u16()  # schema count
                    inner.u32()  # channel count
                    inner.u32()  # attachment count
                    inner.u32()  # metadata count
                    summary.chunk_count = inner.u32()
                    summary.start_time = inner.u64()
                    summary.end_time = inner.u64()
                    counts = _Body(inner.take(inner.u32()))
                    while counts.pos < len(counts.data):
                        channel_id = counts.u16()
                        summary.channel_counts[channel_id] = counts.u64()
                elif opcode == OP_METADATA_INDEX:
                    offset = inner.u64()
                    length = inner.u64()
                    summary.metadata_offsets.append((offset, length))
        except RecordError:
            return None
        return summary if summary.has_statistics else None
    finally:
        stream.close()


def read_metadata_at(path: Path, offsets: list[tuple[int, int]]) -> list[MetadataRecord]:
    """Read Metadata records at the (offset, length) pairs of a MetadataIndex."""
    records: list[MetadataRecord] = []
    try:
        with open(path, 'rb') as stream:
            for offset, length in offsets:
                stream.seek(offset)
                raw = stream.read(length)
                if len(raw) != length or raw[0] != OP_METADATA:
                    raise BagFormatError(f'{path}: no Metadata record at byte {offset}')
                records.append(parse_metadata(_Body(memoryview(raw)[9:])))
    except OSError as exc:
        raise BagFormatError(f'cannot read {path}: {exc.strerror or exc}') from exc
    except RecordError as exc:
        raise BagFormatError(f'{path}: corrupt Metadata record: {exc}') from exc
    return records
