r"""Byte-level emulator of a Numato-Lab-style USB relay / GPIO module.

Echoes every received character; after a CR it answers ``\\n\\r<value>\\n\\r>`` (commands with a
value) or ``\\n\\r>`` (commands without one, unknown commands, a lone CR). Commands: ``ver``,
``id get``, ``id set X``, ``relay on|off|read N``, ``relay readall``, ``relay writeall XX``,
``reset``, ``gpio set|clear|read N``, ``adc read N``. Channels beyond 9 are letters.

The sim reads the relays through :attr:`NumatoEmulator.relay_mask` or gets every change through
the ``on_change`` hook; :attr:`history` records ``(time, mask)`` after every change so tests can
check that two relays were never on together. Thread-safety: internal lock; hooks run on the
server thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from jamming_sim.emulators._history import append_bounded
from jamming_sim.errors import EmulatorError

_DIGITS = '0123456789ABCDEFGHIJKLMNOPQRSTUV'


class NumatoEmulator:
    """A relay board with ``relay_count`` relays and ``gpio_count`` GPIOs.

    :param on_change: called as ``on_change(now, mask)`` after each relay change.
    :param adc_source: ``adc_source(channel, now)`` -> 10-bit value for ``adc read``.
    :raises EmulatorError: bad counts.
    """

    def __init__(
        self,
        relay_count: int = 8,
        gpio_count: int = 8,
        *,
        version: str = '00000008',
        module_id: str = '00000000',
        on_change: Callable[[float, int], None] | None = None,
        adc_source: Callable[[int, float], int] | None = None,
    ) -> None:
        if not 1 <= relay_count <= len(_DIGITS) or not 0 <= gpio_count <= len(_DIGITS):
            raise EmulatorError(f'unsupported relay/gpio counts {relay_count}/{gpio_count}')
        self.relay_count = relay_count
        self.gpio_count = gpio_count
        self.version = version
        self.module_id = module_id
        self.on_change = on_change
        self.adc_source = adc_source
        self._lock = threading.Lock()
        self._buf = bytearray()
        self._relays = 0
        self._welded = 0
        self._gpio = 0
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
        token = token.upper()
        if len(token) != 1 or token not in _DIGITS[:count]:
            return None
        return _DIGITS.index(token)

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
        if cmd == ['relay', 'readall']:
            digits = max(2, (self.relay_count + 3) // 4)
            return f'{self._relays:0{digits}x}'
        if len(cmd) == 3 and cmd[:2] == ['relay', 'writeall']:
            try:
                mask = int(cmd[2], 16)
            except ValueError:
                return None
            if mask >> self.relay_count == 0:
                self._set_relays(mask, now)
            return None
        if len(cmd) == 3 and cmd[0] == 'relay' and cmd[1] in ('on', 'off', 'read'):
            ch = self._channel(cmd[2], self.relay_count)
            if ch is None:
                return None
            if cmd[1] == 'read':
                return 'on' if self._relays >> ch & 1 else 'off'
            bit = 1 << ch
            self._set_relays(self._relays | bit if cmd[1] == 'on' else self._relays & ~bit, now)
            return None
        if len(cmd) == 3 and cmd[0] == 'gpio' and cmd[1] in ('set', 'clear', 'read'):
            ch = self._channel(cmd[2], self.gpio_count)
            if ch is None:
                return None
            if cmd[1] == 'read':
                return '1' if self._gpio >> ch & 1 else '0'
            bit = 1 << ch
            self._gpio = self._gpio | bit if cmd[1] == 'set' else self._gpio & ~bit
            return None
        if len(cmd) == 3 and cmd[:2] == ['adc', 'read']:
            ch = self._channel(cmd[2], self.gpio_count)
            if ch is None:
                return None
            value = self.adc_source(ch, now) if self.adc_source is not None else 0
            return str(max(0, min(1023, int(value))))
        return None  # unknown command: prompt only
