"""Bag tools: ``info`` (text and a JSON-ready dict), ``export`` (CSV per topic) and ``plot``.

Decoding uses mcap-ros2-support's dynamic CDR decoder built from the schema stored in the bag,
so any recorded type decodes without its package installed. Enum names in the plot come from
the constants of the recorded definitions (``MODE_*``, ``VALVE_*``), not from a table here.
"""

from __future__ import annotations

import csv
import datetime as _dt
import os
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap_ros2._dynamic import generate_dynamic

from jamming_control.bag.msgdefs import DELIMITER_LINE, SCHEMA_ENCODING_MSG, parse_constants
from jamming_control.bag.reader import BagMessage, BagReader
from jamming_control.errors import BagFormatError

GRASPER_STATE = 'jamming_interfaces/msg/GrasperState'
LINE_STATE = 'jamming_interfaces/msg/LineState'
CABLE_STATE = 'jamming_interfaces/msg/CableState'
VALVE_BANK_STATE = 'jamming_interfaces/msg/ValveBankState'
FLUID_PRESSURE = 'sensor_msgs/msg/FluidPressure'


# -- info -------------------------------------------------------------------------------------
def info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Describe a bag as a JSON-serializable dict (raises BagFormatError like the reader)."""
    reader = BagReader(path)
    reader.open()
    metadata = reader.bag_metadata or {}
    size = sum(item.path.stat().st_size for item in reader.files)
    return {
        'path': str(reader.path),
        'storage_identifier': 'mcap',
        'ros_distro': metadata.get('ros_distro', ''),
        'complete': reader.complete,
        'problems': reader.problems,
        'size_bytes': size,
        'message_count': reader.message_count,
        'start_ns': reader.start_ns,
        'end_ns': reader.end_ns,
        'duration_s': reader.duration_ns / 1e9,
        'files': [
            {
                'path': item.path.name,
                'complete': item.complete,
                'message_count': item.message_count,
                'chunk_count': item.chunk_count,
                'start_ns': item.start_ns,
                'end_ns': item.end_ns,
            }
            for item in reader.files
        ],
        'topics': [
            {
                'name': topic.name,
                'type': topic.type_name,
                'message_count': topic.message_count,
                'serialization_format': topic.serialization_format,
                'offered_qos_profiles': [qos.to_node() for qos in topic.offered_qos],
                'type_description_hash': topic.type_description_hash,
            }
            for topic in sorted(reader.topics.values(), key=lambda item: item.name)
        ],
        'experiment': reader.experiment,
        'custom_data': reader.custom_data,
    }


def _stamp(ns: int) -> str:
    moment = _dt.datetime.fromtimestamp(ns / 1e9, tz=_dt.timezone.utc)
    return f'{moment.isoformat(timespec="milliseconds")} ({ns / 1e9:.9f})'


def _size(size: int) -> str:
    value = float(size)
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if value < 1024 or unit == 'GiB':
            return f'{value:.1f} {unit}' if unit != 'B' else f'{size} B'
        value /= 1024
    return f'{size} B'


def format_info(description: dict[str, Any]) -> str:
    """Render :func:`info`'s dict as text laid out like ``ros2 bag info``."""
    width = 19
    lines = [
        f'{"Files:":<{width}}' + ', '.join(item['path'] for item in description['files']),
        f'{"Bag size:":<{width}}{_size(description["size_bytes"])}',
        f'{"Storage id:":<{width}}{description["storage_identifier"]}',
        f'{"ROS Distro:":<{width}}{description["ros_distro"] or "unknown"}',
        f'{"Duration:":<{width}}{description["duration_s"]:.9f}s',
        f'{"Start:":<{width}}{_stamp(description["start_ns"])}',
        f'{"End:":<{width}}{_stamp(description["end_ns"])}',
        f'{"Messages:":<{width}}{description["message_count"]}',
    ]
    topics = description['topics']
    for index, topic in enumerate(topics):
        label = 'Topic information:' if index == 0 else ''
        lines.append(
            f'{label:<{width}}Topic: {topic["name"]} | Type: {topic["type"]} | '
            f'Count: {topic["message_count"]} | '
            f'Serialization Format: {topic["serialization_format"]}'
        )
    if not topics:
        lines.append(f'{"Topic information:":<{width}}(none)')
    experiment = description['experiment']
    for key in ('git_revision', 'operator_note', 'start_time'):
        if experiment.get(key):
            lines.append(f'{key.replace("_", " ").capitalize() + ":":<{width}}{experiment[key]}')
    parameter_files = [key.split(':', 1)[1] for key in experiment if key.startswith('parameter_')]
    if parameter_files:
        lines.append(f'{"Parameter files:":<{width}}{", ".join(parameter_files)}')
    status = 'complete' if description['complete'] else 'INCOMPLETE (run recover)'
    lines.append(f'{"Status:":<{width}}{status}')
    lines.extend(f'{"Problem:":<{width}}{problem}' for problem in description['problems'])
    return '\n'.join(lines) + '\n'


