"""An SLCAN bus that reads the serial port in chunks and waits in ``select``, not in 1 ms polls.

python-can's :class:`can.interfaces.slcan.slcanBus` (4.6) reads its serial port one byte per
``read(1)`` call, and with its default serial timeout of 1 ms a ``recv(timeout=0.05)`` on a
quiet bus is fifty 1 ms waits. The turnbuckle node's CAN reader thread receives two drives'
heartbeats and encoder estimates (hundreds of 20-30 byte lines a second): that byte loop was
20 % of the node's CPU (``docs/performance.md``).

:class:`ChunkedSlcanBus` changes only how lines are read: it waits for the port to become
readable in one ``select`` for the whole remaining timeout, takes every byte waiting in one
``read``, and returns the lines (up to and including their CR, or the BEL of an error reply)
one per call, keeping the rest for the next call. The lines and their parsing are
python-can's own; a line with a non-ASCII byte raises :class:`can.CanOperationError` from the
:class:`UnicodeDecodeError`, as python-can's does (the line is dropped; ``flush`` drops the
rest). A port without a file descriptor (a ``loop://`` URL) falls back to python-can's reader.
"""

from __future__ import annotations

import select
import time
from typing import Any

from can.exceptions import error_check
from can.interfaces.slcan import slcanBus

_TERMINATORS = (b'\r', b'\x07')  # slcanBus._OK, slcanBus._ERROR


class ChunkedSlcanBus(slcanBus):
    """:class:`slcanBus` with a chunked, ``select``-waiting line reader (module docstring)."""

    def _line_from_buffer(self) -> str | None:
        buffer: bytearray = self._buffer
        ends = [i for i in (buffer.find(t) for t in _TERMINATORS) if i >= 0]
        if not ends:
            return None
        end = min(ends) + 1
        line = bytes(buffer[:end])
        del buffer[:end]
        return line.decode()  # UnicodeDecodeError: a garbled line (error_check wraps it)

    def _read(self, timeout: float | None) -> str | None:
        port: Any = self.serialPortOrig
        try:
            fd = port.fileno()
        except (AttributeError, OSError, ValueError):
            return super()._read(timeout)
        deadline = None if timeout is None else time.monotonic() + timeout
        with error_check('Could not read from serial device'):
            while True:
                line = self._line_from_buffer()
                if line is not None:
                    return line
                waiting = port.in_waiting
                if not waiting:
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0.0:
                        return None
                    readable, _w, _x = select.select([fd], [], [], remaining)
                    if not readable:
                        return None
                    waiting = port.in_waiting
                chunk = port.read(max(1, waiting))
                if chunk:
                    self._buffer.extend(chunk)
