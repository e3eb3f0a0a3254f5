r"""An SLCAN (Lawicel-style serial CAN) adapter emulator bridging a pty to an ODrive emulator.

Serve :class:`SlcanAdapter` with :class:`~jamming_sim.emulators.pty_server.PtyServer` and a
process opens it with python-can: ``can.Bus(interface="slcan", channel=path, bitrate=250000,
sleep_after_open=0)``. Commands: ``S0``-``S8`` (bitrate, only while closed), ``O`` open,
``L`` listen-only, ``C`` close, ``V`` version, ``N`` serial, ``F`` status, ``t``/``T``/``r``/``R``
transmit. Replies CR for OK and BEL for errors (Lawicel); a transmitted frame is acknowledged
with ``z\\r`` (``Z\\r`` extended) when ``acknowledge`` is set (python-can ignores both). While
open, frames from the emulated bus are sent as ``tIIILDD..\\r``. Thread-safety: internal lock.
"""

from __future__ import annotations

import threading

from jamming_sim.emulators.odrive import Frame, ODriveEmulator

_BITRATES = {
    'S0': 10_000,
    'S1': 20_000,
    'S2': 50_000,
    'S3': 100_000,
    'S4': 125_000,
    'S5': 250_000,
    'S6': 500_000,
    'S7': 800_000,
    'S8': 1_000_000,
}
OK = b'\r'
ERROR = b'\a'


class SlcanAdapter:
    """The adapter: SLCAN lines in, CAN frames to ``bus_device``, bus traffic out as SLCAN.

    :param bus_device: the emulated CAN bus side.
    :param acknowledge: answer ``z``/``Z`` to transmitted frames (Lawicel) or nothing (CANable).
    """

    def __init__(self, bus_device: ODriveEmulator, *, acknowledge: bool = True) -> None:
        self.bus_device = bus_device
        self.acknowledge = acknowledge
        self._lock = threading.Lock()
        self._buf = bytearray()
        self.is_open = False
        self.listen_only = False
        self.bitrate: int | None = None
        self.frames_to_host = 0
        self.frames_dropped_closed = 0  # bus traffic while the host had the channel closed
        self.frames_from_host = 0
        self.bad_lines = 0

    def reset_link(self) -> None:
        """Unplug: drop partial input and close the CAN channel."""
        with self._lock:
            self._buf.clear()
            self.is_open = False

    def tick(self, now: float) -> bytes:
        """Bus traffic since the last tick as SLCAN lines (dropped while closed)."""
        frames = self.bus_device.tick(now)
        with self._lock:
            if not self.is_open:
                self.frames_dropped_closed += len(frames)
                return b''
            return self._encode(frames)

    def receive(self, data: bytes, now: float) -> bytes:
        """Consume SLCAN bytes; answer each command line."""
        out = bytearray()
        with self._lock:
            self._buf += data
            while b'\r' in self._buf:
                raw, _, rest = bytes(self._buf).partition(b'\r')
                self._buf = bytearray(rest)
                out += self._line(raw.decode('ascii', errors='replace').strip('\n'), now)
        return bytes(out)

    def _encode(self, frames: list[Frame]) -> bytes:
        out = bytearray()
        for arb_id, payload in frames:
            out += f't{arb_id:03X}{len(payload):d}{payload.hex().upper()}\r'.encode('ascii')
            self.frames_to_host += 1
        return bytes(out)

    def _line(self, line: str, now: float) -> bytes:
        if not line:
            return OK
        head = line[0]
        if line in _BITRATES:
            if self.is_open:
                return ERROR
            self.bitrate = _BITRATES[line]
            return OK
        if line in ('O', 'L'):
            if self.is_open:
                return ERROR
            self.is_open, self.listen_only = True, line == 'L'
            return OK
        if line == 'C':
            self.is_open = False
            return OK
        if line == 'V':
            return b'V1013\r'
        if line == 'N':
            return b'NEMU1\r'
        if line == 'F':
            return b'F00\r'
        if head in 'tTrR':
            return self._transmit(line, now)
        self.bad_lines += 1
        return ERROR

    def _transmit(self, line: str, now: float) -> bytes:
        head = line[0]
        extended = head in 'TR'
        remote = head in 'rR'
        id_len = 8 if extended else 3
        try:
            arb_id = int(line[1 : 1 + id_len], 16)
            dlc = int(line[1 + id_len])
            body = line[2 + id_len :]
            payload = b'' if remote else bytes.fromhex(body)
        except (ValueError, IndexError):
            self.bad_lines += 1
            return ERROR
        if (
            not self.is_open
            or self.listen_only
            or dlc > 8
            or (not remote and len(payload) != dlc)
            or arb_id > (0x1FFFFFFF if extended else 0x7FF)
        ):
            self.bad_lines += 1
            return ERROR
        self.frames_from_host += 1
        replies = self.bus_device.handle(
            arb_id, payload, remote=remote, extended=extended, now=now
        )
        ack = (b'Z\r' if extended else b'z\r') if self.acknowledge else b''
        return ack + self._encode(replies)