# -- decoding ---------------------------------------------------------------------------------
class Decoder:
    """Decodes recorded CDR messages with the bag's own schemas (cached per type)."""

    def __init__(self, reader: BagReader) -> None:
        self._reader = reader
        self._decoders: dict[str, Callable[[bytes], Any]] = {}

    def decode(self, message: BagMessage) -> Any:
        """Return the decoded message object; raises BagFormatError if it does not decode."""
        decoder = self._decoders.get(message.type_name)
        if decoder is None:
            topic = self._reader.topics[message.topic]
            if topic.schema_encoding != SCHEMA_ENCODING_MSG:
                raise BagFormatError(
                    f'topic {topic.name}: schema encoding {topic.schema_encoding!r} cannot be '
                    f'decoded (only {SCHEMA_ENCODING_MSG})'
                )
            try:
                decoders = generate_dynamic(topic.type_name, topic.definition)
            except Exception as exc:
                raise BagFormatError(
                    f'topic {topic.name}: the schema of {topic.type_name} does not parse: {exc}'
                ) from exc
            decoder = decoders[topic.type_name]
            self._decoders[message.type_name] = decoder
        try:
            return decoder(message.data)
        except Exception as exc:
            raise BagFormatError(
                f'a message of {message.topic} at {message.log_time_ns} ns does not decode as '
                f'{message.type_name}: {exc}'
            ) from exc


def _fields(value: Any) -> list[str]:
    slots = getattr(type(value), '__slots__', None)
    if isinstance(slots, list | tuple):
        return [str(name) for name in slots]
    return []


def flatten(value: Any, prefix: str = '') -> Iterator[tuple[str, Any]]:
    """Yield ``(column, value)`` for every scalar leaf of a decoded message.

    Nested fields are joined by ``.``, array elements are ``name[i]``; bools become 0/1,
    bytes one column per byte; strings stay strings.
    """
    names = _fields(value)
    if names:
        for name in names:
            yield from flatten(getattr(value, name), f'{prefix}.{name}' if prefix else name)
    elif isinstance(value, bytes | bytearray):
        for index, byte in enumerate(value):
            yield f'{prefix}[{index}]', byte
    elif isinstance(value, list | tuple):
        for index, item in enumerate(value):
            yield from flatten(item, f'{prefix}[{index}]')
    elif isinstance(value, bool):
        yield prefix, int(value)
    else:
        yield prefix, value


