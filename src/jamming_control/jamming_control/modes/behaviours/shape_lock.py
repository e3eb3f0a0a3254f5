"""Shape lock and unlock: pressurize the actuator, jam its structure, vent it."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from jamming_sim.rig_description import RigDescription

from jamming_control.errors import LimitError
from jamming_control.modes.behaviours._text import _kpa
from jamming_control.modes.behaviours.base import (
    _NO_HOLDS,
    Behaviour,
    Outcome,
    _or_default,
    _positive,
    _Script,
    _vacuum_for_lines,
)
from jamming_control.modes.calibrated_timing import pump_timeout_s, vent_timeout_s
from jamming_control.modes.machine import Mode


class ShapeLockBehaviour(Behaviour):
    """Shape lock: pressurize the actuator, settle, jam its structure, vent the actuator.

    Phases: ``pressurize``, ``settle``, ``jam``, ``vent_actuator`` (lock) or ``release``
    (unlock). Success leaves LOCKED with the jamming line held (or SOFT). ``timeout_s`` applies to
    each phase. Its default (0) is ``behaviour.lock_timeout_s`` for every phase, or on a
    calibrated rig each phase's own timeout predicted from the measured time constants of the
    lines it drives (``phase_timeouts_s``; :mod:`jamming_control.modes.calibrated_timing`);
    ``timeout_s`` is then the longest of them.
    """

    def __init__(
        self,
        rig: RigDescription,
        *,
        unlock: bool = False,
        actuator_pressure_pa: float = 0.0,
        vacuum_pa: float = 0.0,
        settle_time_s: float = 0.0,
        tolerance_pa: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        lock = rig.shape_lock
        super().__init__(rig, (lock.pressure_line, lock.jamming_line), ())
        defaults = rig.behaviour
        self.name = 'shape_unlock' if unlock else 'shape_lock'
        self.unlock = unlock
        self.actuator_line = lock.pressure_line
        self.jamming_line = lock.jamming_line
        pressure = _or_default(actuator_pressure_pa, defaults.lock_actuator_pressure_pa,
                               'actuator_pressure_pa')
        regulator = rig.regulator_of(lock.pressure_line)
        top = min(regulator.range_pa[1], rig.safety.pressure_limit_pa)
        if not 0.0 < pressure <= top:
            raise LimitError(f'actuator_pressure_pa {_kpa(pressure)} is outside 0 .. {_kpa(top)}')
        self.actuator_pressure_pa = pressure
        self.vacuum_pa = _vacuum_for_lines(
            rig, (lock.jamming_line,),
            _or_default(vacuum_pa, defaults.lock_vacuum_pa, 'vacuum_pa'), 'vacuum_pa')
        threshold = defaults.jammed_threshold_pa
        if not unlock and self.vacuum_pa > threshold:
            raise LimitError(f'vacuum_pa {_kpa(self.vacuum_pa)} does not jam the structure '
                             f'(jammed means at most {_kpa(threshold)}): a shape lock needs a '
                             'vacuum that jams')
        settle = _or_default(settle_time_s, defaults.lock_settle_time_s, 'settle_time_s')
        if settle < 0.0:
            raise LimitError(f'settle_time_s must not be negative, got {settle:g} s')
        self.settle_time_s = settle
        self.tolerance_pa = _positive(
            _or_default(tolerance_pa, defaults.lock_tolerance_pa, 'tolerance_pa'),
            'tolerance_pa', 'Pa')
        nominal = defaults.lock_timeout_s
        act, jam = lock.pressure_line, lock.jamming_line
        self.phase_timeouts_s: dict[str, float] = {
            'pressurize': pump_timeout_s(rig, (act,), pressure, self.tolerance_pa, nominal),
            'jam': pump_timeout_s(rig, (jam,), self.vacuum_pa, self.tolerance_pa, nominal),
            'vent_actuator': vent_timeout_s(rig, (act,), nominal),
            'release': vent_timeout_s(rig, (jam, act), nominal),
        }
        if _or_default(timeout_s, 0.0, 'timeout_s') != 0.0:
            given = _positive(timeout_s, 'timeout_s')
            self.phase_timeouts_s = dict.fromkeys(self.phase_timeouts_s, given)
        self.timeout_s = max(self.phase_timeouts_s.values())

    def _script(self) -> _Script:
        act, jam = self.actuator_line, self.jamming_line
        if self.unlock:
            self._enter('release')
            self._vent((jam, act))
            timeout = self.phase_timeouts_s['release']
            while not self._vented((jam, act)):
                if self._phase_elapsed >= timeout:
                    return self._failure(self._vent_timeout((jam, act), timeout), hold=True)
                yield
            return Outcome(True, f'shape unlocked: {jam} and {act} vented', Mode.SOFT,
                           values=self._values())
        self._enter('pressurize')
        self._vent((jam,))
        self._pump((act,), self.actuator_pressure_pa)
        timeout = self.phase_timeouts_s['pressurize']
        while not self._reached((act,), self.actuator_pressure_pa, self.tolerance_pa):
            if self._phase_elapsed >= timeout:
                return self._failure(self._pressure_timeout(
                    (act,), self.actuator_pressure_pa, self.tolerance_pa, timeout), hold=True)
            yield
        self._enter('settle')
        while self._phase_elapsed < self.settle_time_s:
            yield
        self._enter('jam')
        self._pump((jam,), self.vacuum_pa)
        timeout = self.phase_timeouts_s['jam']
        while not self._reached((jam,), self.vacuum_pa, self.tolerance_pa):
            if self._phase_elapsed >= timeout:
                return self._failure(self._pressure_timeout(
                    (jam,), self.vacuum_pa, self.tolerance_pa, timeout), hold=True)
            yield
        self._enter('vent_actuator')
        self._set_holds({jam: self.vacuum_pa})
        self._vent((act,))
        timeout = self.phase_timeouts_s['vent_actuator']
        while not self._vented((act,)):
            if self._phase_elapsed >= timeout:
                return self._failure(self._vent_timeout((act,), timeout), hold=True)
            yield
        return Outcome(True, f'shape locked: {jam} at {_kpa(self.vacuum_pa)}, {act} vented',
                       Mode.LOCKED, values=self._values(),
                       holds=MappingProxyType({jam: self.vacuum_pa}))

    def _values(self) -> Mapping[str, float]:
        if self._obs is None:
            return _NO_HOLDS
        values = {}
        act = self._reading(self.actuator_line)
        jam = self._reading(self.jamming_line)
        if act is not None:
            values['actuator_pressure_pa'] = act
        if jam is not None:
            values['vacuum_pa'] = jam
        return MappingProxyType(values)
