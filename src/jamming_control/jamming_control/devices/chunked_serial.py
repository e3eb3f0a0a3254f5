"""A serial port whose ``read_until`` reads in chunks: one ``select`` per wait, not per byte.

pyserial's ``read_until`` calls ``read(1)`` for every byte of a reply, and each ``read(1)`` is a
``select`` and an ``os.read``; a valve-board sweep (relay read-back and four ADC reads, 20-30
bytes each, echo included) at 20 Hz is about 2,500 of them a second. Setting ``timeout`` on an
open pyserial port also re-applies the termios settings (``tcsetattr``), and the transport sets
it before every exchange.

:class:`ChunkedPort` wraps an open port (:class:`~.transport.SerialPort`) and keeps its contract:

- ``read_until(expected)`` waits for input in one ``select`` for the time left, takes every byte
  waiting in one ``os.read`` on the port's descriptor, and returns up to and including
  ``expected``, or what came within ``timeout`` (a result without ``expected`` timed out, as
  pyserial's); a read error, or a readable port with nothing to read (a device gone), raises
  :class:`serial.SerialException` as pyserial's ``read`` does;
- ``write`` hands the bytes to ``os.write`` once; only what the OS did not take at once goes
  through the port's own ``write`` (which waits for room up to its write timeout). A
  transaction is then a write, a select and a read (plus the transport's ``in_waiting``), where
  pyserial's ``write`` adds a select and its ``read`` a select per chunk;
- bytes that came after ``expected`` in the same chunk (a late or unsolicited reply) stay here,
  counted by ``in_waiting`` and dropped by ``reset_input_buffer``, so the transport's stale-byte
  discard sees them exactly as it would have seen them in the OS buffer;
- ``timeout`` is passed on to the port only when it changes.

A port without a file descriptor (a ``loop://`` URL) is read through its own ``read_until``.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable

import serial

from jamming_control.devices.transport import SerialPort, SerialSettings, open_serial

READ_CHUNK = 4096
"""Bytes taken from the OS per read: more than any reply of these devices."""


class ChunkedPort:
    """An open serial port with a chunked ``read_until`` (see the module docstring)."""

    def __init__(self, port: SerialPort) -> None:
        self._port = port
        self._pending = bytearray()  # read from the port, not returned yet
        self._timeout = port.timeout
        try:
            self._fd: int | None = port.fileno()  # type: ignore[attr-defined]
        except (AttributeError, OSError, ValueError):
            self._fd = None

    @property
    def timeout(self) -> float | None:
        return self._timeout

    @timeout.setter
    def timeout(self, value: float | None) -> None:
        if value != self._timeout:
            self._port.timeout = value
            self._timeout = value

    @property
    def in_waiting(self) -> int:
        return len(self._pending) + self._port.in_waiting

    def write(self, data: bytes, /) -> int | None:
        if self._fd is None:
            return self._port.write(data)
        try:
            n = os.write(self._fd, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            raise serial.SerialException(f'write failed: {exc}') from exc
        if n < len(data):  # the output buffer is full: pyserial waits for room (write_timeout)
            self._port.write(bytes(data[n:]))
        return len(data)

    def read(self, size: int = 1, /) -> bytes:
        if self._pending:
            out = bytes(self._pending[:size])
            del self._pending[:size]
            return out
        return self._port.read(size)

    def read_until(self, expected: bytes = b'\n', size: int | None = None, /) -> bytes:
        if self._fd is None:
            return self._port.read_until(expected, size)
        deadline = None if self._timeout is None else time.monotonic() + self._timeout
        start = 0  # where to look for ``expected`` from
        while True:
            end = self._pending.find(expected, start)
            if end >= 0 or (size is not None and len(self._pending) >= size):
                cut = end + len(expected) if end >= 0 else len(self._pending)
                if size is not None:
                    cut = min(cut, size)
                out = bytes(self._pending[:cut])
                del self._pending[:cut]
                return out
            start = max(0, len(self._pending) - len(expected) + 1)
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0.0:
                break
            readable, _w, _x = select.select([self._fd], [], [], remaining)
            if not readable:
                break
            self._pending.extend(self._read_waiting())
        out = bytes(self._pending)
        self._pending.clear()
        return out

    def _read_waiting(self) -> bytes:
        """Everything the OS holds for this port, after ``select`` said it is readable.

        As pyserial's ``read``: an OS error, or readable with nothing to read (the device is
        gone), raises :class:`serial.SerialException`.
        """
        assert self._fd is not None
        try:
            chunk = os.read(self._fd, READ_CHUNK)
        except BlockingIOError:
            return b''  # taken by someone else between select and read: wait again
        except OSError as exc:
            raise serial.SerialException(f'read failed: {exc}') from exc
        if not chunk:
            raise serial.SerialException(
                'device reports readiness to read but returned no data '
                '(device disconnected or multiple access on port?)')
        return chunk

    def reset_input_buffer(self) -> None:
        self._pending.clear()
        self._port.reset_input_buffer()

    def close(self) -> None:
        self._pending.clear()
        self._port.close()


class ChunkedOpener:
    """Opens the configured port wrapped in :class:`ChunkedPort` (a drivers' transport factory)."""

    def __init__(self, settings: SerialSettings,
                 open_port: Callable[[SerialSettings], SerialPort] = open_serial) -> None:
        self.settings = settings
        self._open = open_port

    def __call__(self) -> SerialPort:
        """Open the port. :raises NotConnectedError: it cannot be opened."""
        return ChunkedPort(self._open(self.settings))

    def __repr__(self) -> str:
        return f'ChunkedOpener({self.settings.url!r}, {self.settings.baudrate})'
