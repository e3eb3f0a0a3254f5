r"""An SLCAN (Lawicel-style serial CAN) adapter emulator bridging a pty to an ODrive emulator.

Serve :class:`SlcanAdapter` with :class:`~jamming_sim.emulators.pty_server.PtyServer` and a
process opens it with python-can: ``can.Bus(interface="slcan", channel=path, bitrate=250000,
sleep_after_open=0)``. Commands: ``S0``-``S9`` (bitrate, only while closed; the codes of
python-can's ``slcanBus._BITRATES``, ``S7`` = 750 kbit/s as CANable's firmware, where Lawicel's
CAN232 manual says 800k), ``O`` open, ``L`` listen-only, ``C`` close, ``V`` version, ``N``
serial, ``F`` status, ``t``/``T``/``r``/``R`` transmit. Replies CR for OK and BEL for errors
(Lawicel); a transmitted frame is acknowledged with ``z\\r`` (``Z\\r`` extended) when
``acknowledge`` is set (python-can ignores both). A bare CR (python-can sends one as the
"data bitrate" of a classic bus) is OK. Thread-safety: internal lock.

The bus is physical:

* **Bitrate.** The drives sit on a bus at ``bus_bitrate``. While the host's channel runs at
  another rate, nothing it sends is acknowledged (answer BEL, not delivered) and nothing the
  drives send reaches it (counted in ``frames_unheard``); ``F`` reports a bus error. On
  hardware a node at the wrong bitrate sees only error frames; what an adapter then answers on
  its serial side no source says (CANable sends nothing at all).
* **Capacity.** Every frame, in either direction, occupies the bus for its physical time:
  :func:`frame_bits` (an 11-bit data frame with its fixed fields and bit stuffing averaged as
  half the worst case) over the bitrate. Frames the drives emit queue for the bus; a frame that
  would wait more than ``queue_limit`` frames is not sent (``frames_overrun``), as a drive
  whose transmit mailboxes are full skips the cyclic message (0.5.6 ``can_simple.cpp``
  ``service_stack`` retries it next period). So the host can never receive more frames per
  second than the bus carries.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable

from jamming_sim.emulators.odrive import Frame, ODriveEmulator

#: python-can 4.x ``slcanBus._BITRATES`` (the client users run), also CANable's firmware.
BITRATE_CODES = {
    'S0': 10_000,
    'S1': 20_000,
    'S2': 50_000,
    'S3': 100_000,
    'S4': 125_000,
    'S5': 250_000,
    'S6': 500_000,
    'S7': 750_000,
    'S8': 1_000_000,
    'S9': 83_300,  # python-can's code for 83.3 kbit/s (not in Lawicel's CAN232 list)
}
OK = b'\r'
ERROR = b'\a'
STATUS_BUS_ERROR = 0x80  # Lawicel F flags: bit 7 bus error, bit 5 error passive
STATUS_ERROR_PASSIVE = 0x20


def frame_bits(dlc: int, *, extended: bool = False, remote: bool = False) -> float:
    """Bits a classic CAN frame occupies on the bus, bit stuffing averaged, plus interframe space.

    Stuffed part: SOF, arbitration, control, data and CRC, ``34 + 8 n`` bits for an 11-bit id
    (``54 + 8 n`` extended). Worst-case stuff bits ``floor((g + 8 n - 1) / 4)`` (Davis, Burns,
    Bril, Lukkien, "Controller Area Network (CAN) schedulability analysis", Real-Time Systems
    35, 2007, eq. 1); averaged here as half of it. Unstuffed tail: CRC delimiter, ACK slot and
    delimiter, EOF, intermission: 13 bits. An 8-byte standard frame: 98 + 12 + 13 = 123 bits.
    """
    n = 0 if remote else max(0, min(8, dlc))
    stuffed = (54 if extended else 34) + 8 * n
    worst_stuff = (stuffed - 1) // 4
    return stuffed + worst_stuff / 2.0 + 13


def capacity_frames_s(bitrate: int, dlc: int = 8) -> float:
    """Frames per second a bus at ``bitrate`` carries back to back (11-bit ids, ``dlc`` bytes)."""
    return bitrate / frame_bits(dlc)


class SlcanAdapter:
    """The adapter: SLCAN lines in, CAN frames to ``bus_device``, bus traffic out as SLCAN.

    :param bus_device: the emulated CAN bus side.
    :param acknowledge: answer ``z``/``Z`` to transmitted frames (Lawicel) or nothing (CANable).
    :param bus_bitrate: the bitrate the drives are configured for, bit/s.
    :param queue_limit: frames the drives may have waiting for the bus before they skip one.
    :param batch_s: frames that finish on the wire within this time (s) of the first one
        waiting are handed to the host together, when the last of them is through
        (:meth:`next_due`): a frame reaches the host at most ``batch_s`` after it left the
        wire, never before.
    """

    def __init__(self, bus_device: ODriveEmulator, *, acknowledge: bool = True,
                 bus_bitrate: int = 250_000, queue_limit: int = 64,
                 batch_s: float = 0.001) -> None:
        self.bus_device = bus_device
        self.acknowledge = acknowledge
        self.bus_bitrate = bus_bitrate
        self.queue_limit = queue_limit
        self.batch_s = batch_s
        self._lock = threading.Lock()
        self._buf = bytearray()
        self._pending: deque[tuple[float, Frame]] = deque()  # (time the frame is on the wire)
        self._bus_free = 0.0
        self._last_tick: float | None = None
        self._ready: list[Frame] = []  # through the bus, not yet handed to the host
        self.is_open = False
        self.listen_only = False
        self.bitrate: int | None = None
        self.frames_to_host = 0
        self.frames_dropped_closed = 0  # bus traffic while the host had the channel closed
        self.frames_unheard = 0  # bus traffic the host could not decode (bitrate mismatch)
        self.frames_unacknowledged = 0  # host frames nobody acknowledged (bitrate mismatch)
        self.frames_overrun = 0  # cyclic frames the drives skipped: the bus was full
        self.frames_from_host = 0
        self.bad_lines = 0
        self.bus_busy_s = 0.0  # total time frames occupied the bus

    @property
    def bitrate_matches(self) -> bool:
        """Whether the host's channel runs at the drives' bitrate (python-can's default S5)."""
        return (self.bitrate or 250_000) == self.bus_bitrate

    def reset_link(self) -> None:
        """Unplug: drop partial input and close the CAN channel."""
        with self._lock:
            self._buf.clear()
            self.is_open = False

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        """Pass ``waker`` to the drives (:meth:`ODriveEmulator.set_waker`).

        A server sleeping until :meth:`next_due` is then woken when a drive's schedule changes.
        """
        self.bus_device.set_waker(waker)

    def next_due(self) -> float:
        """When :meth:`tick` next has something to do (``tick``'s clock).

        That is when a drive's next cyclic frame is due, or frames waiting for the bus are
        through it.

        For waiting frames this is the end of the last one that finishes within ``batch_s`` of
        the first (they are handed over together); ``-inf`` when frames are through already.
        Between these times :meth:`tick` returns nothing and changes nothing a host can see,
        except that it advances the drives (:meth:`ODriveEmulator.advance` does that alone).
        """
        due = self.bus_device.next_cyclic_s()
        with self._lock:
            if self._ready:
                return -math.inf
            if self._pending:
                limit = self._pending[0][0] + self.batch_s
                last = self._pending[0][0]
                for end, _frame in self._pending:
                    if end > limit:
                        break
                    last = end
                due = min(due, last)
        return due

    def tick(self, now: float) -> bytes:
        """Bus traffic that finished on the wire by ``now`` as SLCAN lines (none while closed)."""
        with self._lock:
            self._advance_locked(now)
            due, self._ready = self._ready, []
            if not self.is_open:
                self.frames_dropped_closed += len(due)
                return b''
            if not self.bitrate_matches:
                self.frames_unheard += len(due)
                return b''
            return self._encode(due)

    def receive(self, data: bytes, now: float) -> bytes:
        """Consume SLCAN bytes; answer each command line."""
        out = bytearray()
        with self._lock:
            # What the drives sent up to now was on the wire before these host frames.
            self._advance_locked(now)
            self._buf += data
            while b'\r' in self._buf:
                raw, _, rest = bytes(self._buf).partition(b'\r')
                self._buf = bytearray(rest)
                out += self._line(raw.decode('ascii', errors='replace').strip('\n'), now)
        return bytes(out)

    # ------------------------------------------------------------------ internals
    def _advance_locked(self, now: float) -> None:
        """Run the drives to ``now``; frames through the bus by then go to ``_ready``."""
        frames = self.bus_device.tick(now)
        # The drives emitted these frames at some time since the last advance (a late server
        # thread does not mean the drives were late): they compete for the bus from then on.
        base = now if self._last_tick is None else min(self._last_tick, now)
        self._last_tick = now
        while self._pending and self._pending[0][0] <= now:
            self._ready.append(self._pending.popleft()[1])
        for frame in frames:
            self._schedule(frame, base, now, self._ready)

    def _occupy(self, frame_s: float, now: float) -> float:
        """Reserve the bus for ``frame_s`` from ``now`` or when it frees; returns the end time."""
        start = max(now, self._bus_free)
        self._bus_free = start + frame_s
        self.bus_busy_s += frame_s
        return self._bus_free

    def _schedule(self, frame: Frame, base: float, now: float, due: list[Frame]) -> None:
        """Put ``frame`` on the bus from ``base`` on.

        Into ``due`` if it is through by ``now``, else into the queue, or skipped when
        ``queue_limit`` frames already wait.
        """
        frame_s = frame_bits(len(frame[1])) / self.bus_bitrate
        end = max(base, self._bus_free) + frame_s
        if end > now and len(self._pending) >= self.queue_limit:
            self.frames_overrun += 1
            return
        end = self._occupy(frame_s, base)
        if end <= now:
            due.append(frame)
        else:
            self._pending.append((end, frame))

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
        if line in BITRATE_CODES:
            if self.is_open:
                return ERROR
            self.bitrate = BITRATE_CODES[line]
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
            flags = 0 if self.bitrate_matches else STATUS_BUS_ERROR | STATUS_ERROR_PASSIVE
            return f'F{flags:02X}\r'.encode('ascii')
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
        if not self.bitrate_matches:
            self.frames_unacknowledged += 1  # no node samples it: no ACK, never delivered
            return ERROR
        self.frames_from_host += 1
        # The host's frame takes its turn on the bus; the drive sees it once it is on the wire.
        self._occupy(frame_bits(dlc, extended=extended, remote=remote) / self.bus_bitrate, now)
        replies = self.bus_device.handle(
            arb_id, payload, remote=remote, extended=extended, now=now
        )
        for reply in replies:
            self._schedule(reply, now, now, [])  # answers wait their turn: none is due yet
        return (b'Z\r' if extended else b'z\r') if self.acknowledge else b''
