"""PtyServer: pacing to a baud rate and the unplug / replug / silence / garbage faults."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import pytest
import serial
from jamming_sim.emulators.numato import NumatoEmulator
from jamming_sim.emulators.pty_server import PtyServer
from jamming_sim.errors import EmulatorError


def test_unplug_removes_the_link_and_replug_makes_a_new_pty(tmp_path: Path) -> None:
    link = tmp_path / 'board'
    with PtyServer(NumatoEmulator(), link=str(link)) as server:
        first = os.readlink(link)
        with serial.Serial(str(link), timeout=0.5) as port:
            port.write(b'ver\r')
            assert port.read_until(b'>') == b'ver\r\n\r00000008\n\r>'
            server.unplug()
            assert not link.exists()
            with pytest.raises(serial.SerialException):
                port.write(b'ver\r')
                port.read_until(b'>')
        server.replug()
        assert link.is_symlink() and os.readlink(link) == server.slave_name
        assert server.plugged and first
        with serial.Serial(str(link), timeout=0.5) as port:
            port.write(b'ver\r')
            assert port.read_until(b'>').endswith(b'00000008\n\r>')
    assert not link.exists()


def test_output_is_paced_to_the_configured_baud() -> None:
    with PtyServer(NumatoEmulator(), baud=9600) as server, serial.Serial(
            server.path, timeout=2.0) as port:
        start = time.monotonic()
        port.write(b'relay readall\r')  # 14 bytes in, 14 + 7 bytes back
        assert port.read_until(b'>') == b'relay readall\r\n\r00\n\r>'
        elapsed = time.monotonic() - start
    assert elapsed >= (14 + 14 + 7) * 10 / 9600 * 0.9  # 36 ms of line time at 9600 baud


def test_a_silent_device_answers_nothing_and_garbage_can_be_injected() -> None:
    with PtyServer(NumatoEmulator()) as server, serial.Serial(server.path, timeout=0.2) as port:
        server.set_silent(True)
        port.write(b'ver\r')
        assert port.read_until(b'>') == b''
        server.inject(b'\x00\xffnoise')
        assert port.read(7) == b'\x00\xffnoise'
        server.set_silent(False)
        server.replace_next_reply(b'garbled>')
        port.write(b'ver\r')
        assert port.read_until(b'>') == b'garbled>'


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(EmulatorError, match='baud must be positive, got 0'):
        PtyServer(NumatoEmulator(), baud=0)


class Chatty:
    """A device that emits ``per_tick`` numbered 22-byte lines every tick."""

    def __init__(self, per_tick: int) -> None:
        self.per_tick = per_tick
        self.sent = 0

    def receive(self, data: bytes, now: float) -> bytes:
        return b''

    def tick(self, now: float) -> bytes:
        out = b''.join(b't%03X8%016X\r' % (self.sent + i & 0x7FF, self.sent + i)
                       for i in range(self.per_tick))
        self.sent += self.per_tick
        return out

    def reset_link(self) -> None:
        pass


def test_a_client_that_stops_reading_loses_whole_lines_never_part_of_one() -> None:
    device = Chatty(per_tick=50)
    with PtyServer(device, tick_s=0.002, backlog_bytes=8192) as server:
        with serial.Serial(server.path, timeout=0.2) as port:
            time.sleep(1.0)  # not reading: the pty fills, then the backlog, then lines drop
            received = bytearray()
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                received += port.read(65536)
        dropped_lines, dropped_bytes = server.pieces_dropped, server.bytes_dropped
    lines = bytes(received).split(b'\r')
    lines.pop()  # after the last CR: the line being written when reading stopped, or b''
    assert len(lines) > 1000
    assert all(len(line) == 21 and line.startswith(b't') for line in lines), [
        line for line in lines if len(line) != 21][:3]
    assert dropped_lines > 0 and dropped_bytes == 22 * dropped_lines
    # what arrived is in order, the gaps are whole lines
    numbers = [int(line[5:], 16) for line in lines]
    assert numbers == sorted(numbers)


class Scheduled:
    """A device that emits ``b'due\\r'`` once, at a time it announces (``next_due``)."""

    def __init__(self, due: float) -> None:
        self.due = due
        self.ticks: list[float] = []

    def receive(self, data: bytes, now: float) -> bytes:
        return b'ok\r'

    def tick(self, now: float) -> bytes:
        self.ticks.append(now)
        if now >= self.due:
            self.due = math.inf
            return b'due\r'
        return b''

    def next_due(self) -> float:
        return self.due

    def set_waker(self, waker: object) -> None:
        pass

    def reset_link(self) -> None:
        pass


def test_a_scheduled_device_is_ticked_when_it_is_due_and_not_in_between() -> None:
    device = Scheduled(time.monotonic() + 0.3)
    with PtyServer(device, tick_s=0.001) as server, serial.Serial(
            server.path, timeout=1.0) as port:
        start = time.monotonic()
        assert port.read_until(b'\r') == b'due\r'
        late = time.monotonic() - start
        port.write(b'x\r')
        assert port.read_until(b'\r') == b'ok\r'
        time.sleep(0.2)
    assert 0.25 <= late < 0.6
    # a plain device would have been ticked every 1 ms (about 500 times); this one when due,
    # and at most once after each input
    assert 1 <= len(device.ticks) <= 3
