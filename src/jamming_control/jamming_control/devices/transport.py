"""Serial transports and a reconnect helper shared by the device drivers.

Ports are opened through :func:`serial.serial_for_url`, so ``loop://``, ``/dev/ttyUSB0``, a
pseudo-terminal path and ``rfc2217://host:port`` all work. :class:`Reconnector` is a
non-blocking bounded exponential backoff that a ROS timer (or a driver's ``poll()``) calls; it
never sleeps.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Generic, Protocol, TypeVar

import serial

from jamming_control.errors import (
    CommandRejectedError,
    ConfigError,
    DeviceTimeoutError,
    NotConnectedError,
    ProtocolError,
)

Clock = Callable[[], float]

#: Exceptions a serial port raises when the link itself fails (unplugged, EIO ...).
SERIAL_LINK_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError)


class SerialPort(Protocol):
    """The part of :class:`serial.SerialBase` the drivers use (what ``serial_for_url`` returns)."""

    timeout: float | None

    @property
    def in_waiting(self) -> int:
        """Bytes waiting in the input buffer."""
        ...

    def write(self, data: bytes, /) -> int | None:
        """Write ``data``; raises a serial/OS error when the link failed."""
        ...

    def read(self, size: int = 1, /) -> bytes:
        """Read up to ``size`` bytes within ``timeout``."""
        ...

    def read_until(self, expected: bytes = ..., size: int | None = ..., /) -> bytes:
        """Read until ``expected`` or ``timeout``; a result without ``expected`` timed out."""
        ...

    def reset_input_buffer(self) -> None:
        """Discard pending input."""
        ...

    def close(self) -> None:
        """Close the port."""
        ...


class ConnectionState(Enum):
    """Connection state of a driver as a node reports it."""

    CLOSED = 'closed'  # never opened, or closed on request
    CONNECTED = 'connected'  # port open and the device answered recently
    LOST = 'lost'  # port vanished or the device went silent; reconnecting with backoff


@dataclass(frozen=True)
class SerialSettings:
    """How to open a serial port: URL or path, baud rate, read timeout (s)."""

    url: str
    baudrate: int = 19_200
    timeout_s: float = 0.1

    def __post_init__(self) -> None:
        if not self.url:
            raise ConfigError('serial port url must not be empty')
        if self.baudrate <= 0:
            raise ConfigError(f'baudrate must be positive, got {self.baudrate}')
        if not math.isfinite(self.timeout_s) or self.timeout_s <= 0.0:
            raise ConfigError(f'timeout_s must be finite and positive, got {self.timeout_s}')


def open_serial(settings: SerialSettings) -> SerialPort:
    """Open ``settings.url`` (8N1, no flow control) and return the open port.

    Blocks only as long as opening the OS port takes.

    :raises NotConnectedError: the port cannot be opened (message names the URL and the cause).
    """
    try:
        port = serial.serial_for_url(
            settings.url,
            baudrate=settings.baudrate,
            timeout=settings.timeout_s,
            write_timeout=max(settings.timeout_s, 0.5),
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        raise NotConnectedError(f'cannot open serial port {settings.url!r}: {exc}') from exc
    port_typed: SerialPort = port
    return port_typed


class SerialOpener:
    """A callable opening the configured port: the injected transport factory of the drivers."""

    def __init__(self, settings: SerialSettings) -> None:
        self.settings = settings

    def __call__(self) -> SerialPort:
        """Open the port. :raises NotConnectedError: it cannot be opened."""
        return open_serial(self.settings)

    def __repr__(self) -> str:
        return f'SerialOpener({self.settings.url!r}, {self.settings.baudrate})'


class Backoff:
    """Bounded exponential backoff: delays initial, initial*factor, ... capped at maximum (s)."""

    def __init__(
        self, initial_s: float = 0.1, maximum_s: float = 5.0, factor: float = 2.0
    ) -> None:
        if not (math.isfinite(initial_s) and initial_s > 0.0):
            raise ConfigError(f'backoff initial_s must be finite and positive, got {initial_s}')
        if not (math.isfinite(maximum_s) and maximum_s >= initial_s):
            raise ConfigError(
                f'backoff maximum_s must be finite and >= initial_s ({initial_s}), got {maximum_s}'
            )
        if not (math.isfinite(factor) and factor >= 1.0):
            raise ConfigError(f'backoff factor must be finite and >= 1, got {factor}')
        self.initial_s = initial_s
        self.maximum_s = maximum_s
        self.factor = factor
        self._next = initial_s

    def next_delay(self) -> float:
        """Return the delay before the next attempt (s); it grows by ``factor`` up to the cap."""
        delay = self._next
        self._next = min(self._next * self.factor, self.maximum_s)
        return delay

    def reset(self) -> None:
        """Start again from ``initial_s`` (call after a successful connection)."""
        self._next = self.initial_s


class Reconnector:
    """Schedules reconnect attempts with :class:`Backoff`; never sleeps.

    Call :meth:`lost` when the link fails, :meth:`due` to ask whether an attempt may run now,
    :meth:`failed` after a failed attempt and :meth:`succeeded` after a good one.
    Thread-safe (internal lock).
    """

    def __init__(self, backoff: Backoff | None = None, clock: Clock = time.monotonic) -> None:
        self._backoff = backoff if backoff is not None else Backoff()
        self._clock = clock
        self._lock = threading.Lock()
        self._next_attempt = 0.0
        self.attempts = 0
        self.last_error = ''

    def lost(self, reason: str) -> None:
        """Record that the link failed now; the first retry is allowed immediately."""
        with self._lock:
            self.last_error = reason
            self._next_attempt = self._clock()

    def due(self) -> bool:
        """Whether the next attempt may run now."""
        with self._lock:
            return self._clock() >= self._next_attempt

    def seconds_until_attempt(self) -> float:
        """Seconds until the next attempt is allowed (0 when due)."""
        with self._lock:
            return max(0.0, self._next_attempt - self._clock())

    def failed(self, reason: str) -> None:
        """Record a failed attempt and schedule the next one after the backoff delay."""
        with self._lock:
            self.attempts += 1
            self.last_error = reason
            self._next_attempt = self._clock() + self._backoff.next_delay()

    def succeeded(self) -> None:
        """Record a successful attempt; the backoff restarts from its initial delay."""
        with self._lock:
            self._backoff.reset()
            self.last_error = ''


@dataclass(frozen=True)
class LinkCounters:
    """Counters of a serial link since construction (a node publishes them as diagnostics)."""

    commands: int = 0
    replies: int = 0
    garbage_replies: int = 0
    timeouts: int = 0
    rejected: int = 0
    stale_bytes_discarded: int = 0
    link_losses: int = 0
    reconnects: int = 0



Probe = TypeVar('Probe')


class SerialLink(Generic[Probe]):
    """Link handling shared by the serial drivers: open, lose, reconnect with backoff, count.

    Subclasses implement :meth:`_probe` (the first exchange after opening, whose result
    :meth:`_connect` returns) and keep their own commands. State: CLOSED until opened; after a
    port error or ``silence_limit`` timeouts the link is LOST, commands raise
    :class:`NotConnectedError` at once (never queued) and :meth:`_connect` is retried when the
    backoff allows. Every method taking ``_lock`` serialises with the others (one command in
    flight); the lock is re-entrant so subclasses call these helpers with it held.
    """

    #: Errors of the first exchange that leave the link LOST rather than CONNECTED.
    PROBE_ERRORS: tuple[type[Exception], ...] = (DeviceTimeoutError, ProtocolError,
                                                 CommandRejectedError, NotConnectedError)
    #: What the device is called in "... silent for N commands".
    DEVICE_WORD = 'device'
    #: Set by the subclass: reply timeout per command (s) and the timeouts in a row that lose
    #: the link.
    command_timeout_s: float
    silence_limit: int

    def __init__(self, opener: Callable[[], SerialPort], *, name: str,
                 backoff: Backoff | None, clock: Clock) -> None:
        self.name = name
        self._opener = opener
        self._clock = clock
        self._lock = threading.RLock()
        self._port: SerialPort | None = None
        self._state = ConnectionState.CLOSED
        self._reconnector = Reconnector(backoff, clock)
        self._consecutive_timeouts = 0
        # Plain counts (two increments per transaction); `counters` snapshots them.
        self._counts: dict[str, int] = dict.fromkeys(LinkCounters.__dataclass_fields__, 0)

    @property
    def connection_state(self) -> ConnectionState:
        """CLOSED, CONNECTED or LOST (reconnecting)."""
        return self._state

    @property
    def counters(self) -> LinkCounters:
        """A snapshot of the link counters."""
        with self._lock:
            return LinkCounters(**self._counts)

    @property
    def last_error(self) -> str:
        """Why the link was lost or the last reconnect failed (empty when connected)."""
        return self._reconnector.last_error

    def close(self) -> None:
        """Close the port (idempotent). Commands then raise NotConnectedError until opened."""
        with self._lock:
            self._drop_port()
            self._state = ConnectionState.CLOSED

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _probe(self) -> Probe:
        """The first exchange on a freshly opened port (lock held)."""
        raise NotImplementedError

    def _count(self, **increments: int) -> None:
        counts = self._counts
        for key, value in increments.items():
            counts[key] += value

    def _not_connected(self, what: str = 'reconnecting') -> NotConnectedError:
        if self._state is ConnectionState.CLOSED:
            return NotConnectedError(f'{self.name}: not open; command rejected')
        wait = self._reconnector.seconds_until_attempt()
        return NotConnectedError(
            f'{self.name}: link lost ({self._reconnector.last_error}); {what}, next attempt in '
            f'{wait:.2f} s; command rejected, not queued')

    def _require_connected(self) -> None:
        if self._state is not ConnectionState.CONNECTED or self._port is None:
            raise self._not_connected()

    def _port_or_raise(self) -> SerialPort:
        if self._port is None:
            raise self._not_connected()
        return self._port

    def _discard_stale(self, port: SerialPort) -> None:
        """Drop bytes left from an earlier exchange (a late reply) and count them."""
        stale = port.in_waiting
        if stale:
            port.reset_input_buffer()
            self._count(stale_bytes_discarded=stale)

    def _exchange(self, frame: bytes, terminator: bytes, shown: str, terminator_name: str,
                  before: Callable[[SerialPort], None] | None = None) -> bytes:
        """Write ``frame``, read the reply up to ``terminator``; return it with the terminator.

        Lock held by the caller. ``shown`` names the command in errors, ``before`` runs on the
        port first (a resync). Counts the command and its reply.

        :raises NotConnectedError: no port, or a port error (the link is then LOST).
        :raises DeviceTimeoutError: nothing within ``command_timeout_s``; ``silence_limit`` of
            them in a row lose the link.
        :raises ProtocolError: a reply cut off before ``terminator`` (counted as garbage and as
            a timeout).
        """
        port = self._port_or_raise()
        self._count(commands=1)
        try:
            if before is not None:
                before(port)
            self._discard_stale(port)
            port.timeout = self.command_timeout_s
            port.write(frame)
            reply = port.read_until(terminator)
        except SERIAL_LINK_ERRORS as exc:
            self._lose(f'port error: {exc}')
            raise NotConnectedError(
                f'{self.name}: port lost during {shown} ({exc}); command rejected'
            ) from exc
        if not reply.endswith(terminator):
            self._count(timeouts=1)
            self._consecutive_timeouts += 1
            if reply:
                self._count(garbage_replies=1)
            if self._consecutive_timeouts >= self.silence_limit:
                self._lose(f'{self.DEVICE_WORD} silent for {self._consecutive_timeouts} commands')
            if reply:
                raise ProtocolError(
                    f'{self.name}: truncated reply {reply!r} to {shown} (no {terminator_name} '
                    f'within {self.command_timeout_s} s)'
                )
            raise DeviceTimeoutError(
                f'{self.name}: no reply to {shown} within {self.command_timeout_s} s'
            )
        self._consecutive_timeouts = 0
        return reply

    def _drop_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(*SERIAL_LINK_ERRORS):
                port.close()  # the port may be gone already; closing is best effort

    def _lose(self, reason: str) -> None:
        self._drop_port()
        if self._state is ConnectionState.CONNECTED:
            self._count(link_losses=1)
        self._state = ConnectionState.LOST
        self._reconnector.lost(reason)
        self._consecutive_timeouts = 0

    def _open_link(self) -> Probe:
        """Mark the link LOST (an explicit open) and connect now. Lock held by the caller."""
        self._state = ConnectionState.LOST
        self._reconnector.lost('opening')
        return self._connect()

    def _connect(self) -> Probe:
        """Open the port and probe the device; on failure the link is LOST. Lock held."""
        self._drop_port()
        try:
            self._port = self._opener()
        except NotConnectedError as exc:
            self._reconnector.failed(str(exc))
            raise self._not_connected('cannot open port') from exc
        was_lost_before = self._counts['link_losses'] > 0
        self._state = ConnectionState.CONNECTED
        try:
            result = self._probe()
        except self.PROBE_ERRORS as exc:
            self._drop_port()
            self._state = ConnectionState.LOST
            self._reconnector.failed(f'probe failed: {exc}')
            raise
        self._reconnector.succeeded()
        if was_lost_before:
            self._count(reconnects=1)
        return result
