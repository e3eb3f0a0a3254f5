"""Writer throughput of the bag core against the raw mcap Writer writing the same bytes.

Run: PYTHONPATH=src/jamming_control .venv/bin/python bench/bench_bag.py
(AMENT_PREFIX_PATH from scripts/env.sh, or the workspace's install/ and .venv are used.)
The raw mcap Writer is the limit: BagWriter adds per-message bookkeeping (split and flush
checks, counts) on top of it. Prints messages/s and MB/s for both and their ratio.
"""

from __future__ import annotations

import os
import shutil
import struct
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from jamming_control.bag.msgdefs import MessageDefinitionSource
from jamming_control.bag.qos import QosProfile
from jamming_control.bag.writer import BagWriter
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000


def prefixes() -> list[Path]:
    env = os.environ.get('AMENT_PREFIX_PATH')
    if env:
        return [Path(entry) for entry in env.split(os.pathsep) if entry]
    return [ROOT / 'install' / 'jamming_interfaces', ROOT / '.venv']


def fluid_pressure(index: int) -> bytes:
    raw = b'vacuum_sensor\x00'
    body = struct.pack('<iII', index, 0, len(raw)) + raw
    body += b'\x00' * (-len(body) % 8)
    return b'\x00\x01\x00\x00' + body + struct.pack('<dd', 101325.0 - index, 0.0)


def blob(size: int) -> bytes:
    payload = os.urandom(size - 8)
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(payload)) + payload


def run_bag(folder: Path, type_name: str, payloads: list[bytes], compression: str) -> float:
    target = folder / 'bag'
    start = time.perf_counter()
    with BagWriter(target, compression=compression,
                   definitions=MessageDefinitionSource(prefixes())) as writer:
        writer.add_topic('/t', type_name, [QosProfile()])
        for index, data in enumerate(payloads):
            writer.write('/t', data, T0 + index * 1000)
    elapsed = time.perf_counter() - start
    shutil.rmtree(target)
    return elapsed


def run_raw(folder: Path, type_name: str, payloads: list[bytes], compression: str) -> float:
    definition = MessageDefinitionSource(prefixes()).definition(type_name)
    kind = {'zstd': CompressionType.ZSTD, 'none': CompressionType.NONE}[compression]
    path = folder / 'raw.mcap'
    start = time.perf_counter()
    with open(path, 'wb') as stream:
        writer = McapWriter(stream, compression=kind)
        writer.start(profile='ros2', library='bench')
        schema = writer.register_schema(type_name, 'ros2msg', definition.text.encode())
        channel = writer.register_channel('/t', 'cdr', schema, {'offered_qos_profiles': ''})
        for index, data in enumerate(payloads):
            writer.add_message(channel, T0 + index * 1000, data, T0 + index * 1000)
        writer.finish()  # type: ignore[no-untyped-call]
        stream.flush()
        os.fsync(stream.fileno())  # BagWriter fsyncs each file it closes: same durability
    elapsed = time.perf_counter() - start
    path.unlink()
    return elapsed


def best(function: Callable[..., float], *args: object, repeats: int = 3) -> float:
    return min(function(*args) for _ in range(repeats))


def main() -> None:
    cases = [
        ('FluidPressure ~56 B', 'sensor_msgs/msg/FluidPressure',
         [fluid_pressure(index) for index in range(100_000)]),
        ('64 KiB blob', 'std_msgs/msg/String', [blob(65536) for _ in range(1_500)]),
    ]
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        print(f'{"case":<22}{"compr.":<7}{"BagWriter msg/s":>17}{"raw mcap msg/s":>16}'
              f'{"MB/s bag":>10}{"MB/s raw":>10}{"ratio":>8}')
        for label, type_name, payloads in cases:
            total = sum(len(data) for data in payloads) / 1e6
            for compression in ('zstd', 'none'):
                bag = best(run_bag, folder, type_name, payloads, compression)
                raw = best(run_raw, folder, type_name, payloads, compression)
                count = len(payloads)
                print(f'{label:<22}{compression:<7}{count / bag:>17,.0f}{count / raw:>16,.0f}'
                      f'{total / bag:>10.1f}{total / raw:>10.1f}{raw / bag:>8.2f}')


if __name__ == '__main__':
    main()
