"""Recovery of bags whose recorder died (SIGKILL, power loss, disk full) before closing.

Such a file has no summary and no footer and may end inside a record. :func:`recover_bag`
rewrites every such file from all of its complete records (every chunk whose size and CRC
check out, every schema, channel and metadata record), as a valid MCAP file with summary,
indexes and statistics, keeps the damaged original next to it (``<file>.damaged``) and then
regenerates ``metadata.yaml`` for the whole bag, like ``ros2 bag reindex``. Files that are
already complete are left untouched.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from jamming_control.bag import _scan
from jamming_control.bag.qos import load_qos_profiles
from jamming_control.bag.reader import _file_index
from jamming_control.bag.writer import (
    CUSTOM_DATA_RECORD,
    FileStats,
    TopicRecord,
    bag_metadata,
    write_metadata_file,
)
from jamming_control.errors import BagFormatError, BagWriteError


@dataclass(frozen=True)
class FileRecovery:
    """What happened to one file. Times are log times in UNIX ns (0 when no message)."""

    path: Path
    was_complete: bool
    messages: int
    chunks: int
    start_ns: int
    end_ns: int
    problem: str
    damaged_copy: Path | None


@dataclass(frozen=True)
class RecoveryReport:
    """Totals over the bag, per-file details and the metadata.yaml written (if any)."""

    path: Path
    files: tuple[FileRecovery, ...]
    messages: int
    chunks: int
    start_ns: int
    end_ns: int
    metadata_path: Path | None

    @property
    def recovered_files(self) -> list[FileRecovery]:
        """The files that had to be rewritten."""
        return [item for item in self.files if not item.was_complete]


@dataclass
class _TopicAcc:
    topic: str
    type_name: str
    encoding: str
    qos_text: str
    type_hash: str
    count: int = 0


def _rewrite(source: Path, target: Path) -> tuple[_scan.ScanState, FileStats, list[
        tuple[_scan.ChannelRecord, _scan.SchemaRecord | None, int]], dict[str, str]]:
    """Copy every valid record of ``source`` into a new complete file ``target``."""
    state = _scan.ScanState(source)
    stats = FileStats(source.name)
    custom: dict[str, str] = {}
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    counts: dict[int, int] = {}
    try:
        stream = open(target, 'xb')  # noqa: SIM115 - closed below
    except OSError as exc:
        raise BagWriteError(f'cannot create {target}: {exc.strerror or exc}') from exc
    try:
        writer = McapWriter(stream, compression=CompressionType.ZSTD)
        started = False
        for record in _scan.scan(source, state):
            if not started:
                writer.start(profile=state.profile, library=state.library)
                started = True
            if isinstance(record, _scan.SchemaRecord):
                if record.id not in schema_map:
                    schema_map[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data
                    )
            elif isinstance(record, _scan.ChannelRecord):
                if record.id not in channel_map:
                    channel_map[record.id] = writer.register_channel(
                        topic=record.topic,
                        message_encoding=record.message_encoding,
                        schema_id=schema_map.get(record.schema_id, 0),
                        metadata=dict(record.metadata),
                    )
            elif isinstance(record, _scan.MetadataRecord):
                writer.add_metadata(record.name, dict(record.metadata))
                if record.name == CUSTOM_DATA_RECORD and not custom:
                    custom = dict(record.metadata)
            else:
                new_channel = channel_map.get(record.channel_id)
                if new_channel is None:
                    state.problem = (
                        f'{source}: a message refers to undefined channel {record.channel_id}; '
                        f'stopped there'
                    )
                    break
                writer.add_message(
                    channel_id=new_channel,
                    log_time=record.log_time,
                    data=record.data,
                    publish_time=record.publish_time,
                    sequence=record.sequence,
                )
                channel = state.channels[record.channel_id]
                stats.add(channel.topic, record.log_time)
                counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
        if not started:
            writer.start(profile=state.profile, library=state.library)
        writer.finish()  # type: ignore[no-untyped-call]
        stream.flush()
        os.fsync(stream.fileno())
    except OSError as exc:
        raise BagWriteError(f'cannot write {target}: {exc.strerror or exc}') from exc
    finally:
        stream.close()
    channels = [
        (channel, state.schemas.get(channel.schema_id), counts.get(channel_id, 0))
        for channel_id, channel in state.channels.items()
    ]
    return state, stats, channels, custom


def _inspect_complete(path: Path, summary: _scan.Summary) -> tuple[FileStats, list[
        tuple[_scan.ChannelRecord, _scan.SchemaRecord | None, int]], dict[str, str]]:
    stats = FileStats(path.name)
    stats.message_count = summary.message_count
    if summary.message_count:
        stats.start_ns, stats.end_ns = summary.start_time, summary.end_time
    channels = [
        (channel, summary.schemas.get(channel.schema_id), summary.channel_counts.get(cid, 0))
        for cid, channel in summary.channels.items()
    ]
    custom: dict[str, str] = {}
    for record in _scan.read_metadata_at(path, summary.metadata_offsets):
        if record.name == CUSTOM_DATA_RECORD:
            custom = dict(record.metadata)
            break
    return stats, channels, custom


def recover_file(path: Path, keep_damaged: bool = True) -> tuple[FileRecovery, FileStats, list[
        tuple[_scan.ChannelRecord, _scan.SchemaRecord | None, int]], dict[str, str]]:
    """Recover one MCAP file in place (see module doc); returns its report and contents.

    Raises BagFormatError for a file that is not MCAP at all, BagWriteError when the
    recovered copy cannot be written (the original is then untouched).
    """
    summary = _scan.read_summary(path)
    if summary is not None:
        stats, channels, custom = _inspect_complete(path, summary)
        report = FileRecovery(
            path, True, stats.message_count, summary.chunk_count, stats.start_ns, stats.end_ns,
            '', None,
        )
        return report, stats, channels, custom
    temporary = path.with_name(path.name + '.recovering')
    if temporary.exists():
        temporary.unlink()
    try:
        state, stats, channels, custom = _rewrite(path, temporary)
    except BaseException:
        if temporary.exists():
            temporary.unlink()
        raise
    damaged: Path | None = path.with_name(path.name + '.damaged')
    try:
        if keep_damaged and damaged is not None:
            os.replace(path, damaged)
        else:
            damaged = None
        os.replace(temporary, path)
    except OSError as exc:
        raise BagWriteError(f'cannot replace {path} by its recovered copy: {exc}') from exc
    report = FileRecovery(
        path=path,
        was_complete=False,
        messages=stats.message_count,
        chunks=state.chunks,
        start_ns=stats.start_ns,
        end_ns=stats.end_ns,
        problem=state.problem,
        damaged_copy=damaged,
    )
    return report, stats, channels, custom


def recover_bag(path: str | os.PathLike[str], keep_damaged: bool = True) -> RecoveryReport:
    """Recover a bag directory (every ``*.mcap`` in it) or one ``.mcap`` file.

    For a directory, ``metadata.yaml`` is regenerated from the files' contents (topics,
    types, QoS, counts, times, custom_data). Raises BagFormatError when there is nothing to
    recover or a file is not MCAP, BagWriteError when writing fails.
    """
    root = Path(path)
    if not root.exists():
        raise BagFormatError(f'{root} does not exist')
    if root.is_file():
        files = [root]
        directory = None
    else:
        directory = root
        files = sorted(root.glob('*.mcap'), key=_file_index)
        if not files:
            raise BagFormatError(f'{root} holds no .mcap file to recover')
    reports: list[FileRecovery] = []
    all_stats: list[FileStats] = []
    topics: dict[str, _TopicAcc] = {}
    custom_data: dict[str, str] = {}
    for file in files:
        report, stats, channels, custom = recover_file(file, keep_damaged)
        reports.append(report)
        all_stats.append(stats)
        if custom and not custom_data:
            custom_data = custom
        for channel, schema, count in channels:
            acc = topics.setdefault(
                channel.topic,
                _TopicAcc(
                    channel.topic,
                    schema.name if schema is not None else '',
                    channel.message_encoding,
                    channel.metadata.get('offered_qos_profiles', ''),
                    channel.metadata.get('topic_type_hash', ''),
                ),
            )
            acc.count += count
    metadata_path: Path | None = None
    if directory is not None:
        records = [
            TopicRecord(
                name=acc.topic,
                type_name=acc.type_name,
                serialization_format=acc.encoding,
                offered_qos=tuple(load_qos_profiles(acc.qos_text)),
                type_description_hash=acc.type_hash,
                message_count=acc.count,
            )
            for acc in topics.values()
        ]
        information = bag_metadata(all_stats, records, custom_data)
        metadata_path = write_metadata_file(directory, information)
    non_empty = [stats for stats in all_stats if stats.message_count]
    return RecoveryReport(
        path=root,
        files=tuple(reports),
        messages=sum(item.messages for item in reports),
        chunks=sum(item.chunks for item in reports),
        start_ns=min((stats.start_ns for stats in non_empty), default=0),
        end_ns=max((stats.end_ns for stats in non_empty), default=0),
        metadata_path=metadata_path,
    )
