"""ChunkedPort: pyserial's read_until contract, read in chunks from a pty (the byte boundary)."""

from __future__ import annotations

import os
import threading
import time
import tty
from collections.abc import Iterator

import pytest
from jamming_control.devices.chunked_serial import ChunkedOpener, ChunkedPort
from jamming_control.devices.transport import SerialSettings


@pytest.fixture
def device() -> Iterator[tuple[int, ChunkedPort]]:
    """(the device side of a pty, the chunked port opened on its other side)."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    port = ChunkedOpener(SerialSettings(os.ttyname(slave), 115200, 0.3))()
    assert isinstance(port, ChunkedPort)
    try:
        yield master, port
    finally:
        port.close()
        os.close(master)
        os.close(slave)


def test_a_reply_split_across_writes_is_returned_up_to_and_with_its_terminator(
        device: tuple[int, ChunkedPort]) -> None:
    master, port = device
    os.write(master, b'adc read 2\n\r')
    later = threading.Timer(0.05, lambda: os.write(master, b'512\n\r>'))
    later.start()
    assert port.read_until(b'>') == b'adc read 2\n\r512\n\r>'
    later.join()


def test_bytes_after_the_terminator_stay_waiting_until_the_input_is_reset(
        device: tuple[int, ChunkedPort]) -> None:
    master, port = device
    os.write(master, b'ok>late')
    time.sleep(0.05)
    assert port.read_until(b'>') == b'ok>'
    assert port.in_waiting == 4  # b'late': the transport counts and discards it as stale
    port.reset_input_buffer()
    assert port.in_waiting == 0
    os.write(master, b'next>')
    assert port.read_until(b'>') == b'next>'


def test_a_reply_without_its_terminator_returns_what_came_after_the_timeout(
        device: tuple[int, ChunkedPort]) -> None:
    master, port = device
    os.write(master, b'trunc')
    wall = time.monotonic()
    assert port.read_until(b'>') == b'trunc'
    assert 0.29 <= time.monotonic() - wall < 0.6


def test_waiting_for_a_silent_device_does_not_poll(device: tuple[int, ChunkedPort]) -> None:
    _master, port = device
    port.timeout = 0.5
    cpu = time.thread_time()
    assert port.read_until(b'>') == b''
    assert time.thread_time() - cpu < 0.005


def test_a_size_limit_returns_that_many_bytes_and_keeps_the_rest(
        device: tuple[int, ChunkedPort]) -> None:
    master, port = device
    os.write(master, b'abcdef')
    time.sleep(0.05)
    assert port.read_until(b'>', 4) == b'abcd'
    assert port.read(10) == b'ef'


@pytest.mark.parametrize('chunks', [
    [b'relay readall\n\r0004\n\r>'],
    [b'adc read 1\n\r', b'1023\n\r>', b'tail'],
    [b'ver\n\r000', b'00008\n\r>>'],
    [b'no terminator'],
])
def test_reads_return_what_pyserial_returns_for_the_same_bytes(chunks: list[bytes]) -> None:
    import serial  # the reference: pyserial's own read_until on its own port

    got = []
    for make in (lambda path: ChunkedOpener(SerialSettings(path, 115200, 0.2))(),
                 lambda path: serial.Serial(path, 115200, timeout=0.2)):
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        port = make(os.ttyname(slave))
        try:
            for chunk in chunks:
                os.write(master, chunk)
                time.sleep(0.02)
            got.append([port.read_until(b'>'), port.read_until(b'>')])
        finally:
            port.close()
            os.close(master)
            os.close(slave)
    assert got[0] == got[1]


def test_a_write_the_os_cannot_take_at_once_still_arrives_whole_and_in_order(
        device: tuple[int, ChunkedPort]) -> None:
    master, port = device
    data = bytes(range(256)) * 800  # 200 KiB: far more than a pty buffers
    got = bytearray()

    def drain() -> None:
        while len(got) < len(data):
            got.extend(os.read(master, 65536))

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    assert port.write(data) == len(data)
    reader.join(timeout=5.0)
    assert bytes(got) == data


def test_a_device_that_vanishes_mid_read_raises_what_pyserial_raises() -> None:
    import serial  # the reference: pyserial's own port in the same situation

    messages = []
    for make in (lambda path: ChunkedOpener(SerialSettings(path, 115200, 0.5))(),
                 lambda path: serial.Serial(path, 115200, timeout=0.5)):
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        port = make(os.ttyname(slave))
        try:
            os.close(slave)  # only the port's descriptor is left on the slave side
            threading.Timer(0.05, lambda m=master: os.close(m)).start()  # unplugged
            with pytest.raises(serial.SerialException) as raised:
                port.read_until(b'>')
            messages.append(str(raised.value))
        finally:
            port.close()
    assert messages[0] == messages[1]
