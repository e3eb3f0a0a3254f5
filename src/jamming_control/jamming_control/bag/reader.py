"""Reading core: topics, counts, time range, metadata and messages of a bag or one MCAP file.

Messages come in file order (files in bag order), as rosbag2_storage_mcap's default
``FileOrder`` read; the recorder writes in receive order, which is log-time order. A file
without a summary (an interrupted recording) is read up to its last valid record; the reason
it ends is in :attr:`BagReader.problems`. A foreign, empty or unreadable file raises
:class:`~jamming_control.errors.BagFormatError` naming the problem.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from jamming_control.bag import _scan
from jamming_control.bag.qos import QosProfile, load_qos_profiles
from jamming_control.bag.writer import (
    CUSTOM_DATA_RECORD,
    EXPERIMENT_RECORD,
    METADATA_FILENAME,
    STORAGE_IDENTIFIER,
)
from jamming_control.errors import BagFormatError, BagUsageError


@dataclass(frozen=True)
class TopicInfo:
    """A topic of the bag: type, count, recorded QoS and the schema text."""

    name: str
    type_name: str
    message_count: int
    serialization_format: str
    offered_qos: tuple[QosProfile, ...]
    type_description_hash: str
    schema_encoding: str
    definition: str


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: CDR bytes and its log (receive) and publish times in UNIX ns."""

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    sequence: int


@dataclass(frozen=True)
class FileInfo:
    """One MCAP file of the bag; ``complete`` means it has a valid summary and footer."""

    path: Path
    complete: bool
    message_count: int
    chunk_count: int
    start_ns: int
    end_ns: int
    problem: str


def _file_index(path: Path) -> tuple[int, str]:
    match = re.search(r'_(\d+)\.mcap$', path.name)
    return (int(match.group(1)) if match else -1, path.name)


def load_metadata_yaml(path: Path) -> dict[str, Any]:
    """Parse ``metadata.yaml`` and return its ``rosbag2_bagfile_information`` map.

    Raises BagFormatError when it is not valid YAML, lacks the rosbag2 layout or names a
    storage other than mcap.
    """
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise BagFormatError(f'cannot read {path}: {exc.strerror or exc}') from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise BagFormatError(f'{path} is not valid YAML: {exc}') from exc
    if not isinstance(document, dict) or not isinstance(
        document.get('rosbag2_bagfile_information'), dict
    ):
        raise BagFormatError(f'{path} has no rosbag2_bagfile_information map')
    information: dict[str, Any] = document['rosbag2_bagfile_information']
    storage = information.get('storage_identifier')
    if storage != STORAGE_IDENTIFIER:
        raise BagFormatError(
            f'{path} describes a {storage!r} bag; only {STORAGE_IDENTIFIER!r} bags are read'
        )
    paths = information.get('relative_file_paths')
    if not isinstance(paths, list) or not all(isinstance(item, str) for item in paths):
        raise BagFormatError(f'{path}: relative_file_paths is not a list of file names')
    return information


