"""Byte-level emulator of an Alicat-style pressure / vacuum controller.

Speaks the ASCII protocol (CR-terminated lines, case-insensitive): poll ``A``, setpoints
``AS<float>`` and ``ALS <float>`` (``ALS`` alone reports), the integer-setpoint form
``A<digits>`` (64000 = full scale, emulated on purpose so that the pitfall is visible), holds
``AHP`` / ``AHC`` / ``AC``, the column table ``A??D*``. A malformed or out-of-range setpoint gets
``A ?``; unsupported commands and other unit IDs get silence.

The measured pressure follows the setpoint with a first-order lag (``time_constant_s``) unless a
hold is active. The simulated rig replaces that with its own physics through
:meth:`AlicatEmulator.set_pressure_source` and reads the command through :meth:`state`.
Thread-safety: the emulator locks internally; hooks run on the server thread.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from jamming_sim.emulators._history import append_bounded
from jamming_sim.errors import EmulatorError

#: Pa per device unit, by label (upper case), and whether the label is absolute.
UNITS: dict[str, tuple[float, bool]] = {
    'PSIG': (6_894.757293168361, False),
    'PSIA': (6_894.757293168361, True),
    'KPA': (1_000.0, False),
    'KPAG': (1_000.0, False),
    'KPAA': (1_000.0, True),
    'MBAR': (100.0, False),
    'BARG': (100_000.0, False),
    'BARA': (100_000.0, True),
    'PA': (1.0, False),
}

_UNIT_CODES = {'PSIA': 10, 'PSIG': 10, 'KPA': 7, 'KPAG': 7, 'KPAA': 7, 'MBAR': 5, 'PA': 2}


@dataclass(frozen=True)
class AlicatState:
    """What the emulated controller is doing (SI units; gauge Pa, negative = vacuum)."""

    setpoint_gauge_pa: float
    pressure_gauge_pa: float
    hold: str  # "" (controlling), "position" (AHP) or "closed" (AHC)
    status: tuple[str, ...]


PressureSource = Callable[[float, AlicatState], float]


class AlicatEmulator:
    """One controller on the line.

    :param unit_id: the unit ID it answers to.
    :param unit_label: engineering unit of its frames (``PSIG``, ``PSIA``, ``kPa`` ...).
    :param range_low / range_high: controllable range in device units (setpoints outside get
        ``A ?``); ``full_scale`` for the integer form is the larger magnitude.
    :param time_constant_s: first-order response of the pressure to the setpoint.
    :param ambient_pa: ambient pressure for absolute units.
    :param valve_drive_column: add a third numeric column (valve drive %) to frames and table.
    :param supports_ls: answer ``ALS``; otherwise it is unsupported (silence).
    :raises EmulatorError: bad parameters.
    """

    def __init__(
        self,
        unit_id: str = 'A',
        *,
        unit_label: str = 'PSIG',
        range_low: float = -14.5,
        range_high: float = 15.0,
        time_constant_s: float = 0.1,
        initial_pressure: float = 0.0,
        ambient_pa: float = 101_325.0,
        valve_drive_column: bool = False,
        supports_ls: bool = True,
    ) -> None:
        if len(unit_id) != 1 or not unit_id.isalpha() or not unit_id.isascii():
            raise EmulatorError(f'alicat emulator unit_id must be one letter, got {unit_id!r}')
        if unit_label.upper() not in UNITS:
            raise EmulatorError(f'alicat emulator unit {unit_label!r} not in {sorted(UNITS)}')
        if not range_low < range_high:
            raise EmulatorError(f'range_low {range_low} must be below range_high {range_high}')
        if not time_constant_s > 0.0:
            raise EmulatorError(f'time_constant_s must be positive, got {time_constant_s}')
        self.unit_id = unit_id.upper()
        self.unit_label = unit_label
        self._pa_per_unit, self._absolute = UNITS[unit_label.upper()]
        self.range_low = range_low
        self.range_high = range_high
        self.full_scale = max(abs(range_low), abs(range_high))
        self.time_constant_s = time_constant_s
        self.ambient_pa = ambient_pa
        self.valve_drive_column = valve_drive_column
        self.supports_ls = supports_ls
        self._lock = threading.Lock()
        self._buf = bytearray()
        self._pressure = initial_pressure
        self._setpoint = 0.0 if not self._absolute else ambient_pa / self._pa_per_unit
        self._hold = ''
        self._extra_status: tuple[str, ...] = ()
        self._last_t: float | None = None
        self._source: PressureSource | None = None
        self.received: list[str] = []

    # ------------------------------------------------------------------ hooks for the sim
    def set_pressure_source(self, source: PressureSource | None) -> None:
        """Let ``source(now, state)`` give the measured gauge pressure (Pa) instead of the lag."""
        with self._lock:
            self._source = source

    def set_extra_status(self, codes: tuple[str, ...]) -> None:
        """Status codes to add to every frame (e.g. ``("OPL",)``) for fault tests."""
        with self._lock:
            self._extra_status = tuple(codes)

    def state(self) -> AlicatState:
        """Return the current command and measurement in SI units."""
        with self._lock:
            return self._state_locked()

    # ------------------------------------------------------------------ ByteDevice
    def reset_link(self) -> None:
        """Drop partial input."""
        with self._lock:
            self._buf.clear()

    def tick(self, now: float) -> bytes:
        """Advance the pressure response; this device never talks unasked."""
        with self._lock:
            self._advance(now)
        return b''

    def receive(self, data: bytes, now: float) -> bytes:
        """Consume host bytes; answer each complete line."""
        out = bytearray()
        with self._lock:
            self._advance(now)
            self._buf += data
            while b'\r' in self._buf:
                line, _, rest = bytes(self._buf).partition(b'\r')
                self._buf = bytearray(rest)
                out += self._answer(line.decode('ascii', errors='replace').strip(' \n'))
        return bytes(out)

    # ------------------------------------------------------------------ internals
    def _to_gauge_pa(self, value: float) -> float:
        pa = value * self._pa_per_unit
        return pa - self.ambient_pa if self._absolute else pa

    def _from_gauge_pa(self, gauge_pa: float) -> float:
        pa = gauge_pa + self.ambient_pa if self._absolute else gauge_pa
        return pa / self._pa_per_unit

    def _status(self) -> tuple[str, ...]:
        codes: list[str] = []
        span = self.range_high - self.range_low
        if not self.range_low - 0.05 * span <= self._pressure <= self.range_high + 0.05 * span:
            codes.append('POV')
        if self._hold:
            codes.append('HLD')
        codes.extend(c for c in self._extra_status if c not in codes)
        return tuple(codes)

    def _state_locked(self) -> AlicatState:
        return AlicatState(
            setpoint_gauge_pa=self._to_gauge_pa(self._setpoint),
            pressure_gauge_pa=self._to_gauge_pa(self._pressure),
            hold=self._hold,
            status=self._status(),
        )

    def _advance(self, now: float) -> None:
        if self._source is not None:
            self._pressure = self._from_gauge_pa(self._source(now, self._state_locked()))
            self._last_t = now
            return
        if self._last_t is not None and not self._hold:
            dt = max(0.0, now - self._last_t)
            self._pressure += (self._setpoint - self._pressure) * (
                1.0 - math.exp(-dt / self.time_constant_s)
            )
        self._last_t = now

    def _frame(self) -> bytes:
        cols = [f'{self._pressure:+07.2f}', f'{self._setpoint:+07.2f}']
        if self.valve_drive_column:
            error = abs(self._setpoint - self._pressure)
            drive = 0.0 if self._hold == 'closed' else min(100.0, error * 20.0)
            cols.append(f'{drive:+07.2f}')
        parts = [self.unit_id, *cols, *self._status()]
        return (' '.join(parts) + '\r').encode('ascii')

    def _rejected(self) -> bytes:
        return f'{self.unit_id} ?\r'.encode('ascii')

    def _table(self) -> bytes:
        uid = self.unit_id
        absolute = self._absolute
        label = self.unit_label
        p_name = 'Abs Press' if absolute else 'Gauge Press'
        s_name = 'Abs Press Setpt' if absolute else 'Ga Press Setpt'
        code = _UNIT_CODES.get(label.upper(), 0)
        p_stat, s_stat = ('002', '037') if absolute else ('006', '038')
        rows = [
            f'{uid} D00 ID_ NAME______________________ TYPE_______ WIDTH NOTES___________________',
            f'{uid} D01 700 Unit ID                    string          1',
            f'{uid} D02 {p_stat} {p_name:<26} s decimal     7/2 {code:03d} 02 {label}',
            f'{uid} D03 {s_stat} {s_name:<26} s decimal     7/2 {code:03d} 02 {label}',
        ]
        if self.valve_drive_column:
            rows.append(f'{uid} D04 013 {"Valve Drive":<26} s decimal     7/2 063 02 %')
        n = len(rows)
        for i, flag in enumerate(('HLD', 'POV', 'OPL')):
            rows.append(f'{uid} D{n + i:02d} 702 {"*Status":<26} string          3 {flag}')
        return ''.join(r + '\r' for r in rows).encode('ascii')

    def _set(self, text: str) -> bool:
        try:
            value = float(text)
        except ValueError:
            return False
        if not math.isfinite(value) or not self.range_low <= value <= self.range_high:
            return False
        self._setpoint = value
        return True

    def _answer(self, line: str) -> bytes:
        if not line:
            return b''
        append_bounded(self.received, line)
        if line[0].upper() != self.unit_id:
            return b''  # another unit on the line
        body = line[1:].upper()
        if body == '':
            return self._frame()
        if body[0].isdigit():
            if not body.isdigit():
                return self._rejected()
            self._setpoint = int(body) / 64000.0 * self.full_scale
            return self._frame()
        if body.startswith('LS'):
            if not self.supports_ls:
                return b''
            arg = body[2:].strip()
            if arg and not self._set(arg):
                return self._rejected()
            return (
                f'{self.unit_id} {self._setpoint:+07.2f} {self._setpoint:+07.2f} '
                f'{_UNIT_CODES.get(self.unit_label.upper(), 0)} {self.unit_label}\r'
            ).encode('ascii')
        if body.startswith('S'):
            if not self._set(body[1:].strip()):
                return self._rejected()
            return self._frame()
        if body == 'HP':
            self._hold = 'position'
            return self._frame()
        if body == 'HC':
            self._hold = 'closed'
            return self._frame()
        if body == 'C':
            self._hold = ''
            return self._frame()
        if body == '??D*':
            return self._table()
        return b''  # unsupported: a real device may stay silent
