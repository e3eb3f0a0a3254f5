"""Byte-level emulator of an Alicat pressure / vacuum controller (PC series).

Speaks the ASCII protocol (CR-terminated lines, case-insensitive): poll ``A``, setpoints
``AS<float>`` and ``ALS <float>`` (``ALS`` alone reports ``<id> <current> <requested> <unit code>
<label>``), the integer-setpoint form ``A<digits>`` (64000 = full scale, emulated on purpose so
that the pitfall is visible), holds ``AHP`` / ``AHC`` / ``AC`` and the ``$$H`` / ``$$C`` forms,
``$$L`` / ``$$U`` (front-panel lock, ``LCK``), the column table ``A??D*``, the identification
commands ``AVE`` and ``A??M*``, ``AFPF <stat>`` (full scale), ``ALV`` (loop variable), ``AVD``
(valve drive), ``AR122`` / ``AW122=<n>`` (control-point register), streaming ``A@ @`` /
``@@ <id>``. A malformed or out-of-range setpoint gets ``A ?``; unsupported commands and other
unit IDs get silence. Which firmware family it is (``dialect``) decides whether ``LS`` exists and
what ``VE`` and ``VD`` look like. Every behaviour and its source: ``docs/devices.md`` (## Alicat
pressure controllers).

Setpoint ramp: with ``ramp_rate`` (device units per second, 0 = none) the controller's current
setpoint walks towards the requested one; data frames and the first number of the ``LS`` reply
show the current (ramping) value, the second number of ``LS`` the requested one.

The measured pressure follows the current setpoint with a first-order lag (``time_constant_s``)
unless a hold is active. The simulated rig replaces that with its own physics through
:meth:`AlicatEmulator.set_pressure_source` and reads the command through :meth:`state`.
Thread-safety: the emulator locks internally; hooks run on the server thread. It is a
``ScheduledDevice`` (``emulators/pty_server.py``): its server wakes only for a streamed frame or a
ramp tick, not at a fixed rate.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from jamming_control.devices.capabilities import (
    ALICAT_STATISTICS,
    alicat_dialect,
    alicat_unit_code,
)
from jamming_control.errors import ConfigError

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

#: Seconds between streamed frames (the default rate, primer p. 10: 50 ms).
STREAM_PERIOD_S = 0.05
#: While the setpoint ramps, the server ticks the emulator this often (s), so that the sim reading
#: :meth:`AlicatEmulator.state` sees the ramp move as the controller's would; otherwise the
#: emulator is due only for its next streamed frame (frames and replies advance it exactly).
RAMP_TICK_S = 0.02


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
        ``A ?``); ``full_scale`` for the integer form and ``FPF`` is the larger magnitude.
    :param time_constant_s: first-order response of the pressure to the setpoint.
    :param ambient_pa: ambient pressure for absolute units.
    :param valve_drive_column: add a third numeric column (valve drive %) to frames and table.
    :param supports_ls: answer ``ALS``; None: as the dialect says (from 9v00 on).
    :param dialect: firmware family ``gp``, ``v1_v7``, ``v8_v9`` or ``v10``.
    :param firmware: ``VE`` text (default: the dialect's example, a real capture).
    :param model: model number of ``??M*`` (``PC-15PSIG-D``, ``PCD-...``).
    :param ramp_rate: setpoint ramp, device units per second (0: steps at once).
    :param leading_nul: put a NUL byte before every reply line (as some lines carry).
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
        supports_ls: bool | None = None,
        dialect: str = 'v10',
        firmware: str | None = None,
        model: str = 'PC-15PSIG-D',
        serial_number: str = '100001',
        ramp_rate: float = 0.0,
        leading_nul: bool = False,
    ) -> None:
        if len(unit_id) != 1 or not unit_id.isalpha() or not unit_id.isascii():
            raise EmulatorError(f'alicat emulator unit_id must be one letter, got {unit_id!r}')
        if unit_label.upper() not in UNITS:
            raise EmulatorError(f'alicat emulator unit {unit_label!r} not in {sorted(UNITS)}')
        if not range_low < range_high:
            raise EmulatorError(f'range_low {range_low} must be below range_high {range_high}')
        if not time_constant_s > 0.0:
            raise EmulatorError(f'time_constant_s must be positive, got {time_constant_s}')
        if not (math.isfinite(ramp_rate) and ramp_rate >= 0.0):
            raise EmulatorError(f'ramp_rate must be finite and >= 0, got {ramp_rate}')
        try:
            self.dialect = alicat_dialect(dialect)
        except ConfigError as error:
            raise EmulatorError(f'alicat emulator: {error}') from error
        self.unit_id = unit_id.upper()
        self.unit_label = unit_label
        self._pa_per_unit, self._absolute = UNITS[unit_label.upper()]
        self.range_low = range_low
        self.range_high = range_high
        self.full_scale = max(abs(range_low), abs(range_high))
        self.time_constant_s = time_constant_s
        self.ambient_pa = ambient_pa
        self.valve_drive_column = valve_drive_column
        self.supports_ls = self.dialect.supports_ls() if supports_ls is None else supports_ls
        self.firmware = firmware if firmware is not None else self.dialect.example_ve
        self.model = model
        self.serial_number = serial_number
        self.ramp_rate = ramp_rate
        self.leading_nul = leading_nul
        self._unit_code = alicat_unit_code(unit_label)
        self._lock = threading.Lock()
        self._buf = bytearray()
        self._pressure = initial_pressure
        self._setpoint = 0.0 if not self._absolute else ambient_pa / self._pa_per_unit
        self._requested = self._setpoint
        self._hold = ''
        self._locked = False
        self._streaming = False
        self._next_stream = 0.0
        self._extra_status: tuple[str, ...] = ()
        self._last_t: float | None = None
        self._source: PressureSource | None = None
        self._waker: Callable[[], None] | None = None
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
        """Advance the pressure and the ramp; in streaming mode, send a frame every 50 ms."""
        with self._lock:
            self._advance(now)
            if self._streaming and now >= self._next_stream:
                self._next_stream = now + STREAM_PERIOD_S
                return self._line(self._frame_text('@'))
        return b''

    @property
    def streaming(self) -> bool:
        """Whether the device is in streaming mode (``A@ @`` until ``@@ <id>``)."""
        with self._lock:
            return self._streaming

    def start_streaming(self) -> None:
        """Put the device into streaming mode, as a power-up with streaming saved would."""
        with self._lock:
            self._streaming = True
            waker = self._waker
        if waker is not None:
            waker()  # its server may be asleep until further notice

    def next_due(self) -> float:
        """When :meth:`tick` next has work (monotonic s).

        The next streamed frame, or a ramp tick while the setpoint ramps; ``math.inf`` when idle
        (polls are answered as they arrive, and advance the model exactly).
        """
        with self._lock:
            due = self._next_stream if self._streaming else math.inf
            if self._setpoint != self._requested and self._last_t is not None:
                due = min(due, self._last_t + RAMP_TICK_S)
            return due

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        """The server's wake-up, called when streaming starts from another thread."""
        with self._lock:
            self._waker = waker

    def receive(self, data: bytes, now: float) -> bytes:
        """Consume host bytes; answer each complete line."""
        out = bytearray()
        with self._lock:
            self._advance(now)
            self._buf += data
            while b'\r' in self._buf:
                line, _, rest = bytes(self._buf).partition(b'\r')
                self._buf = bytearray(rest)
                out += self._answer(line.decode('ascii', errors='replace').strip(' \n'), now)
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
        if self._locked:
            codes.append('LCK')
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
        if self._last_t is not None and self._setpoint != self._requested:
            step = self.ramp_rate * max(0.0, now - self._last_t)
            gap = self._requested - self._setpoint
            self._setpoint = self._requested if abs(gap) <= step else (
                self._setpoint + math.copysign(step, gap))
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

    def _frame_text(self, uid: str) -> str:
        cols = [f'{self._pressure:+07.2f}', f'{self._setpoint:+07.2f}']
        if self.valve_drive_column:
            cols.append(f'{self._valve_drive():+07.2f}')
        return ' '.join([uid, *cols, *self._status()])

    def _valve_drive(self) -> float:
        error = abs(self._setpoint - self._pressure)
        return 0.0 if self._hold == 'closed' else min(100.0, error * 20.0)

    def _line(self, text: str) -> bytes:
        return (b'\x00' if self.leading_nul else b'') + (text + '\r').encode('ascii')

    def _frame(self) -> bytes:
        return self._line(self._frame_text(self.unit_id))

    def _rejected(self) -> bytes:
        return self._line(f'{self.unit_id} ?')

    def _table(self) -> bytes:
        uid = self.unit_id
        label = self.unit_label
        p_name = 'Abs Press' if self._absolute else 'Gauge Press'
        s_name = 'Abs Press Setpt' if self._absolute else 'Gauge Press Setpt'
        code = self._unit_code
        rows = [
            f'{uid} D00 ID_ NAME______________________ TYPE_______ WIDTH NOTES___________________',
            f'{uid} D01 700 Unit ID                    string          1',
            f'{uid} D02 {ALICAT_STATISTICS[p_name]:03d} {p_name:<26} s decimal     7/2 '
            f'{code:03d} 02 {label}',
            f'{uid} D03 {ALICAT_STATISTICS[s_name]:03d} {s_name:<26} s decimal     7/2 '
            f'{code:03d} 02 {label}',
        ]
        if self.valve_drive_column:
            rows.append(f'{uid} D04 013 {"Valve Drive":<26} s decimal     7/2 063 02 %')
        n = len(rows)
        for i, flag in enumerate(('HLD', 'LCK', 'POV', 'OPL')):
            rows.append(f'{uid} D{n + i:02d} 702 {"*Status":<26} string          3 {flag}')
        return b''.join(self._line(r) for r in rows)

    def _manufacturing(self) -> bytes:
        uid = self.unit_id
        rows = ['ALICAT SCIENTIFIC', 'www.alicat.com', 'Ph   520-290-6060', 'info@alicat.com',
                f'Model Number {self.model}', f'Serial Number {self.serial_number}',
                'Date Manufactured 03/02/2025', 'Date Calibrated   03/02/2025',
                'Calibrated By     EM', f'Software Revision {self.firmware.split()[0]}']
        return b''.join(self._line(f'{uid}  M{i:02d} {row}') for i, row in enumerate(rows))

    def _control_statistic(self) -> int:
        return ALICAT_STATISTICS['Abs Press Setpt' if self._absolute else 'Gauge Press Setpt']

    def _set(self, text: str) -> bool:
        try:
            value = float(text)
        except ValueError:
            return False
        if not math.isfinite(value) or not self.range_low <= value <= self.range_high:
            return False
        self._request(value)
        return True

    def _request(self, value: float) -> None:
        self._requested = value
        if self.ramp_rate == 0.0:
            self._setpoint = value

    def _answer(self, line: str, now: float) -> bytes:
        if not line:
            return b''
        append_bounded(self.received, line)
        if line.startswith('@@'):  # '@@ <id>': a STREAMING device (id '@') stops, takes <id>
            new_id = line[2:].strip().upper()
            if self._streaming and len(new_id) == 1 and new_id.isalpha():
                self._streaming = False
                self.unit_id = new_id
            return b''  # addressed to '@': a device that is not streaming ignores it
        if line[0].upper() != self.unit_id:
            return b''  # another unit on the line
        if self._streaming:
            return b''  # a streaming device does not answer prompts
        body = line[1:].upper()
        if body == '':
            return self._frame()
        if body.replace(' ', '') == '@@':  # 'A@ @': start streaming
            self._streaming = True
            self._next_stream = now
            return b''
        if body[0].isdigit():
            if not body.isdigit():
                return self._rejected()
            self._request(int(body) / 64000.0 * self.full_scale)
            return self._frame()
        if body.startswith('$$'):
            return self._dollar(body[2:])
        return self._command(body)

    def _dollar(self, body: str) -> bytes:
        # The GP dialect's '$$' prefix (numat/alicat driver.py: $$L, $$U, $$H, $$C).
        if body == 'L':
            self._locked = True
            return self._frame()
        if body == 'U':
            self._locked = False
            return self._frame()
        if body == 'H':
            self._hold = 'position'
            return self._frame()
        return self._command(body)

    def _command(self, body: str) -> bytes:
        uid = self.unit_id
        if body.startswith('LS'):
            if not self.supports_ls:
                return b''
            arg = body[2:].strip()
            if arg and not self._set(arg):
                return self._rejected()
            return self._line(f'{uid} {self._setpoint:+07.2f} {self._requested:+07.2f} '
                              f'{self._unit_code} {self.unit_label}')
        if body == 'LV':
            return self._line(f'{uid} {self._control_statistic()}')
        if body.startswith('LV '):
            return self._line(f'{uid} {self._control_statistic()}') if (
                body[3:].strip() == str(self._control_statistic())) else self._rejected()
        if body.startswith('S') and not body.startswith('SR'):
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
        if body == '??M*':
            return self._manufacturing()
        if body == 'VE':
            return self._line(f'{uid}   {self.firmware}')
        if body.startswith('FPF'):
            stat = body[3:].strip()
            if stat.isdigit() and int(stat) in ALICAT_STATISTICS.values() and int(stat) != 13:
                return self._line(f'{uid} {self.full_scale:+07.2f} {self._unit_code} '
                                  f'{self.unit_label}')
            return self._rejected()
        if body == 'VD':
            drive = f'{self._valve_drive():06.2f}'
            extra = ' 000.00 000.00 000.00' if self.dialect.name == 'v10' else ''
            return self._line(f'{uid} {drive}{extra}')
        if body == 'R122':
            return self._line(f'{uid}   122 = {self._control_statistic()}')
        if body.startswith('W122='):
            value = body[5:].strip()
            if value != str(self._control_statistic()):
                return self._rejected()  # a pressure controller cannot control flow
            return self._line(f'{uid}   122 = {value}')
        return b''  # unsupported: a real device may stay silent