class BagReader:
    """Reads a bag directory or a single ``.mcap`` file. Not thread-safe.

    The constructor does no I/O; :meth:`open` reads the summaries (or scans files that have
    none) and raises BagFormatError for a missing, foreign or unreadable bag.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self._path = Path(path)
        self._opened = False
        self._files: list[FileInfo] = []
        self._topics: dict[str, TopicInfo] = {}
        self._records: list[tuple[Path, str, dict[str, str]]] = []
        self._bag_metadata: dict[str, Any] | None = None

    # -- opening ----------------------------------------------------------------------------
    def _resolve(self) -> list[Path]:
        path = self._path
        if not path.exists():
            raise BagFormatError(f'{path} does not exist')
        if path.is_file():
            return [path]
        metadata_path = path / METADATA_FILENAME
        if metadata_path.is_file():
            self._bag_metadata = load_metadata_yaml(metadata_path)
            files = [path / name for name in self._bag_metadata['relative_file_paths']]
            missing = [str(file) for file in files if not file.is_file()]
            if missing:
                raise BagFormatError(
                    f'{metadata_path} lists files that are missing: {", ".join(missing)}'
                )
            if files:
                return files
        files = sorted(path.glob('*.mcap'), key=_file_index)
        if not files:
            raise BagFormatError(f'{path} holds no {METADATA_FILENAME} and no .mcap file')
        return files

    def open(self) -> None:
        """Read what the bag holds (idempotent)."""
        if self._opened:
            return
        topics: dict[str, dict[str, Any]] = {}
        for file in self._resolve():
            summary = _scan.read_summary(file)
            if summary is not None:
                info, channels, counts = self._from_summary(file, summary)
            else:
                info, channels, counts = self._from_scan(file)
            self._files.append(info)
            schemas_by_channel = channels
            for channel_id, (channel, schema) in schemas_by_channel.items():
                entry = topics.setdefault(
                    channel.topic,
                    {'channel': channel, 'schema': schema, 'count': 0},
                )
                known = entry['schema']
                if known is not None and schema is not None and known.name != schema.name:
                    raise BagFormatError(
                        f'{file}: topic {channel.topic} has type {schema.name}, '
                        f'earlier files have {known.name}'
                    )
                entry['count'] += counts.get(channel_id, 0)
        for name, entry in topics.items():
            channel = entry['channel']
            schema = entry['schema']
            try:
                qos = tuple(load_qos_profiles(channel.metadata.get('offered_qos_profiles', '')))
            except BagFormatError as exc:
                raise BagFormatError(f'topic {name}: {exc}') from exc
            self._topics[name] = TopicInfo(
                name=name,
                type_name=schema.name if schema is not None else '',
                message_count=entry['count'],
                serialization_format=channel.message_encoding,
                offered_qos=qos,
                type_description_hash=channel.metadata.get('topic_type_hash', ''),
                schema_encoding=schema.encoding if schema is not None else '',
                definition=(
                    schema.data.decode('utf-8', errors='replace') if schema is not None else ''
                ),
            )
        self._opened = True

    def _from_summary(
        self, file: Path, summary: _scan.Summary
    ) -> tuple[FileInfo, dict[int, tuple[Any, Any]], dict[int, int]]:
        channels = {
            channel_id: (channel, summary.schemas.get(channel.schema_id))
            for channel_id, channel in summary.channels.items()
        }
        for record in _scan.read_metadata_at(file, summary.metadata_offsets):
            self._records.append((file, record.name, record.metadata))
        empty = summary.message_count == 0
        info = FileInfo(
            path=file,
            complete=True,
            message_count=summary.message_count,
            chunk_count=summary.chunk_count,
            start_ns=0 if empty else summary.start_time,
            end_ns=0 if empty else summary.end_time,
            problem='',
        )
        return info, channels, dict(summary.channel_counts)

    def _from_scan(
        self, file: Path
    ) -> tuple[FileInfo, dict[int, tuple[Any, Any]], dict[int, int]]:
        state = _scan.ScanState(file)
        counts: dict[int, int] = {}
        start: int | None = None
        end = 0
        for record in _scan.scan(file, state):
            if isinstance(record, _scan.MessageRecord):
                counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                start = record.log_time if start is None else min(start, record.log_time)
                end = max(end, record.log_time)
            elif isinstance(record, _scan.MetadataRecord):
                self._records.append((file, record.name, record.metadata))
        channels = {
            channel_id: (channel, state.schemas.get(channel.schema_id))
            for channel_id, channel in state.channels.items()
        }
        problem = state.problem
        if state.has_footer and not problem:
            problem = f'{file} has a footer but no usable summary; it was read by scanning'
        info = FileInfo(
            path=file,
            complete=False,
            message_count=state.messages,
            chunk_count=state.chunks,
            start_ns=start or 0,
            end_ns=end,
            problem=problem,
        )
        return info, channels, counts

    def __enter__(self) -> BagReader:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Nothing stays open between calls; present for symmetry with the writer."""

    def _require_open(self) -> None:
        if not self._opened:
            raise BagUsageError(f'bag {self._path} is not open; call open() first')

    # -- what the bag holds -----------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The bag directory or file given."""
        return self._path

    @property
    def files(self) -> list[FileInfo]:
        """The MCAP files in bag order."""
        self._require_open()
        return list(self._files)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics by name."""
        self._require_open()
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        """Messages readable from the bag (every file, up to where each is valid)."""
        self._require_open()
        return sum(info.message_count for info in self._files)

    @property
    def start_ns(self) -> int:
        """Earliest log time in UNIX ns (0 for an empty bag)."""
        self._require_open()
        starts = [info.start_ns for info in self._files if info.message_count]
        return min(starts, default=0)

    @property
    def end_ns(self) -> int:
        """Latest log time in UNIX ns (0 for an empty bag)."""
        self._require_open()
        return max((info.end_ns for info in self._files if info.message_count), default=0)

    @property
    def duration_ns(self) -> int:
        """``end_ns - start_ns``."""
        return self.end_ns - self.start_ns

    @property
    def complete(self) -> bool:
        """True when every file has a valid summary and footer."""
        self._require_open()
        return all(info.complete for info in self._files)

    @property
    def problems(self) -> list[str]:
        """Why files end early (empty for a cleanly closed bag)."""
        self._require_open()
        return [info.problem for info in self._files if info.problem]

    @property
    def bag_metadata(self) -> dict[str, Any] | None:
        """The ``rosbag2_bagfile_information`` map of metadata.yaml, if the bag has one."""
        self._require_open()
        return self._bag_metadata

    @property
    def metadata_records(self) -> list[tuple[Path, str, dict[str, str]]]:
        """Every MCAP Metadata record: (file, name, key/value map)."""
        self._require_open()
        return list(self._records)

    @property
    def experiment(self) -> dict[str, str]:
        """The first file's ``jamming_experiment`` record (empty if none)."""
        return self._first_record(EXPERIMENT_RECORD)

    @property
    def custom_data(self) -> dict[str, str]:
        """The bag's custom_data (metadata.yaml, else the files' own record)."""
        self._require_open()
        if self._bag_metadata is not None and isinstance(
            self._bag_metadata.get('custom_data'), dict
        ):
            return {str(k): str(v) for k, v in self._bag_metadata['custom_data'].items()}
        return self._first_record(CUSTOM_DATA_RECORD)

    def _first_record(self, name: str) -> dict[str, str]:
        self._require_open()
        for _file, record_name, data in self._records:
            if record_name == name:
                return dict(data)
        return {}

    # -- messages ---------------------------------------------------------------------------
    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Yield messages in file order, filtered by topic and log time.

        Only ``topics`` (``None`` = all) and log times in ``[start_ns, end_ns)`` are yielded.
        Raises BagUsageError for a topic the bag does not hold.

        Each call re-reads the files (generators are independent); a file that became
        unreadable since :meth:`open` ends the iteration with BagFormatError.
        """
        self._require_open()
        wanted: set[str] | None = None
        if topics is not None:
            wanted = set(topics)
            unknown = sorted(wanted - set(self._topics))
            if unknown:
                raise BagUsageError(
                    f'bag {self._path} has no topic {", ".join(unknown)}; '
                    f'it has {", ".join(sorted(self._topics)) or "none"}'
                )
        low = 0 if start_ns is None else start_ns
        high = None if end_ns is None else end_ns

        def chunk_filter(chunk: _scan.ChunkInfo) -> bool:
            if chunk.message_end_time < low:
                return False
            return high is None or chunk.message_start_time < high

        for info in self._files:
            if info.message_count == 0:
                continue
            if info.end_ns < low or (high is not None and info.start_ns >= high):
                continue
            state = _scan.ScanState(info.path)
            for record in _scan.scan(info.path, state, chunk_filter):
                if not isinstance(record, _scan.MessageRecord):
                    continue
                if record.log_time < low or (high is not None and record.log_time >= high):
                    continue
                channel = state.channels.get(record.channel_id)
                if channel is None:
                    raise BagFormatError(
                        f'{info.path}: a message refers to channel {record.channel_id}, '
                        f'which the file never defines'
                    )
                if wanted is not None and channel.topic not in wanted:
                    continue
                yield BagMessage(
                    topic=channel.topic,
                    type_name=self._topics[channel.topic].type_name,
                    data=record.data,
                    log_time_ns=record.log_time,
                    publish_time_ns=record.publish_time,
                    sequence=record.sequence,
                )
