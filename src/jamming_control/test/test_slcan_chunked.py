"""ChunkedSlcanBus: python-can's SLCAN lines, read in chunks from a pty (the byte boundary)."""

from __future__ import annotations

import os
import threading
import time
import tty
from collections.abc import Iterator

import can
import pytest
from jamming_control.devices.slcan_chunked import ChunkedSlcanBus


@pytest.fixture
def adapter() -> Iterator[tuple[int, ChunkedSlcanBus]]:
    """(the adapter side of a pty, the bus opened on its other side)."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    bus = ChunkedSlcanBus(channel=os.ttyname(slave), bitrate=250000, sleep_after_open=0)
    time.sleep(0.05)
    os.read(master, 4096)  # the bus's own set-up commands (bitrate, open)
    try:
        yield master, bus
    finally:
        bus.shutdown()
        os.close(master)
        os.close(slave)


def test_two_frames_written_in_one_chunk_come_out_as_two_messages_in_order(
        adapter: tuple[int, ChunkedSlcanBus]) -> None:
    master, bus = adapter
    os.write(master, b't1232AABB\rt7FF10F\r')
    first, second = bus.recv(timeout=1.0), bus.recv(timeout=1.0)
    assert first is not None and second is not None
    assert (first.arbitration_id, bytes(first.data)) == (0x123, b'\xaa\xbb')
    assert (second.arbitration_id, bytes(second.data)) == (0x7FF, b'\x0f')


def test_a_frame_split_across_two_writes_is_assembled(
        adapter: tuple[int, ChunkedSlcanBus]) -> None:
    master, bus = adapter
    os.write(master, b't0014DEAD')
    later = threading.Timer(0.1, lambda: os.write(master, b'BEEF\r'))
    later.start()
    msg = bus.recv(timeout=1.0)
    later.join()
    assert msg is not None
    assert (msg.arbitration_id, bytes(msg.data)) == (0x001, b'\xde\xad\xbe\xef')


def test_a_quiet_bus_waits_the_whole_timeout_without_polling(
        adapter: tuple[int, ChunkedSlcanBus]) -> None:
    _master, bus = adapter
    wall, cpu = time.monotonic(), time.thread_time()
    assert bus.recv(timeout=0.5) is None
    wall, cpu = time.monotonic() - wall, time.thread_time() - cpu
    assert 0.49 <= wall < 0.8
    # python-can's own reader polls the port every 1 ms (about 500 reads here)
    assert cpu < 0.005


def test_a_garbled_line_raises_from_the_decode_error_and_the_next_line_parses(
        adapter: tuple[int, ChunkedSlcanBus]) -> None:
    master, bus = adapter
    os.write(master, b't12\xff1AA\rt3211CC\r')
    with pytest.raises(can.CanOperationError) as raised:
        bus.recv(timeout=1.0)
    assert isinstance(raised.value.__cause__, UnicodeDecodeError)
    msg = bus.recv(timeout=1.0)
    assert msg is not None
    assert (msg.arbitration_id, bytes(msg.data)) == (0x321, b'\xcc')
