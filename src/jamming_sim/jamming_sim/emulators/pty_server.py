"""Serve a byte-level device emulator on a pseudo-terminal, with fault injection.

A :class:`PtyServer` owns a pty pair and one thread. Bytes a client writes to the slave path
are handed to the emulator (:class:`ByteDevice`); what the emulator returns, and what it emits
on its own from :meth:`ByteDevice.tick`, is written back. With ``baud`` set, both directions are
paced like a UART (10 bits per byte, 8N1): a pty itself has no line rate, so without pacing an
emulated 19200-baud device would answer impossibly fast.

The thread sleeps until input arrives, paced bytes are due, or the device's next tick: every
``tick_s`` for a plain :class:`ByteDevice`, or when a :class:`ScheduledDevice` says
(``next_due``), so a device that emits nothing on its own costs no wake-ups.

Output is written in whole pieces (a piece is a CR-terminated line, or one injected chunk),
everything due in one write: a piece the pty took in part is finished before anything else,
and when the client does not read the server keeps at most ``backlog_bytes`` (4 KiB, about
0.8 s of two ODrives' CAN traffic: older data would only be stale) waiting and then drops whole
pieces, oldest first, counting them in ``pieces_dropped`` / ``bytes_dropped``. It never blocks
its thread on a full pty, and it never cuts a line.

Faults: :meth:`unplug` closes the pty (clients see EIO/EOF) and removes the symlink;
:meth:`replug` makes a new pty under the same symlink; :meth:`set_silent` makes the device
ignore input and emit nothing; :meth:`inject` writes arbitrary (garbage) bytes now and
:meth:`replace_next_reply` substitutes the device's next answer.

Thread-safety: the public methods may be called from any thread.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import select
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from typing import Protocol

from jamming_sim.errors import EmulatorError


class ByteDevice(Protocol):
    """A device emulator at the byte level."""

    def receive(self, data: bytes, now: float) -> bytes:
        """Consume bytes from the host at ``now`` (monotonic s); return the bytes to answer."""
        ...

    def tick(self, now: float) -> bytes:
        """Return bytes the device emits on its own at ``now`` (cyclic frames); may be b""."""
        ...

    def reset_link(self) -> None:
        """Forget partial input (called on unplug/replug)."""
        ...


class ScheduledDevice(ByteDevice, Protocol):
    """A device that says when it next emits on its own; its server then sleeps until then.

    ``next_due()`` returns the earliest time (monotonic s) at which :meth:`ByteDevice.tick`
    has something to do: ``math.inf`` for never (until bytes arrive), a past time (or
    ``-inf``) for now. Asked before every wait and after every delivery of input. Its
    ``set_waker(fn)`` is given the server's wake-up: the device calls ``fn()`` from any
    thread when its due time moves earlier for any other reason.
    """

    def next_due(self) -> float:
        """When :meth:`ByteDevice.tick` next has something to do (monotonic s)."""
        ...

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        """Install the server's wake-up (``None`` removes it)."""
        ...


