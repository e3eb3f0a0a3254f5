"""The fault monitor: driver errors, limit violations, held lines drifting, held lines leaking."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from jamming_sim.rig_description import LineKind, RigDescription

from jamming_control.characterize.leak import FAULT, LeakAssessment, LeakEstimator
from jamming_control.devices.pressure_sensor import RatiometricSensor
from jamming_control.modes.behaviours._text import _kpa, _with_detail
from jamming_control.modes.behaviours.base import _NO_HOLDS
from jamming_control.modes.behaviours.interlock import (
    safe_state_commands,
)
from jamming_control.modes.calibrated_timing import timing_of
from jamming_control.modes.observation import (
    Command,
    LineObservation,
    Link,
    Observation,
    ValveState,
)

_NO_READINGS: Mapping[str, float] = {}


@dataclass(frozen=True)
class LeakSettings:
    """How the hold monitor judges a held line's leak rate.

    ``warn_factor``: a rate over this multiple of the calibrated baseline warns;
    ``fault_horizon_s``: a rate that loses the hold within this time faults, s;
    ``window_s``: the estimator's sliding window, s (detection takes about one window).
    """

    warn_factor: float = 3.0
    fault_horizon_s: float = 60.0
    window_s: float = 3.0


@dataclass(frozen=True)
class Fault:
    """A detected fault: its cause for the user and the safe-state commands to execute."""

    reason: str
    commands: tuple[Command, ...]


class FaultMonitor:
    """Watches observations for driver errors, limit violations and held lines drifting.

    Driver errors (a device in ``Link.FAULT``) fault at once; a pressure beyond a safety limit by
    more than ``pressure_fault_margin_pa``, a cable tension above ``max_tension_n +
    tension_fault_margin_n``, a held line outside ``hold_band_pa`` of its target, and a held
    line whose leak (:mod:`jamming_control.characterize.leak`, against the calibrated baseline
    of a :class:`~jamming_control.modes.calibrated_timing.CalibratedRig`; ``leak`` settings)
    loses the hold within ``fault_horizon_s`` fault once they persisted
    ``watchdog.fault_debounce_s`` (a leak: one estimator window, ``leak.window_s``).
    Disconnections are not faults here: the node feeds them to the machine as
    DRIVER_DISCONNECTED.
    """

    def __init__(self, rig: RigDescription, leak: LeakSettings | None = None) -> None:
        self._rig = rig
        self._since: dict[str, float] = {}
        self.leak_settings = leak or LeakSettings()
        self._estimators = {
            name: LeakEstimator(name, RatiometricSensor(*spec.sensor.range_pa).resolution_pa,
                                self.leak_settings.window_s)
            for name, spec in rig.lines.items() if spec.sensor is not None}
        self._watched: dict[str, tuple[float, ValveState]] = {}
        #: The latest leak assessment of every line that holds now (line -> assessment).
        self.leaks: dict[str, LeakAssessment] = {}

    def leak_baseline(self, line: str) -> tuple[float, float]:
        """The calibrated leak of ``line``: (rate Pa/s, at pressure Pa); (0, 0) when nominal."""
        timing = timing_of(self._rig, line)
        if timing is None:
            return 0.0, 0.0
        return timing.leak_rate_pa_s, timing.leak_pressure_pa

    def _check_leaks(self, obs: Observation, holds: Mapping[str, float],
                     regulators: Mapping[str, float]) -> dict[str, str]:
        """Feed every held line's estimator; return the leak faults (key -> reason)."""
        rig, settings = self._rig, self.leak_settings
        found: dict[str, str] = {}
        for name, estimator in self._estimators.items():
            target = holds.get(name)
            line = obs.lines.get(name)
            reading = None if line is None else line.reading
            if target is None or line is None or reading is None \
                    or line.valve not in (ValveState.HOLD, ValveState.PRESSURIZE):
                estimator.reset()
                self._watched.pop(name, None)
                self.leaks.pop(name, None)
                continue
            if self._watched.get(name) != (target, line.valve):  # a new hold: start afresh
                estimator.reset()
                self._watched[name] = (target, line.valve)
            regulator = regulators.get(name, math.nan)
            estimator.add(obs.t_s, reading, regulator)
            if rig.lines[name].kind is LineKind.VACUUM:
                lose = abs(rig.behaviour.jammed_threshold_pa)
            else:
                lose = max(abs(target) - rig.behaviour.hold_band_pa, 0.0)
            rate, at = self.leak_baseline(name)
            timing = timing_of(rig, name)
            fed = line.valve is ValveState.PRESSURIZE
            got = estimator.assess(
                rate, at, lose, settings.warn_factor, settings.fault_horizon_s,
                inlet_open=fed,
                inlet_time_constant_s=timing.inlet_time_constant_s if timing else None,
                regulator_offset_pa=timing.regulator_offset_pa if timing else 0.0,
                setpoint_pa=target)
            self.leaks[name] = got
            if got.level == FAULT:
                found[f'leak:{name}'] = got.message
        return found

    def _hold_hint(self, name: str, target: float, line: LineObservation | None,
                   regulator: float) -> str:
        """What a held line that left its band points at: its regulator, or a leak.

        With the inlet open and the regulator's own reading: a regulator short of the target
        by more than ``max(3 sensor counts, 2 %)`` stopped regulating (the chamber follows it);
        one on target means a leak larger than the inlet can feed.
        """
        if line is None or line.valve is not ValveState.PRESSURIZE or not math.isfinite(
                regulator):
            return 'check the line for a leak'
        estimator = self._estimators.get(name)
        counts = 3.0 * (estimator.resolution_pa if estimator is not None else 0.0)
        short = (regulator - target) if target < 0.0 else (target - regulator)
        if short > max(counts, 0.02 * abs(target)):
            return (f'its regulator reads {_kpa(regulator)}: the regulator stopped regulating '
                    '(the chamber follows it), not a leak: check the regulator and its supply')
        return (f'its regulator holds {_kpa(regulator)}: a leak larger than the inlet can feed: '
                'check the line for a leak')

    def check(self, obs: Observation, holds: Mapping[str, float] = _NO_HOLDS,
              regulators: Mapping[str, float] = _NO_READINGS) -> Fault | None:
        """Return the first fault found in ``obs`` (``holds``: line -> gauge Pa), or None.

        ``regulators`` maps lines to their regulator's own reading (gauge Pa); with it (and a
        calibration) a line held with its inlet open gets its fed leak estimated, and a
        regulator that stopped is told apart from a leak. Leak assessments of the held lines
        are kept in :attr:`leaks`; a leak that loses the hold within
        ``LeakSettings.fault_horizon_s`` faults once that lasted ``LeakSettings.window_s``.
        """
        rig = self._rig
        immediate: list[str] = []
        if obs.valve_board is Link.FAULT:
            immediate.append(_with_detail('driver error on valve_board', obs.valve_board_detail))
        for name, spec in rig.lines.items():
            line = obs.lines.get(name)
            if line is not None and line.link is Link.FAULT:
                immediate.append(_with_detail(f'driver error on {spec.regulator} (line {name})',
                                              line.detail))
        for name in rig.fingers:
            finger = obs.fingers.get(name)
            if finger is not None and finger.link is Link.FAULT:
                immediate.append(_with_detail(f'driver error on finger {name} drive',
                                              finger.detail))
        if immediate:
            return Fault('; '.join(dict.fromkeys(immediate)), safe_state_commands(rig))

        found: dict[str, str] = {}
        safety = rig.safety
        for name in rig.lines:
            line = obs.lines.get(name)
            reading = None if line is None else line.reading
            if reading is None:
                continue
            if reading < safety.vacuum_limit_pa - safety.pressure_fault_margin_pa:
                found[f'limit:{name}'] = (f'{name} at {_kpa(reading)} is beyond the vacuum limit '
                                          f'{_kpa(safety.vacuum_limit_pa)}')
            elif reading > safety.pressure_limit_pa + safety.pressure_fault_margin_pa:
                found[f'limit:{name}'] = (f'{name} at {_kpa(reading)} is above the pressure '
                                          f'limit {_kpa(safety.pressure_limit_pa)}')
            target = holds.get(name)
            if target is not None and abs(reading - target) > rig.behaviour.hold_band_pa:
                word = 'vacuum' if target < 0.0 else 'pressure'
                found[f'hold:{name}'] = (
                    f'{word} on {name} drifted to {_kpa(reading)}, outside the '
                    f'{rig.behaviour.hold_band_pa / 1000.0:.1f} kPa hold band around '
                    f'{_kpa(target)}: ' + self._hold_hint(name, target, line,
                                                          regulators.get(name, math.nan)))
        for name, finger_spec in rig.fingers.items():
            finger = obs.fingers.get(name)
            limit = finger_spec.max_tension_n + safety.tension_fault_margin_n
            if finger is not None and finger.tension_n > limit:
                found[f'tension:{name}'] = (f'finger {name} cable tension '
                                            f'{finger.tension_n:.1f} N is over its {limit:.1f} N '
                                            'fault limit')
        found.update(self._check_leaks(obs, holds, regulators))
        for key in list(self._since):
            if key not in found:
                del self._since[key]
        due = []
        for key, reason in found.items():
            since = self._since.setdefault(key, obs.t_s)
            # A leak faults once it lasted a whole estimator window: its rate in the message is
            # then measured on samples all taken after the leak began.
            debounce = (self.leak_settings.window_s if key.startswith('leak:')
                        else rig.watchdog.fault_debounce_s)
            if obs.t_s - since >= debounce:
                due.append(reason)
        if due:
            return Fault('; '.join(due), safe_state_commands(rig))
        return None
