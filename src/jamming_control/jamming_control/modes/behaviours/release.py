"""Release: relax every cable to home, then vent every line and zero the regulators."""

from __future__ import annotations

from jamming_sim.rig_description import RigDescription

from jamming_control.modes.behaviours.base import (
    Behaviour,
    Outcome,
    _or_default,
    _positive,
    _Script,
)
from jamming_control.modes.calibrated_timing import release_timeout_s
from jamming_control.modes.machine import Mode
from jamming_control.modes.observation import (
    CableMode,
    Link,
    MoveCable,
    SetPressure,
    StopCable,
)


class ReleaseBehaviour(Behaviour):
    """Release: relax every cable to home, then vent every line and zero the regulators.

    Phases: ``relax``, ``vent`` (skipped with ``keep_vacuum``). Devices that are not connected
    are skipped and named; the release then fails ("release incomplete: ...") so the machine
    latches a FAULT. With ``keep_vacuum`` the final mode keeps a jammed state (LOCKED when the
    shape-lock line is jammed, JAMMED when a finger line is), else SOFT.
    """

    name = 'release'

    def __init__(self, rig: RigDescription, *, keep_vacuum: bool = False,
                 timeout_s: float = 0.0) -> None:
        super().__init__(rig, tuple(rig.lines), tuple(rig.fingers))
        self.keep_vacuum = keep_vacuum
        # Calibrated rig: never shorter than nominal, longer if its lines vent slower.
        self.timeout_s = _positive(_or_default(
            timeout_s, release_timeout_s(rig, rig.behaviour.release_timeout_s), 'timeout_s'),
            'timeout_s')
        self._skipped: list[str] = []

    def _script(self) -> _Script:
        rig = self.rig
        defaults = rig.behaviour
        final = self._keep_mode() if self.keep_vacuum else Mode.SOFT
        self._enter('relax')
        # Right after a (re)start the drives may not have reported yet: give them the
        # observation timeout before a finger counts as unreadable and is skipped.
        while (any(self._finger(name) is None for name in rig.fingers)
               and self._elapsed < rig.watchdog.observation_timeout_s):
            yield
        moving = []
        for name, spec in rig.fingers.items():
            finger = self._finger(name)
            if finger is None or finger.link is not Link.CONNECTED:
                state = 'no reading' if finger is None else finger.link.name
                self._skipped.append(f'finger {name} cable not relaxed (drive {state})')
                continue
            moving.append(name)
            self._emit(MoveCable(name, CableMode.TRAVEL, spec.home_travel_m, 0.0,
                                 defaults.release_speed_m_s))
        while not all(self._at_home(name) for name in moving):
            for name in list(moving):  # a drive lost while relaxing: skip it, say why, go on
                finger = self._finger(name)
                if finger is None or finger.link is not Link.CONNECTED:
                    state = 'no reading' if finger is None else finger.link.name
                    detail = f': {finger.detail}' if finger is not None and finger.detail else ''
                    self._skipped.append(f'finger {name} drive {state}{detail}: cable not '
                                         'relaxed')
                    moving.remove(name)
            if self._elapsed >= self.timeout_s:
                parts = []
                for name in moving:
                    finger = self._finger(name)
                    if finger is not None and not self._at_home(name):
                        away = abs(finger.travel_m - rig.fingers[name].home_travel_m)
                        parts.append(f'cable on {name} is {away * 1000.0:.1f} mm from home '
                                     f'after the {self.timeout_s:.1f} s timeout')
                return self._release_failure('; '.join(parts) + ' (check the turnbuckle)')
            yield
        if not self.keep_vacuum:
            self._enter('vent')
            lines = list(rig.lines)
            if self.obs.valve_board is not Link.CONNECTED:
                self._skipped.append(f'lines not vented (valve_board {self.obs.valve_board.name})')
            else:
                self._vent(lines)
            for regulator in rig.regulators:
                first = rig.lines_of_regulator(regulator)
                observed = self.obs.lines.get(first[0]) if first else None
                if observed is not None and observed.link is Link.CONNECTED:
                    self._emit(SetPressure(regulator, 0.0))
            checkable = [line for line in lines if self._reading(line) is not None]
            for line in lines:
                if line not in checkable:
                    self._skipped.append(f'{line} venting not verified (no reading)')
            while not self._vented(checkable):
                if self._elapsed >= self.timeout_s:
                    return self._release_failure(self._vent_timeout(checkable, self.timeout_s))
                yield
        if self._skipped:
            return self._release_failure('')
        what = 'cables relaxed' if self.keep_vacuum else 'cables relaxed, lines vented'
        return Outcome(True, f'released: {what}', final, values=self._values())

    def _keep_mode(self) -> Mode:
        threshold = self.rig.behaviour.jammed_threshold_pa

        def jammed(line: str) -> bool:
            reading = self._reading(line)
            return reading is not None and reading <= threshold

        if jammed(self.rig.shape_lock.jamming_line):
            return Mode.LOCKED
        if any(jammed(spec.line) for spec in self.rig.fingers.values()):
            return Mode.JAMMED
        return Mode.SOFT

    def _at_home(self, name: str) -> bool:
        finger = self._finger(name)
        home = self.rig.fingers[name].home_travel_m
        return finger is not None and \
            abs(finger.travel_m - home) <= self.rig.behaviour.home_tolerance_m

    def _release_failure(self, message: str) -> Outcome:
        parts = [p for p in (message, *self._skipped) if p]
        self._emit(*(StopCable(f) for f in self._fingers
                     if (o := self._finger(f)) is not None and o.link is Link.CONNECTED))
        return Outcome(False, 'release incomplete: ' + '; '.join(parts), Mode.FAULT,
                       values=self._values())
