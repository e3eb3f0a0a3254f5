"""The rig description's validating parser.

:func:`jamming_sim.rig_description.parse_rig_description` is its entry point: a mapping in, a
frozen :class:`~jamming_sim.rig_specs.RigDescription` out, or
:class:`~jamming_sim.errors.RigConfigError` naming the source, the key path and what was expected.

Thread-safety: a parser is used once, by one thread; it keeps no state beyond that call.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, NoReturn

from jamming_control.devices.capabilities import NUMATO_BOARDS, numato_board

from jamming_sim.errors import RigConfigError
from jamming_sim.rig_specs import (
    BehaviourDefaults,
    CanSpec,
    ChamberSensorSpec,
    FingerSpec,
    JammingStructureSpec,
    LineKind,
    LineSpec,
    PneumaticLineSpec,
    PneumaticsSpec,
    RegulatorSpec,
    RigDescription,
    SafetyLimits,
    ShapeLockSpec,
    SimFingerSpec,
    SimObjectSpec,
    SimSpec,
    ValveBoardSpec,
    ValveState,
    WatchdogSpec,
)

_BAUD_RATES = (9600, 19200, 38400, 57600, 115200)
_CAN_BITRATES = (125_000, 250_000, 500_000, 1_000_000)
_CAN_INTERFACES = ('socketcan', 'virtual', 'slcan')
# Pressure unit labels as Alicat devices print them (case-insensitive), optionally with a G
# (gauge), A (absolute) or V (vacuum) suffix.
_UNIT_BASES = (
    'PA',
    'HPA',
    'KPA',
    'MPA',
    'MBAR',
    'BAR',
    'PSI',
    'ATM',
    'TORR',
    'MMHG',
    'INHG',
    'INH2O',
    'CMH2O',
    'GCM2',
    'KGCM2',
)



def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


class _Section:
    """A mapping being read; tracks consumed keys so leftovers are reported as unknown."""

    def __init__(self, parser: RigParser, data: object, path: str) -> None:
        self.parser = parser
        self.path = path
        if not isinstance(data, Mapping):
            parser.fail(path, 'a mapping', data)
        self.data: Mapping[Any, Any] = data
        for key in data:
            if not isinstance(key, str):
                parser.fail(path, 'string keys', key)
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f'{self.path}.{name}' if self.path else name

    def has(self, name: str) -> bool:
        self.used.add(name)  # an optional key is a known key, whether present or not
        return name in self.data

    def raw(self, name: str) -> object:
        self.used.add(name)
        if name not in self.data:
            self.parser.fail_missing(self.key(name))
        return self.data[name]

    def section(self, name: str) -> _Section:
        return _Section(self.parser, self.raw(name), self.key(name))

    def named_sections(self, name: str) -> list[tuple[str, _Section]]:
        """Return the entries of a name -> section mapping (at least one, identifier names)."""
        outer = self.section(name)
        if not outer.data:
            self.parser.fail(outer.path, 'at least one entry', dict(outer.data))
        items = []
        for entry in outer.data:
            if not str(entry).isidentifier():
                self.parser.fail(outer.key(entry), 'a name of letters, digits and _', entry)
            items.append((entry, outer.section(entry)))
        return items

    def number(
        self,
        name: str,
        lo: float | None = None,
        hi: float | None = None,
        *,
        lo_open: bool = False,
        hi_open: bool = False,
    ) -> float:
        return self.parser.number(
            self.raw(name), self.key(name), lo, hi, lo_open=lo_open, hi_open=hi_open
        )

    def integer(self, name: str, lo: int, hi: int) -> int:
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            self.parser.fail(self.key(name), f'an integer in [{lo}, {hi}]', value)
        return value

    def string(self, name: str) -> str:
        value = self.raw(name)
        if not isinstance(value, str) or not value.strip():
            self.parser.fail(self.key(name), 'a non-empty string', value)
        return value

    def choice(self, name: str, options: Sequence[object]) -> Any:
        value = self.raw(name)
        if isinstance(value, bool) or value not in options:
            shown = ', '.join(str(o) for o in options)
            self.parser.fail(self.key(name), f'one of {shown}', value)
        return value

    def pair(self, name: str, lo: float, hi: float) -> tuple[float, float]:
        value = self.raw(name)
        key = self.key(name)
        if not isinstance(value, list) or len(value) != 2:
            self.parser.fail(key, '[min, max]: a list of two numbers', value)
        first = self.parser.number(value[0], f'{key}[0]', lo, hi)
        second = self.parser.number(value[1], f'{key}[1]', lo, hi)
        if not first < second:
            self.parser.fail(key, '[min, max] with min < max', value)
        return (first, second)

    def done(self) -> None:
        unknown = [k for k in self.data if k not in self.used]
        if unknown:
            known = ', '.join(sorted(self.used))
            self.parser.fail(
                self.key(unknown[0]), f'no such key (known here: {known})', self.data[unknown[0]]
            )


class RigParser:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, expected: str, got: object) -> NoReturn:
        where = path or '<top level>'
        raise RigConfigError(f'{self.source}: {where}: expected {expected}, got {_show(got)}')

    def fail_missing(self, path: str) -> NoReturn:
        raise RigConfigError(f'{self.source}: {path}: required key is missing')

    def number(
        self,
        value: object,
        path: str,
        lo: float | None,
        hi: float | None,
        *,
        lo_open: bool = False,
        hi_open: bool = False,
    ) -> float:
        if isinstance(value, str) and _looks_numeric(value):
            self.fail(path, 'a number (YAML reads an exponent without a sign as text: write '
                      'e.g. 6.0e+9)', value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, 'a number', value)
        number = float(value)
        if not math.isfinite(number):
            self.fail(path, 'a finite number', value)
        low_ok = lo is None or (number > lo if lo_open else number >= lo)
        high_ok = hi is None or (number < hi if hi_open else number <= hi)
        if not (low_ok and high_ok):
            left = '(' if lo_open else '['
            right = ')' if hi_open else ']'
            low = '-inf' if lo is None else f'{lo:g}'
            high = 'inf' if hi is None else f'{hi:g}'
            self.fail(path, f'a number in {left}{low}, {high}{right}', value)
        return number

    # ----------------------------------------------------------------------------------------

    def rig(self, data: object) -> RigDescription:
        top = _Section(self, data, '')
        name = top.string('name')
        ambient = top.number('ambient_pressure_pa', 50_000.0, 110_000.0)
        run_dir = top.string('run_dir') if top.has('run_dir') else None
        top.used.add('run_dir')

        regulators: dict[str, RegulatorSpec] = {}
        for reg_name, sec in top.named_sections('regulators'):
            regulators[reg_name] = self.regulator(reg_name, sec, ambient, run_dir)

        board = self.valve_board(top.section('valve_board'), run_dir)

        lines: dict[str, LineSpec] = {}
        channel_owner: dict[int, str] = {}
        adc_owner: dict[int, str] = {}
        for line_name, sec in top.named_sections('lines'):
            line = self.line(line_name, sec, regulators, board)
            if line.sensor is not None:
                adc_key = f'{sec.key("sensor")}.adc_channel'
                if line.sensor.adc_channel in adc_owner:
                    self.fail(adc_key, f'an analog input no other sensor uses '
                              f'({adc_owner[line.sensor.adc_channel]} has it)',
                              line.sensor.adc_channel)
                adc_owner[line.sensor.adc_channel] = adc_key
            for attr in ('inlet_channel', 'exhaust_channel'):
                channel = getattr(line, attr)
                key = sec.key(attr)
                if channel in channel_owner:
                    self.fail(
                        key,
                        f'a relay channel no other valve uses ({channel_owner[channel]} has it)',
                        channel,
                    )
                channel_owner[channel] = key
            lines[line_name] = line

        can_sec = top.section('can')
        interface = can_sec.choice('interface', _CAN_INTERFACES)
        if interface == 'slcan':
            channel = self.port(can_sec, run_dir, 'channel')
        else:
            channel = can_sec.string('channel')
        can = CanSpec(
            interface=interface, channel=channel, bitrate=can_sec.choice('bitrate', _CAN_BITRATES)
        )
        can_sec.done()

        fingers: dict[str, FingerSpec] = {}
        node_owner: dict[int, str] = {}
        line_owner: dict[str, str] = {}
        for finger_name, sec in top.named_sections('fingers'):
            finger = self.finger(finger_name, sec, lines)
            if finger.node_id in node_owner:
                self.fail(
                    sec.key('node_id'),
                    f'a CAN node id no other finger uses ({node_owner[finger.node_id]} has it)',
                    finger.node_id,
                )
            node_owner[finger.node_id] = sec.key('node_id')
            if finger.line in line_owner:
                self.fail(
                    sec.key('line'),
                    f'a jamming line no other finger uses ({line_owner[finger.line]} has it)',
                    finger.line,
                )
            line_owner[finger.line] = sec.key('line')
            fingers[finger_name] = finger

        lock_sec = top.section('shape_lock')
        shape_lock = ShapeLockSpec(
            pressure_line=self.line_ref(lock_sec, 'pressure_line', lines, LineKind.PRESSURE),
            jamming_line=self.line_ref(lock_sec, 'jamming_line', lines, LineKind.VACUUM),
            actuator_length_m=lock_sec.number('actuator_length_m', 0.0, 1.0, lo_open=True),
            jamming=self.structure(lock_sec.section('jamming')),
        )
        if shape_lock.jamming_line in line_owner:
            self.fail(
                lock_sec.key('jamming_line'),
                f'a vacuum line no finger uses ({line_owner[shape_lock.jamming_line]} has it)',
                shape_lock.jamming_line,
            )
        lock_sec.done()

        safety = self.safety(top.section('safety'), ambient)
        behaviour = self.behaviour(
            top.section('behaviour'), regulators, lines, fingers, shape_lock, safety, ambient
        )

        wd_sec = top.section('watchdog')
        watchdog = WatchdogSpec(
            observation_timeout_s=wd_sec.number('observation_timeout_s', 0.0, 60.0, lo_open=True),
            heartbeat_timeout_s=wd_sec.number('heartbeat_timeout_s', 0.0, 60.0, lo_open=True),
            fault_debounce_s=wd_sec.number('fault_debounce_s', 0.0, 10.0),
            reconnect_backoff_max_s=wd_sec.number(
                'reconnect_backoff_max_s', 0.0, 600.0, lo_open=True
            ),
        )
        wd_sec.done()

        sim = self.sim(top.section('sim'), lines, fingers) if top.has('sim') else None
        top.used.add('sim')
        top.done()
        return RigDescription(
            source=self.source,
            name=name,
            ambient_pressure_pa=ambient,
            run_dir=run_dir,
            regulators=_frozen(regulators),
            valve_board=board,
            lines=_frozen(lines),
            can=can,
            fingers=_frozen(fingers),
            shape_lock=shape_lock,
            behaviour=behaviour,
            safety=safety,
            watchdog=watchdog,
            sim=sim,
        )

    def port(self, sec: _Section, run_dir: str | None, name: str = 'port') -> str:
        port = sec.string(name)
        if port.startswith('/') or '://' in port:
            return port
        if run_dir is None:
            self.fail(
                sec.key(name), 'an absolute path or URL (a relative port needs run_dir)', port
            )
        return os.path.join(run_dir, port)

    def regulator(
        self, name: str, sec: _Section, ambient: float, run_dir: str | None
    ) -> RegulatorSpec:
        kind = LineKind[sec.choice('kind', ('vacuum', 'pressure')).upper()]
        unit_id = sec.string('unit_id')
        if len(unit_id) != 1 or not ('A' <= unit_id <= 'Z'):
            self.fail(sec.key('unit_id'), 'one upper-case letter A-Z', unit_id)
        units = sec.string('device_units')
        base = units.upper()
        if base not in _UNIT_BASES and base[-1:] in ('G', 'A', 'V'):
            base = base[:-1]
        if base not in _UNIT_BASES:
            self.fail(
                sec.key('device_units'),
                'a pressure unit label such as PSIG, kPa, mbar, inHgV',
                units,
            )
        if kind is LineKind.VACUUM:
            range_pa = sec.pair('range_pa', -ambient, 0.0)
        else:
            range_pa = sec.pair('range_pa', 0.0, 1e6)
        spec = RegulatorSpec(
            name=name,
            kind=kind,
            port=self.port(sec, run_dir),
            baud=sec.choice('baud', _BAUD_RATES),
            unit_id=unit_id,
            device_units=units,
            range_pa=range_pa,
            poll_rate_hz=sec.number('poll_rate_hz', 0.0, 200.0, lo_open=True),
            command_timeout_s=sec.number('command_timeout_s', 0.0, 10.0, lo_open=True),
        )
        sec.done()
        return spec

    def valve_board(self, sec: _Section, run_dir: str | None) -> ValveBoardSpec:
        model = sec.choice('model', tuple(NUMATO_BOARDS))
        relays = NUMATO_BOARDS[model].relays
        if sec.has('channels'):
            channels = sec.integer('channels', 1, 64)
            if channels != relays:
                self.fail(sec.key('channels'), f'{relays}, the relays of a {model} (or leave '
                          'channels out)', channels)
        spec = ValveBoardSpec(
            model=model,
            port=self.port(sec, run_dir),
            baud=sec.choice('baud', _BAUD_RATES),
            channels=relays,
            poll_rate_hz=sec.number('poll_rate_hz', 0.0, 100.0, lo_open=True),
            command_timeout_s=sec.number('command_timeout_s', 0.0, 10.0, lo_open=True),
        )
        sec.done()
        return spec

    def line(
        self,
        name: str,
        sec: _Section,
        regulators: Mapping[str, RegulatorSpec],
        board: ValveBoardSpec,
    ) -> LineSpec:
        kind = LineKind[sec.choice('kind', ('vacuum', 'pressure')).upper()]
        regulator = sec.string('regulator')
        if regulator not in regulators:
            self.fail(
                sec.key('regulator'), f'a regulator name ({", ".join(regulators)})', regulator
            )
        if regulators[regulator].kind is not kind:
            self.fail(
                sec.key('regulator'),
                f'a {kind.name.lower()} regulator '
                f'({regulator} is {regulators[regulator].kind.name.lower()})',
                regulator,
            )
        last = board.channels - 1
        inlet = sec.integer('inlet_channel', 0, last)
        exhaust = sec.integer('exhaust_channel', 0, last)
        state = sec.choice('safe_state', ('PRESSURIZE', 'HOLD', 'VENT'))
        sensor = None
        if sec.has('sensor'):
            sensor_sec = sec.section('sensor')
            adc_key = sensor_sec.key('adc_channel')
            adc_channel = sensor_sec.integer('adc_channel', 0, 63)
            problem = numato_board(board.model).adc_problem(adc_channel)
            if problem is not None:
                raise RigConfigError(f'{self.source}: {adc_key}: {problem}')
            sensor = ChamberSensorSpec(
                adc_channel=adc_channel,
                range_pa=sensor_sec.pair('range_pa', -110_000.0, 1.0e7),
            )
            sensor_sec.done()
        spec = LineSpec(
            name=name,
            kind=kind,
            regulator=regulator,
            inlet_channel=inlet,
            exhaust_channel=exhaust,
            safe_state=ValveState[state],
            sensor=sensor,
        )
        sec.done()
        return spec

    def line_ref(
        self, sec: _Section, key: str, lines: Mapping[str, LineSpec], kind: LineKind
    ) -> str:
        name = sec.string(key)
        if name not in lines:
            self.fail(sec.key(key), f'a line name ({", ".join(lines)})', name)
        if lines[name].kind is not kind:
            self.fail(
                sec.key(key),
                f'a {kind.name.lower()} line ({name} is {lines[name].kind.name.lower()})',
                name,
            )
        return name

    def structure(self, sec: _Section) -> JammingStructureSpec:
        spec = JammingStructureSpec(
            n_layers=sec.integer('n_layers', 1, 200),
            stacks=sec.integer('stacks', 1, 20),
            gap_m=sec.number('gap_m', 0.0, 0.1),
            strip_width_m=sec.number('strip_width_m', 0.0, 1.0, lo_open=True),
            strip_thickness_m=sec.number('strip_thickness_m', 0.0, 0.01, lo_open=True),
            strip_length_m=sec.number('strip_length_m', 0.0, 1.0, lo_open=True),
            youngs_modulus_pa=sec.number('youngs_modulus_pa', 0.0, 1e13, lo_open=True),
            poisson_ratio=sec.number('poisson_ratio', 0.0, 0.5, hi_open=True),
            friction_coefficient=sec.number('friction_coefficient', 0.0, 2.0, lo_open=True),
        )
        sec.done()
        return spec

    def finger(self, name: str, sec: _Section, lines: Mapping[str, LineSpec]) -> FingerSpec:
        node_id = sec.integer('node_id', 0, 63)
        line = self.line_ref(sec, 'line', lines, LineKind.VACUUM)
        limits = sec.pair('travel_limits_m', -1.0, 1.0)
        home = sec.number('home_travel_m', limits[0], limits[1])
        substrate = None
        if sec.has('substrate_bending_stiffness_nm2'):
            substrate = sec.number('substrate_bending_stiffness_nm2', 0.0, None, lo_open=True)
        sec.used.add('substrate_bending_stiffness_nm2')
        spec = FingerSpec(
            name=name,
            node_id=node_id,
            line=line,
            travel_per_motor_rev_m=sec.number('travel_per_motor_rev_m', 0.0, 0.1, lo_open=True),
            torque_to_tension_n_per_nm=sec.number(
                'torque_to_tension_n_per_nm', 0.0, 1e6, lo_open=True
            ),
            travel_limits_m=limits,
            max_tension_n=sec.number('max_tension_n', 0.0, 1000.0, lo_open=True),
            home_travel_m=home,
            max_speed_m_s=sec.number('max_speed_m_s', 0.0, 1.0, lo_open=True),
            fingertip_radius_m=sec.number('fingertip_radius_m', 0.0, 0.1, lo_open=True),
            jamming=self.structure(sec.section('jamming')),
            substrate_bending_stiffness_nm2=substrate,
        )
        sec.done()
        return spec

    def safety(self, sec: _Section, ambient: float) -> SafetyLimits:
        spec = SafetyLimits(
            vacuum_limit_pa=sec.number('vacuum_limit_pa', -ambient, 0.0, hi_open=True),
            pressure_limit_pa=sec.number('pressure_limit_pa', 0.0, 1e6, lo_open=True),
            pressure_fault_margin_pa=sec.number(
                'pressure_fault_margin_pa', 0.0, 1e5, lo_open=True
            ),
            tension_fault_margin_n=sec.number('tension_fault_margin_n', 0.0, 1000.0),
            max_cable_speed_m_s=sec.number('max_cable_speed_m_s', 0.0, 1.0, lo_open=True),
        )
        sec.done()
        return spec

    def behaviour(
        self,
        sec: _Section,
        regulators: Mapping[str, RegulatorSpec],
        lines: Mapping[str, LineSpec],
        fingers: Mapping[str, FingerSpec],
        shape_lock: ShapeLockSpec,
        safety: SafetyLimits,
        ambient: float,
    ) -> BehaviourDefaults:
        def vacuum(key: str, line: str) -> float:
            lo, hi = regulators[lines[line].regulator].range_pa
            lo = max(lo, safety.vacuum_limit_pa)
            return sec.number(key, lo, min(hi, 0.0), hi_open=True)

        def pressure(key: str, line: str) -> float:
            lo, hi = regulators[lines[line].regulator].range_pa
            return sec.number(key, max(lo, 0.0), min(hi, safety.pressure_limit_pa), lo_open=True)

        first_line = next(iter(fingers.values())).line
        min_tension = min(f.max_tension_n for f in fingers.values())
        max_travel = min(f.travel_limits_m[1] - f.home_travel_m for f in fingers.values())
        max_speed = min(safety.max_cable_speed_m_s, *(f.max_speed_m_s for f in fingers.values()))
        jam_vacuum = vacuum('jam_vacuum_pa', first_line)
        for finger in fingers.values():
            lo, _ = regulators[lines[finger.line].regulator].range_pa
            if jam_vacuum < lo:
                self.fail(
                    sec.key('jam_vacuum_pa'),
                    f'a vacuum within the range of {finger.line}',
                    jam_vacuum,
                )
        jam_tolerance = sec.number('jam_tolerance_pa', 0.0, 50_000.0, lo_open=True)
        threshold = sec.number('jammed_threshold_pa', -ambient, 0.0, hi_open=True)
        if threshold < jam_vacuum + jam_tolerance:
            self.fail(
                sec.key('jammed_threshold_pa'),
                'a threshold a reached jam vacuum passes '
                f'(>= jam_vacuum_pa + jam_tolerance_pa = {jam_vacuum + jam_tolerance:g})',
                threshold,
            )
        spec = BehaviourDefaults(
            jam_vacuum_pa=jam_vacuum,
            jam_tolerance_pa=jam_tolerance,
            jam_timeout_s=sec.number('jam_timeout_s', 0.0, 600.0, lo_open=True),
            jammed_threshold_pa=threshold,
            vent_threshold_pa=sec.number('vent_threshold_pa', 0.0, -threshold / 2.0, lo_open=True),
            vent_timeout_s=sec.number('vent_timeout_s', 0.0, 600.0, lo_open=True),
            lock_actuator_pressure_pa=pressure(
                'lock_actuator_pressure_pa', shape_lock.pressure_line
            ),
            lock_vacuum_pa=vacuum('lock_vacuum_pa', shape_lock.jamming_line),
            lock_settle_time_s=sec.number('lock_settle_time_s', 0.0, 600.0),
            lock_tolerance_pa=sec.number('lock_tolerance_pa', 0.0, 50_000.0, lo_open=True),
            lock_timeout_s=sec.number('lock_timeout_s', 0.0, 600.0, lo_open=True),
            pinch_target_tension_n=sec.number(
                'pinch_target_tension_n', 0.0, min_tension, lo_open=True
            ),
            wrap_target_tension_n=sec.number(
                'wrap_target_tension_n', 0.0, min_tension, lo_open=True
            ),
            grasp_max_travel_m=sec.number('grasp_max_travel_m', 0.0, max_travel, lo_open=True),
            grasp_speed_m_s=sec.number('grasp_speed_m_s', 0.0, max_speed, lo_open=True),
            grasp_timeout_s=sec.number('grasp_timeout_s', 0.0, 600.0, lo_open=True),
            tension_tolerance_n=sec.number('tension_tolerance_n', 0.0, min_tension, lo_open=True),
            tension_confirm_time_s=sec.number('tension_confirm_time_s', 0.0, 10.0),
            tension_confirm_travel_m=sec.number('tension_confirm_travel_m', 0.0, max_travel),
            contact_torque_rise_nm=sec.number('contact_torque_rise_nm', 0.0, 100.0, lo_open=True),
            contact_stall_travel_m=sec.number('contact_stall_travel_m', 0.0, 0.1, lo_open=True),
            contact_stall_time_s=sec.number('contact_stall_time_s', 0.0, 60.0, lo_open=True),
            hold_band_pa=sec.number('hold_band_pa', 0.0, 100_000.0, lo_open=True),
            release_speed_m_s=sec.number('release_speed_m_s', 0.0, max_speed, lo_open=True),
            release_timeout_s=sec.number('release_timeout_s', 0.0, 600.0, lo_open=True),
            home_tolerance_m=sec.number('home_tolerance_m', 0.0, 0.1, lo_open=True),
            stiffness_timeout_s=sec.number('stiffness_timeout_s', 0.0, 600.0, lo_open=True),
        )
        sec.done()
        return spec

    def sim(self, sec: _Section, lines: Mapping[str, LineSpec],
            fingers: Mapping[str, FingerSpec]) -> SimSpec:
        obj_sec = sec.section('object')
        pos_key = obj_sec.key('position_m')
        position = obj_sec.raw('position_m')
        if not isinstance(position, list) or len(position) != 3:
            self.fail(pos_key, '[x, y, z]: a list of three numbers, m', position)
        xyz = tuple(self.number(v, f'{pos_key}[{i}]', -10.0, 10.0) for i, v in enumerate(position))
        obj = SimObjectSpec(
            shape=obj_sec.choice('shape', ('ball', 'cylinder')),
            diameter_m=obj_sec.number('diameter_m', 0.0, 2.0, lo_open=True),
            position_m=(xyz[0], xyz[1], xyz[2]),
            mass_kg=obj_sec.number('mass_kg', 0.0, 100.0, lo_open=True),
        )
        obj_sec.done()
        pn_sec = sec.section('pneumatics')
        lines_sec = pn_sec.section('lines')
        chambers: dict[str, PneumaticLineSpec] = {}
        for line_name in lines_sec.data:
            if line_name not in lines:
                self.fail(lines_sec.key(line_name), f'a line name ({", ".join(lines)})', line_name)
        for line_name in lines:
            if not lines_sec.has(line_name):
                self.fail_missing(lines_sec.key(line_name))
            ch = lines_sec.section(line_name)
            chambers[line_name] = PneumaticLineSpec(
                volume_m3=ch.number('volume_m3', 0.0, 1.0, lo_open=True),
                leak_conductance_m3_s=ch.number('leak_conductance_m3_s', 0.0, 1.0),
                inlet_conductance_m3_s=self._optional(ch, 'inlet_conductance_m3_s', 1.0),
                exhaust_conductance_m3_s=self._optional(ch, 'exhaust_conductance_m3_s', 1.0),
            )
            ch.done()
        lines_sec.done()
        pneumatics = PneumaticsSpec(
            regulator_time_constant_s=pn_sec.number(
                'regulator_time_constant_s', 0.0, 60.0, lo_open=True
            ),
            valve_switch_time_s=pn_sec.number('valve_switch_time_s', 0.0, 10.0, lo_open=True),
            supply_conductance_m3_s=pn_sec.number(
                'supply_conductance_m3_s', 0.0, 1.0, lo_open=True
            ),
            exhaust_conductance_m3_s=pn_sec.number(
                'exhaust_conductance_m3_s', 0.0, 1.0, lo_open=True
            ),
            lines=_frozen(chambers),
        )
        pn_sec.done()
        sim_fingers: dict[str, SimFingerSpec] = {}
        if sec.has('fingers'):
            f_sec = sec.section('fingers')
            for finger_name in f_sec.data:
                if finger_name not in fingers:
                    self.fail(f_sec.key(finger_name), f'a finger name ({", ".join(fingers)})',
                              finger_name)
                fs = f_sec.section(finger_name)
                slack = fs.number('cable_slack_m', 0.0, 0.05) if fs.has('cable_slack_m') else None
                sim_fingers[finger_name] = SimFingerSpec(
                    cable_stiffness_n_m=self._optional(fs, 'cable_stiffness_n_m', 1e7),
                    cable_slack_m=slack,
                    friction_coefficient=self._optional(fs, 'friction_coefficient', 2.0),
                )
                fs.done()
            f_sec.done()
        sec.used.add('fingers')
        spec = SimSpec(
            seed=sec.integer('seed', 0, 2**32 - 1),
            physics_rate_hz=sec.number('physics_rate_hz', 0.0, 10_000.0, lo_open=True),
            perturbation_force_n=sec.number('perturbation_force_n', 0.0, 1000.0),
            object=obj,
            pneumatics=pneumatics,
            fingers=_frozen(sim_fingers),
        )
        sec.done()
        return spec

    @staticmethod
    def _optional(sec: _Section, name: str, hi: float) -> float | None:
        """An optional number in (0, hi], None when absent."""
        return sec.number(name, 0.0, hi, lo_open=True) if sec.has(name) else None


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _frozen(items: dict[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(items))