class PtyServer:
    """Serve ``device`` on a pty.

    :param device: the emulator.
    :param link: optional symlink path pointing at the slave device (replaced if it exists).
    :param baud: pace both directions at this line rate (8N1), or ``None`` for no pacing.
    :param tick_s: how often :meth:`ByteDevice.tick` runs (s), for a device without
        ``next_due``; a :class:`ScheduledDevice` is ticked when it says it is due instead, and
        the thread sleeps until then (or until input, a fault call or :meth:`stop`).
    :raises EmulatorError: bad parameters; :meth:`start` raises it when no pty can be made.
    """

    def __init__(
        self,
        device: ByteDevice,
        *,
        link: str | None = None,
        baud: int | None = None,
        tick_s: float = 0.002,
        name: str = 'emulator',
        backlog_bytes: int = 4096,
    ) -> None:
        if baud is not None and baud <= 0:
            raise EmulatorError(f'baud must be positive, got {baud}')
        if not tick_s > 0.0:
            raise EmulatorError(f'tick_s must be positive, got {tick_s}')
        self.device = device
        self.link = link
        self.baud = baud
        self.tick_s = tick_s
        self.name = name
        self._lock = threading.RLock()
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ''
        self._silent = False
        self._inject: deque[bytes] = deque()
        self._replace: deque[bytes] = deque()
        self._rx: deque[tuple[float, bytes]] = deque()  # (time the bytes are fully received, data)
        self._tx: deque[tuple[float, bytes]] = deque()  # (time to write, data)
        self._rx_free = 0.0
        self._tx_free = 0.0
        self._stop = threading.Event()
        self._wake_r, self._wake_w = -1, -1
        self._thread: threading.Thread | None = None
        self.bytes_in = 0
        self.bytes_out = 0
        self.bytes_dropped = 0
        self.pieces_dropped = 0
        self.backlog_bytes = backlog_bytes
        self._out: deque[bytes] = deque()  # whole pieces ready to write
        self._out_bytes = 0
        self._partial = b''  # the rest of a piece the pty took in part: written first

    # ------------------------------------------------------------------ properties
    @property
    def path(self) -> str:
        """What a client opens: the symlink if configured, else the slave device path."""
        return self.link if self.link else self._slave_name

    @property
    def slave_name(self) -> str:
        """The current slave device path (``/dev/pts/N``); empty while unplugged."""
        return self._slave_name

    @property
    def plugged(self) -> bool:
        """Whether a pty currently exists."""
        return self._master is not None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> PtyServer:
        """Create the pty (and symlink) and start the thread. Returns self."""
        with self._lock:
            if self._thread is not None:
                return self
            self._wake_r, self._wake_w = os.pipe()
            self._open_pty()
            set_waker = getattr(self.device, 'set_waker', None)
            if set_waker is not None:
                set_waker(self._wake)
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name=f'{self.name}-pty', daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread, close the pty, remove the symlink (idempotent)."""
        thread = self._thread
        self._stop.set()
        self._wake()
        if thread is not None:
            thread.join(timeout=2.0)
        set_waker = getattr(self.device, 'set_waker', None)
        if set_waker is not None and thread is not None:
            set_waker(None)
        with self._lock:
            self._thread = None
            self._close_pty()
            for fd in (self._wake_r, self._wake_w):
                if fd >= 0:
                    os.close(fd)
            self._wake_r, self._wake_w = -1, -1

    def __enter__(self) -> PtyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ faults
    def unplug(self) -> None:
        """Close the pty (clients get an I/O error) and remove the symlink."""
        with self._lock:
            self._close_pty()
        self._wake()

    def replug(self) -> None:
        """Create a fresh pty (new slave path) and point the symlink at it."""
        with self._lock:
            if self._master is None:
                self._open_pty()
        self._wake()

    def set_silent(self, silent: bool) -> None:
        """While silent the device ignores all input and emits nothing."""
        with self._lock:
            self._silent = silent
            if silent:
                self._tx.clear()
                self._rx.clear()

    def replace_next_reply(self, data: bytes) -> None:
        """Send ``data`` instead of the device's next non-empty answer (garbage / truncation)."""
        with self._lock:
            self._replace.append(bytes(data))

    def inject(self, data: bytes) -> None:
        """Write ``data`` to the client as if the device had sent it (garbage injection)."""
        with self._lock:
            self._inject.append(bytes(data))
        self._wake()

    # ------------------------------------------------------------------ internals
    def _wake(self) -> None:
        if self._wake_w >= 0:
            with contextlib.suppress(OSError):
                os.write(self._wake_w, b'x')

    def _open_pty(self) -> None:
        try:
            master, slave = os.openpty()
        except OSError as exc:
            raise EmulatorError(f'{self.name}: cannot create a pseudo-terminal: {exc}') from exc
        tty.setraw(slave, termios.TCSANOW)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        self._rx.clear()
        self._tx.clear()
        self.device.reset_link()
        if self.link:
            tmp = f'{self.link}.tmp{os.getpid()}'
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            try:
                os.symlink(self._slave_name, tmp)
                os.replace(tmp, self.link)
            except OSError as exc:
                self._close_pty()
                raise EmulatorError(
                    f'{self.name}: cannot create symlink {self.link}: {exc}'
                ) from exc

    def _close_pty(self) -> None:
        if self.link and self._master is not None:
            with contextlib.suppress(FileNotFoundError):
                if os.path.islink(self.link) and os.readlink(self.link) == self._slave_name:
                    os.unlink(self.link)
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        self._slave_name = ''
        self._rx.clear()
        self._tx.clear()
        self._drop_output()
        self.device.reset_link()

    def _line_time(self, n: int) -> float:
        return 0.0 if self.baud is None else n * 10.0 / self.baud

    def _queue_tx(self, data: bytes, now: float) -> None:
        if not data:
            return
        # Paced per CR-terminated piece, so a multi-line reply arrives line by line.
        pieces = [p + b'\r' for p in data.split(b'\r')]
        pieces[-1] = pieces[-1][:-1]
        for piece in pieces:
            if not piece:
                continue
            start = max(now, self._tx_free)
            done = start + self._line_time(len(piece))
            self._tx_free = done
            self._tx.append((done, piece))

    def _run(self) -> None:
        next_due = getattr(self.device, 'next_due', None)
        next_tick = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                master = self._master
                if next_due is not None:
                    # event-driven: the device says when it next has something to do
                    next_tick = next_due() if master is not None else math.inf
                now = time.monotonic()
                deadline = next_tick
                if self._rx:
                    deadline = min(deadline, self._rx[0][0])
                if self._tx:
                    deadline = min(deadline, self._tx[0][0])
            timeout = None if deadline == math.inf else max(0.0, deadline - now)
            fds = [self._wake_r] + ([master] if master is not None else [])
            writing = [master] if master is not None and (self._partial or self._out) else []
            if writing:
                # a full pty: try again soon, never block on it
                timeout = 0.005 if timeout is None else min(timeout, 0.005)
            try:
                readable, _, _ = select.select(fds, writing, [], timeout)
            except (OSError, ValueError):
                readable = []  # the pty was closed under us by unplug(); loop again
            if self._wake_r in readable:
                with contextlib.suppress(OSError):
                    os.read(self._wake_r, 4096)
            with self._lock:
                now = time.monotonic()
                self._step_locked(now, master is not None and master in readable)
                if next_due is not None and self._master is not None:
                    next_tick = next_due()  # receiving may have given the device work
                if now >= next_tick:
                    if self._master is not None and not self._silent:
                        self._queue_tx(self.device.tick(now), now)
                    elif self._master is not None:
                        self.device.tick(now)
                    if next_due is None:
                        next_tick += self.tick_s
                        if next_tick < now - 0.1:
                            next_tick = now  # fell far behind (machine busy): do not burst
                self._flush_locked(time.monotonic())

    def _step_locked(self, now: float, readable: bool) -> None:
        master = self._master
        if master is None:
            return
        if readable:
            try:
                data = os.read(master, 4096)
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EIO):
                    raise
                data = b''
            if data:
                self.bytes_in += len(data)
                if not self._silent:
                    start = max(now, self._rx_free)
                    done = start + self._line_time(len(data))
                    self._rx_free = done
                    self._rx.append((done, data))
        while self._rx and self._rx[0][0] <= now:
            _, data = self._rx.popleft()
            answer = self.device.receive(data, now)
            if answer and self._replace:
                answer = self._replace.popleft()
            self._queue_tx(answer, now)

    def _flush_locked(self, now: float) -> None:
        master = self._master
        if master is None:
            self._inject.clear()
            self._drop_output()
            return
        while self._inject:
            self._enqueue(self._inject.popleft())
        while self._tx and self._tx[0][0] <= now:
            self._enqueue(self._tx.popleft()[1])
        while self._partial or self._out:
            # Everything due goes out in one write (one wake-up of the client, as bytes that
            # arrive together on a real link); the accounting below stays per piece.
            data = self._partial + b''.join(self._out) if self._out else self._partial
            try:
                n = os.write(master, data)
            except BlockingIOError:
                return  # the client is not reading: keep the rest for the next round
            except OSError:
                self._drop_output()
                return
            self.bytes_out += n
            if n < len(self._partial):
                self._partial = self._partial[n:]
                continue
            n -= len(self._partial)
            self._partial = b''
            while self._out and n >= len(self._out[0]):
                n -= len(self._out[0])
                self._out_bytes -= len(self._out.popleft())
            if n:  # the pty took part of a piece: the rest is written before anything else
                piece = self._out.popleft()
                self._out_bytes -= len(piece)
                self._partial = piece[n:]

    def _enqueue(self, piece: bytes) -> None:
        """Queue a whole piece; beyond the backlog drop whole pieces, oldest first."""
        if not piece:
            return
        self._out.append(piece)
        self._out_bytes += len(piece)
        while self._out_bytes > self.backlog_bytes and len(self._out) > 1:
            dropped = self._out.popleft()
            self._out_bytes -= len(dropped)
            self.bytes_dropped += len(dropped)
            self.pieces_dropped += 1

    def _drop_output(self) -> None:
        """The pty is gone: what was waiting is lost (counted), a cut piece included."""
        if self._partial:
            self.bytes_dropped += len(self._partial)
            self.pieces_dropped += 1
        self.bytes_dropped += self._out_bytes
        self.pieces_dropped += len(self._out)
        self._partial = b''
        self._out.clear()
        self._out_bytes = 0