def _file_name(topic: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', topic.strip('/')) or 'root'


def export_csv(
    path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
) -> dict[str, Path]:
    """Write one CSV per topic into ``out_dir``; returns topic -> file.

    Columns: ``log_time_ns``, ``publish_time_ns``, ``time_s`` (since the bag's first message)
    and every flattened field (union over the topic's messages, in order of first
    appearance; empty where a message lacks it). Raises BagFormatError / BagUsageError like
    the reader.
    """
    reader = BagReader(path)
    reader.open()
    chosen = sorted(reader.topics) if topics is None else list(topics)
    decoder = Decoder(reader)
    rows: dict[str, list[dict[str, Any]]] = {topic: [] for topic in chosen}
    columns: dict[str, dict[str, None]] = {topic: {} for topic in chosen}
    start = reader.start_ns
    for message in reader.messages(topics=chosen):
        row: dict[str, Any] = {
            'log_time_ns': message.log_time_ns,
            'publish_time_ns': message.publish_time_ns,
            'time_s': f'{(message.log_time_ns - start) / 1e9:.9f}',
        }
        for column, value in flatten(decoder.decode(message)):
            row[column] = value
            columns[message.topic].setdefault(column, None)
        rows[message.topic].append(row)
    target = Path(out_dir)
    target.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for topic in chosen:
        file = target / f'{_file_name(topic)}.csv'
        header = ['log_time_ns', 'publish_time_ns', 'time_s', *columns[topic]]
        with open(file, 'w', newline='', encoding='utf-8') as stream:
            writer = csv.DictWriter(stream, fieldnames=header, restval='')
            writer.writeheader()
            writer.writerows(rows[topic])
        written[topic] = file
    return written


# -- plot -------------------------------------------------------------------------------------
def definition_constants(definition: str) -> dict[str, dict[str, int | float | str]]:
    """Return the constants of every part of a complete definition.

    Keys: ``''`` for the top level, else the dependency name as written after ``MSG:``
    (``jamming_interfaces/LineState``).
    """
    parts = definition.split(f'\n{DELIMITER_LINE}\n')
    result = {'': parse_constants(parts[0])}
    for part in parts[1:]:
        head, _, body = part.partition('\n')
        if head.startswith('MSG: '):
            result[head[5:].strip()] = parse_constants(body)
    return result


def _names(constants: dict[str, int | float | str], prefix: str) -> dict[int, str]:
    return {
        int(value): name[len(prefix):]
        for name, value in constants.items()
        if name.startswith(prefix) and isinstance(value, int)
    }


@dataclass
class _Series:
    times: list[float] = field(default_factory=list)
    values: list[float] = field(default_factory=list)

    def add(self, time_s: float, value: float) -> None:
        self.times.append(time_s)
        self.values.append(value)


@dataclass
class PlotData:
    """What :func:`plot` draws, extracted from a bag (times in s since the bag start)."""

    pressures_kpa: dict[str, _Series] = field(default_factory=dict)
    tensions_n: dict[str, _Series] = field(default_factory=dict)
    valves: dict[str, _Series] = field(default_factory=dict)
    modes: _Series = field(default_factory=_Series)
    phases: list[tuple[float, float, str]] = field(default_factory=list)
    mode_names: dict[int, str] = field(default_factory=dict)
    valve_names: dict[int, str] = field(default_factory=dict)


def _series(table: dict[str, _Series], key: str) -> _Series:
    return table.setdefault(key, _Series())


def collect_plot_data(reader: BagReader) -> PlotData:
    """Extract pressures, tensions, valve states, modes and behaviour phases by message type."""
    data = PlotData()
    by_type: dict[str, list[str]] = {}
    for topic in reader.topics.values():
        by_type.setdefault(topic.type_name, []).append(topic.name)
    for type_name in (GRASPER_STATE, LINE_STATE):
        for topic_name in by_type.get(type_name, []):
            constants = definition_constants(reader.topics[topic_name].definition)
            line_part = constants[''] if type_name == LINE_STATE else constants.get(
                'jamming_interfaces/LineState', {}
            )
            data.valve_names.update(_names(line_part, 'VALVE_'))
            if type_name == GRASPER_STATE:
                data.mode_names.update(_names(constants[''], 'MODE_'))
    wanted = [
        name for type_name in (GRASPER_STATE, LINE_STATE, CABLE_STATE, VALVE_BANK_STATE,
                               FLUID_PRESSURE)
        for name in by_type.get(type_name, [])
    ]
    if not wanted:
        return data
    # What each source contributes, best first: the mode manager's GrasperState has every
    # line's chamber pressure and valve state; the valve board's read-back is the truth for
    # valves; a regulator's LineState has its setpoint; FluidPressure only when nothing else.
    have_grasper = bool(by_type.get(GRASPER_STATE))
    have_lines = bool(by_type.get(LINE_STATE))
    have_cables = bool(by_type.get(CABLE_STATE))
    have_bank = bool(by_type.get(VALVE_BANK_STATE))
    decoder = Decoder(reader)
    start = reader.start_ns
    phase_start: float | None = None
    phase_label = ''
    last_time = 0.0
    for message in reader.messages(topics=wanted):
        value = decoder.decode(message)
        now = (message.log_time_ns - start) / 1e9
        last_time = now
        if message.type_name == GRASPER_STATE:
            data.modes.add(now, float(value.mode))
            label = (
                f'{value.active_behaviour}:{value.phase}' if value.active_behaviour else ''
            )
            if label != phase_label:
                if phase_label and phase_start is not None:
                    data.phases.append((phase_start, now, phase_label))
                phase_start, phase_label = now, label
            for line in value.lines:
                if line.valid:
                    _series(data.pressures_kpa, f'{line.name}').add(now, line.measured_pa / 1e3)
                if not have_bank:
                    _series(data.valves, line.name).add(now, float(line.valve_state))
            if not have_cables:
                for finger in value.fingers:
                    _series(data.tensions_n, finger.name).add(now, finger.cable_tension_n)
        elif message.type_name == LINE_STATE:
            _series(data.pressures_kpa, f'{value.name} setpoint').add(now, value.setpoint_pa / 1e3)
            if not have_grasper:
                _series(data.pressures_kpa, f'{value.name} measured').add(
                    now, value.measured_pa / 1e3)
                if not have_bank:
                    _series(data.valves, value.name).add(now, float(value.valve_state))
        elif message.type_name == CABLE_STATE:
            _series(data.tensions_n, value.finger).add(now, value.cable_tension_n)
            _series(data.tensions_n, f'{value.finger} target').add(now, value.target_tension_n)
        elif message.type_name == VALVE_BANK_STATE:
            for line in value.lines:
                _series(data.valves, line.line).add(now, float(line.state))
        elif message.type_name == FLUID_PRESSURE and not (have_grasper or have_lines):
            _series(data.pressures_kpa, f'{message.topic} (absolute)').add(
                now, value.fluid_pressure / 1e3
            )
    if phase_label and phase_start is not None:
        data.phases.append((phase_start, last_time, phase_label))
    return data


def plot(
    path: str | os.PathLike[str],
    out_png: str | os.PathLike[str],
    title: str | None = None,
) -> Path:
    """Draw a bag's pressures, tensions, valve states and modes over time into a PNG.

    Pressures in kPa, cable tensions in N, valve states and modes as named steps; behaviour
    phases (GrasperState active_behaviour:phase) shaded and labelled. Uses matplotlib's Agg
    backend. Returns the file.

    Raises BagFormatError like the reader, or when the bag holds none of the plotted types.
    """
    import matplotlib  # noqa: PLC0415 - only the plot needs matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    reader = BagReader(path)
    reader.open()
    data = collect_plot_data(reader)
    if not (data.pressures_kpa or data.tensions_n or data.valves or data.modes.times):
        raise BagFormatError(
            f'{reader.path} holds no GrasperState, LineState, CableState, ValveBankState or '
            f'FluidPressure topic to plot'
        )
    figure, axes = plt.subplots(4, 1, sharex=True, figsize=(11, 9), constrained_layout=True)
    pressure_axis, tension_axis, valve_axis, mode_axis = axes
    for label, series in sorted(data.pressures_kpa.items()):
        style = '--' if label.endswith('setpoint') else '-'
        pressure_axis.plot(series.times, series.values, style, label=label, linewidth=1.2)
    pressure_axis.set_ylabel('pressure (kPa)\ngauge unless absolute')
    for label, series in sorted(data.tensions_n.items()):
        style = '--' if label.endswith('target') else '-'
        tension_axis.plot(series.times, series.values, style, label=label, linewidth=1.2)
    tension_axis.set_ylabel('cable tension (N)')
    for label, series in sorted(data.valves.items()):
        valve_axis.step(series.times, series.values, where='post', label=label)
    if data.valve_names:
        valve_axis.set_yticks(sorted(data.valve_names), [
            data.valve_names[key] for key in sorted(data.valve_names)
        ])
    valve_axis.set_ylabel('valve state')
    if data.modes.times:
        mode_axis.step(data.modes.times, data.modes.values, where='post', color='k')
        seen = sorted({int(value) for value in data.modes.values})
        mode_axis.set_yticks(seen, [data.mode_names.get(value, str(value)) for value in seen])
    mode_axis.set_ylabel('mode')
    mode_axis.set_xlabel('time since bag start (s)')
    colours = ('#fde2b8', '#c9e4f6')
    for index, (begin, end, label) in enumerate(data.phases):
        for axis in axes:
            axis.axvspan(begin, max(end, begin + 1e-9), color=colours[index % 2], alpha=0.5,
                         linewidth=0)
        mode_axis.text(
            (begin + end) / 2, 1.02, label, transform=mode_axis.get_xaxis_transform(),
            ha='center', va='bottom', fontsize=7,
            rotation=0 if end - begin > 0.08 * max(reader.duration_ns / 1e9, 1e-9) else 90,
        )
    for axis in axes:
        if axis.get_legend_handles_labels()[0]:
            axis.legend(loc='upper right', fontsize=7, ncol=2)
        axis.grid(True, alpha=0.3)
    figure.suptitle(title or f'{reader.path.name}: {reader.duration_ns / 1e9:.1f} s')
    target = Path(out_png)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=110)
    plt.close(figure)
    return target

