"""Jam and unjam: pump the fingers' jamming lines down (or vent them) and wait."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType

from jamming_sim.rig_description import RigDescription

from jamming_control.modes.behaviours._text import _kpa
from jamming_control.modes.behaviours.base import (
    _NO_HOLDS,
    Behaviour,
    Outcome,
    _or_default,
    _positive,
    _Script,
    _select_fingers,
    _vacuum_for_lines,
)
from jamming_control.modes.calibrated_timing import pump_timeout_s, vent_timeout_s
from jamming_control.modes.machine import Mode


class JamBehaviour(Behaviour):
    """Jam (pump down) or unjam (vent) fingers' jamming lines and wait until reached.

    Phases: ``pump_down`` (or ``vent``). Success leaves JAMMED with the lines held at the target
    (or SOFT). Failure (timeout) puts the lines on HOLD and leaves HOLD. The default timeout
    (``timeout_s`` 0) is ``behaviour.jam_timeout_s`` / ``vent_timeout_s``, or on a calibrated
    rig the one its measured time constants predict
    (:mod:`jamming_control.modes.calibrated_timing`).
    """

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str] = (),
        *,
        unjam: bool = False,
        vacuum_pa: float = 0.0,
        tolerance_pa: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        names = _select_fingers(rig, fingers)
        lines = [rig.fingers[f].line for f in names]
        super().__init__(rig, lines, ())
        defaults = rig.behaviour
        self.name = 'unjam' if unjam else 'jam'
        self.unjam = unjam
        self.finger_names = names
        self.vacuum_pa = 0.0 if unjam else _vacuum_for_lines(
            rig, lines, _or_default(vacuum_pa, defaults.jam_vacuum_pa, 'vacuum_pa'), 'vacuum_pa')
        self.tolerance_pa = _positive(
            _or_default(tolerance_pa, defaults.jam_tolerance_pa, 'tolerance_pa'),
            'tolerance_pa', 'Pa')
        # A calibrated rig predicts the default from the lines' measured time constants.
        nominal = defaults.vent_timeout_s if unjam else defaults.jam_timeout_s
        default_timeout = (
            vent_timeout_s(rig, lines, nominal) if unjam or
            abs(self.vacuum_pa) <= defaults.vent_threshold_pa else
            pump_timeout_s(rig, lines, self.vacuum_pa, self.tolerance_pa, nominal))
        self.timeout_s = _positive(_or_default(timeout_s, default_timeout, 'timeout_s'),
                                   'timeout_s')

    def _script(self) -> _Script:
        lines = self._lines
        if self.unjam or abs(self.vacuum_pa) <= self.rig.behaviour.vent_threshold_pa:
            self._enter('vent')
            self._vent(lines)
            while not self._vented(lines):
                if self._elapsed >= self.timeout_s:
                    return self._failure(self._vent_timeout(lines, self.timeout_s), hold=True)
                yield
            return Outcome(True, f'vented {", ".join(lines)}', Mode.SOFT, values=self._values())
        self._enter('pump_down')
        self._pump(lines, self.vacuum_pa)
        while not self._reached(lines, self.vacuum_pa, self.tolerance_pa):
            if self._elapsed >= self.timeout_s:
                return self._failure(self._pressure_timeout(
                    lines, self.vacuum_pa, self.tolerance_pa, self.timeout_s), hold=True)
            yield
        holds = dict.fromkeys(lines, self.vacuum_pa)
        return Outcome(True, f'jammed {", ".join(lines)} at {_kpa(self.vacuum_pa)} in '
                       f'{self._elapsed:.2f} s', Mode.JAMMED, values=self._values(),
                       holds=MappingProxyType(holds))

    def _values(self) -> Mapping[str, float]:
        if self._obs is None:
            return _NO_HOLDS
        readings = [self._reading(line) for line in self._lines]
        known = [r for r in readings if r is not None]
        # The least evacuated line is the one that limits the stiffness.
        return MappingProxyType({'vacuum_pa': max(known)} if known else {})
