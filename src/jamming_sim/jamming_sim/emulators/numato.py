r"""Byte-level emulator of a Numato Lab USB relay module.

The boards are those of :data:`jamming_control.devices.capabilities.NUMATO_BOARDS`.

Echoes every received character; after a CR it answers ``\\n\\r<value>\\n\\r>`` (commands
with a value) or ``\\n\\r>`` (commands without one, unknown commands, a lone CR).
Commands: ``ver``,
``id get``, ``id set X``, ``relay on|off|read N``, ``relay readall``, ``relay writeall XX``,
``reset``; on a board with GPIOs ``gpio set|clear|read N``, ``gpio readall``,
``gpio writeall XX``, ``gpio iodir XX``, ``gpio iomask XX``; on a board with analog inputs
``adc read N``. The board model sets the counts: an 8-relay module has no GPIO and no analog
input, so ``gpio``/``adc`` get only the prompt there, as any unknown command does.

Channel numbers beyond 9 are UPPER-CASE letters only: ``relay on c`` does nothing (the board
ignores a lower-case letter), ``relay on C`` switches relay 12. Sources for each behaviour are
in ``docs/devices.md`` (## Numato relay boards).

The sim reads the relays through :attr:`NumatoEmulator.relay_mask` or gets every change through
the ``on_change`` hook; :attr:`history` records ``(time, mask)`` after every change so tests can
check that two relays were never on together. Thread-safety: internal lock; hooks run on the
server thread.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from jamming_control.devices.capabilities import (
    CHANNEL_DIGITS,
    NumatoBoard,
    numato_board,
    numato_board_for_relays,
)
from jamming_control.errors import ConfigError

from jamming_sim.emulators._history import append_bounded
from jamming_sim.errors import EmulatorError


class NumatoEmulator:
    """One relay module: a board of the capability table, given by model or by relay count.

    :param relay_count: relays, when ``board`` is not given (picks the board with that many).
    :param board: model name (``numato_usb_relay_16``) or :class:`NumatoBoard`.
    :param on_change: called as ``on_change(now, mask)`` after each relay change.
    :param adc_source: ``adc_source(channel, now)`` -> ADC count for ``adc read``.
    :raises EmulatorError: no such board.
    """

    def __init__(
        self,
        relay_count: int = 8,
        *,
        board: str | NumatoBoard | None = None,
        version: str = '00000008',
        module_id: str = '00000000',
        on_change: Callable[[float, int], None] | None = None,
        adc_source: Callable[[int, float], int] | None = None,
    ) -> None:
        try:
            if isinstance(board, NumatoBoard):
                self.board = board
            elif board is not None:
                self.board = numato_board(board)
            else:
                self.board = numato_board_for_relays(relay_count)
        except ConfigError as error:
            raise EmulatorError(f'numato emulator: {error}') from error
        self.relay_count = self.board.relays
        self.gpio_count = self.board.gpios
        self.adc_count = self.board.analog_inputs
        self.version = version
        self.module_id = module_id
        self.on_change = on_change
        self.adc_source = adc_source
        self._lock = threading.Lock()
        self._buf = bytearray()
        self._relays = 0
        self._welded = 0
        self._gpio = 0
        self._iodir = (1 << self.gpio_count) - 1  # every GPIO an input after power-up
        self._iomask = (1 << self.gpio_count) - 1
        self.history: list[tuple[float, int]] = []
        self.commands: list[str] = []

    @property
    def relay_mask(self) -> int:
        """Bit n set = relay n on."""
        with self._lock:
            return self._relays

    def relay(self, channel: int) -> bool:
        """Whether relay ``channel`` is on."""
        return bool(self.relay_mask >> channel & 1)

    def force_relays(self, mask: int, now: float = 0.0) -> None:
        """Set the relays as if something else drove the board (fault tests)."""
        with self._lock:
            self._set_relays(mask & ((1 << self.relay_count) - 1), now)

    def weld(self, channel: int, now: float = 0.0) -> None:
        """Weld relay ``channel`` closed (fault tests): it turns on and ignores every ``off``."""
        with self._lock:
            self._welded |= 1 << channel
            self._set_relays(self._relays | self._welded, now)

    def reset_link(self) -> None:
        """Drop partial input."""
        with self._lock:
            self._buf.clear()

    def tick(self, now: float) -> bytes:
        """Return nothing: the module never talks unasked."""
        return b''

    def next_due(self) -> float:
        """Never: the module never talks unasked, so its server needs no ticks."""
        return math.inf

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        """Unused: nothing changes the schedule (there is none)."""

    def receive(self, data: bytes, now: float) -> bytes:
        """Echo ``data``; answer each completed line."""
        out = bytearray()
        with self._lock:
            for byte in data:
                ch = bytes([byte])
                out += ch  # echo
                if ch == b'\r':
                    line = self._buf.decode('ascii', errors='replace').strip()
                    self._buf.clear()
                    value = self._execute(line, now)
                    out += b'\n\r'
                    if value is not None:
                        out += value.encode('ascii') + b'\n\r'
                    out += b'>'
                elif ch == b'\n':
                    continue
                elif ch in (b'\x08', b'\x7f'):
                    del self._buf[-1:]
                else:
                    self._buf += ch
        return bytes(out)

    # ------------------------------------------------------------------ internals
    def _set_relays(self, mask: int, now: float) -> None:
        mask |= self._welded
        if mask != self._relays:
            self._relays = mask
            append_bounded(self.history, (now, mask))
            if self.on_change is not None:
                self.on_change(now, mask)

    def _channel(self, token: str, count: int) -> int | None:
        # Exactly one digit or UPPER-CASE letter: the board ignores 'c' where it takes 'C'.
        if len(token) != 1 or token not in CHANNEL_DIGITS[:count]:
            return None
        return CHANNEL_DIGITS.index(token)

    def _hex(self, text: str, bits: int) -> int | None:
        try:
            value = int(text, 16)
        except ValueError:
            return None
        return value if 0 <= value < 1 << bits else None

    def _execute(self, line: str, now: float) -> str | None:
        if not line:
            return None
        append_bounded(self.commands, line)
        words = line.split()
        cmd = [w.lower() for w in words]
        if cmd == ['ver']:
            return self.version
        if cmd == ['id', 'get']:
            return self.module_id
        if len(cmd) == 3 and cmd[:2] == ['id', 'set']:
            self.module_id = words[2][:8]
            return None
        if cmd == ['reset']:
            self._set_relays(0, now)
            return None
        if cmd[:1] == ['relay']:
            return self._relay(cmd, words, now)
        if cmd[:1] == ['gpio'] and self.gpio_count:
            return self._gpio_command(cmd, words)
        if len(cmd) == 3 and cmd[:2] == ['adc', 'read'] and self.adc_count:
            ch = self._channel(words[2], self.adc_count)
            if ch is None:
                return None
            value = self.adc_source(ch, now) if self.adc_source is not None else 0
            return str(max(0, min(self.board.adc_max, int(value))))
        return None  # unknown command (or one this board does not have): prompt only

    def _relay(self, cmd: list[str], words: list[str], now: float) -> str | None:
        if cmd == ['relay', 'readall']:
            return f'{self._relays:0{self.board.mask_digits}x}'
        if len(cmd) == 3 and cmd[1] == 'writeall':
            mask = self._hex(words[2], self.relay_count)
            if mask is not None:
                self._set_relays(mask, now)
            return None
        if len(cmd) == 3 and cmd[1] in ('on', 'off', 'read'):
            ch = self._channel(words[2], self.relay_count)
            if ch is None:
                return None
            if cmd[1] == 'read':
                return 'on' if self._relays >> ch & 1 else 'off'
            bit = 1 << ch
            self._set_relays(self._relays | bit if cmd[1] == 'on' else self._relays & ~bit, now)
        return None

    def _gpio_command(self, cmd: list[str], words: list[str]) -> str | None:
        digits = max(2, (self.gpio_count + 3) // 4)
        if cmd == ['gpio', 'readall']:
            return f'{self._gpio:0{digits}x}'
        if len(cmd) == 3 and cmd[1] in ('writeall', 'iodir', 'iomask'):
            value = self._hex(words[2], self.gpio_count)
            if value is None:
                return None
            if cmd[1] == 'iomask':
                self._iomask = value
            elif cmd[1] == 'iodir':
                self._iodir = (self._iodir & ~self._iomask) | (value & self._iomask)
            else:
                writable = self._iomask & ~self._iodir
                self._gpio = (self._gpio & ~writable) | (value & writable)
            return None
        if len(cmd) == 3 and cmd[1] in ('set', 'clear', 'read'):
            ch = self._channel(words[2], self.gpio_count)
            if ch is None:
                return None
            bit = 1 << ch
            if cmd[1] == 'read':
                return '1' if self._gpio & bit else '0'
            self._gpio = self._gpio | bit if cmd[1] == 'set' else self._gpio & ~bit
        return None
