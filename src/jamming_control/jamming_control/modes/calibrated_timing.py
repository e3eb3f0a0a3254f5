"""The calibration in the stack's decisions: the model's mu, timing predictions and timeouts.

A rig description with a calibration (``calibration.yaml`` of ``jamming characterize``, loaded
and checked by :func:`jamming_control.characterize.calibration.load_calibration`) becomes a
:class:`CalibratedRig` (:func:`with_calibration`):

- **mu**: every calibrated finger's ``jamming.friction_coefficient`` is the fitted mu, so each
  ``finger_model(rig.fingers[name])`` of the stack (``set_stiffness``'s vacuum choice, the live
  predicted stiffness of :mod:`jamming_control.modes.finger_view`, the pinch's
  jam-before-lift) predicts with it; ``nominal_mu`` keeps the description's values;
- **timing**: :meth:`CalibratedRig.timing` gives a calibrated line's :class:`LineTiming`, the
  first-order model with dead time the characterization fitted::

      p(t) = p0                                          for t < t_d
      p(t) = p_inf + (p0 - p_inf) exp(-(t - t_d) / tau)   for t >= t_d
      p_inf = setpoint - regulator_offset   (fill; the chamber settles that far off the
                                             regulator), 0 (vent)
      tau = fill_time_constant_s (fill) or exhaust_time_constant_s (vent)

  so a level ``L`` strictly between ``p0`` and ``p_inf`` is reached at
  ``t_d + tau ln((p0 - p_inf) / (L - p_inf))`` and never when it lies beyond ``p_inf``;
- **timeouts** (:func:`pump_timeout_s`, :func:`vent_timeout_s`): a behaviour's default timeout
  for lines that are all calibrated is ``TIMEOUT_FACTOR x`` the predicted time (with the time
  constant ``+ TIMEOUT_SIGMAS`` of its standard error) ``+ TIMEOUT_MARGIN_S``, the largest over
  the lines; from ambient for a pump-down and from the line's most extreme allowed pressure
  (the regulator range within the safety limits) for a vent, so it holds from any start. A
  line without a calibration, or a target its calibration says the chamber never reaches
  (the settled offset is larger than the tolerance), keeps the nominal timeout. A goal's own
  timeout (non-zero) is always used as given. A release (:func:`release_timeout_s`) is never
  given less than its nominal timeout: its failure latches a FAULT, and a rig that vents
  slower than the nominal allowance gets the longer time it needs.

A plain :class:`RigDescription` has no calibration: every function then returns the nominal
values, so the behaviours run as before. Pure (no ROS, no I/O); immutable, thread-safe.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType

from jamming_sim.rig_description import LineKind, RigDescription

from jamming_control.characterize.calibration import Calibration, LineCalibration

__all__ = [
    'TIMEOUT_FACTOR',
    'TIMEOUT_MARGIN_S',
    'TIMEOUT_SIGMAS',
    'CalibratedRig',
    'LineTiming',
    'calibration_of',
    'pump_timeout_s',
    'release_timeout_s',
    'timing_of',
    'vent_timeout_s',
    'with_calibration',
]

#: A calibrated timeout is this many times the predicted time ...
TIMEOUT_FACTOR = 2.0
#: ... plus this much, s (the regulator's own lag, a busy bus, the first valve read-back) ...
TIMEOUT_MARGIN_S = 1.0
#: ... with the time constant taken this many standard errors above its fit.
TIMEOUT_SIGMAS = 3.0


@dataclass(frozen=True)
class LineTiming:
    """The calibrated first-order pneumatics of one line (see the module docstring).

    ``inlet_time_constant_s`` is ``V / G_in`` (the fill time constant without the leak's share:
    ``tau_fill (1 + G_leak / G_in)``), what turns a regulator-to-chamber pressure difference into
    the flow the inlet supplies. ``leak_rate_pa_s`` is the calibrated leak rate at
    ``leak_pressure_pa``.
    """

    line: str
    fill_time_constant_s: float
    fill_time_constant_sigma_s: float
    exhaust_time_constant_s: float
    exhaust_time_constant_sigma_s: float
    dead_time_s: float
    regulator_offset_pa: float
    leak_rate_pa_s: float
    leak_pressure_pa: float
    inlet_time_constant_s: float

    @classmethod
    def from_calibration(cls, line: str, cal: LineCalibration) -> LineTiming:
        """The timing of ``line`` from its calibration entry."""
        ratio = cal.leak_to_inlet_conductance or 0.0
        return cls(line, cal.fill_time_constant_s, cal.fill_time_constant_sigma_s,
                   cal.exhaust_time_constant_s, cal.exhaust_time_constant_sigma_s,
                   cal.dead_time_s, cal.regulator_offset_pa, cal.leak_rate_pa_s,
                   cal.leak_test_pressure_pa, cal.fill_time_constant_s * (1.0 + ratio))

    def settled_pa(self, setpoint_pa: float) -> float:
        """Where the chamber settles with its inlet open at ``setpoint_pa`` (gauge Pa)."""
        return setpoint_pa - self.regulator_offset_pa

    def fill_pressure_at(self, elapsed_s: float, start_pa: float, setpoint_pa: float) -> float:
        """The predicted chamber pressure ``elapsed_s`` after the inlet opened (gauge Pa)."""
        if elapsed_s <= self.dead_time_s:
            return start_pa
        final = self.settled_pa(setpoint_pa)
        return final + (start_pa - final) * math.exp(
            -(elapsed_s - self.dead_time_s) / self.fill_time_constant_s)

    def time_to_fill(self, start_pa: float, setpoint_pa: float, level_pa: float,
                     sigmas: float = 0.0) -> float:
        """Seconds from opening the inlet until the chamber passes ``level_pa``.

        0 when ``start_pa`` is already there, ``inf`` when ``level_pa`` is beyond where the
        chamber settles. ``sigmas``: the time constant is taken that many standard errors
        longer.
        """
        tau = self.fill_time_constant_s + sigmas * self.fill_time_constant_sigma_s
        return _first_order_time(start_pa, self.settled_pa(setpoint_pa), level_pa,
                                 self.dead_time_s, tau)

    def time_to_vent(self, start_pa: float, threshold_pa: float, sigmas: float = 0.0) -> float:
        """Seconds from opening the exhaust until ``|p| <= threshold_pa`` (> 0)."""
        tau = self.exhaust_time_constant_s + sigmas * self.exhaust_time_constant_sigma_s
        level = math.copysign(threshold_pa, start_pa)
        return _first_order_time(start_pa, 0.0, level, self.dead_time_s, tau)


def _first_order_time(start: float, final: float, level: float, dead: float,
                      tau: float) -> float:
    span = start - final
    remaining = level - final
    if span == 0.0 or remaining / span >= 1.0:
        return 0.0  # already at or past the level
    if remaining / span <= 0.0:
        return math.inf  # the level lies at or beyond where the chamber settles
    return dead + tau * math.log(span / remaining)


@dataclass(frozen=True)
class CalibratedRig(RigDescription):
    """A rig description with a calibration applied (see the module docstring).

    ``calibration`` is the validated file; ``nominal_mu`` maps each calibrated finger to the
    friction coefficient of the description (the fitted one replaced it in ``fingers``).
    """

    calibration: Calibration | None = None
    nominal_mu: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    calibration_source: str = ''

    @functools.cached_property
    def _timings(self) -> Mapping[str, LineTiming]:
        # Built once: the hold monitor asks for a held line's timing on every control tick.
        lines = {} if self.calibration is None else self.calibration.lines
        return MappingProxyType({line: LineTiming.from_calibration(line, cal)
                                 for line, cal in lines.items()})

    def timing(self, line: str) -> LineTiming | None:
        """The calibrated timing of ``line``; None when the calibration does not cover it."""
        return self._timings.get(line)


def with_calibration(rig: RigDescription, calibration: Calibration,
                     source: str = '') -> CalibratedRig:
    """``rig`` with ``calibration`` applied: the fitted mu in the fingers, the timing kept.

    ``calibration`` must have been validated against ``rig`` (``load_calibration``); its rig
    name is checked again here. :raises ValueError: a calibration of another rig.
    """
    if calibration.rig != rig.name:
        raise ValueError(f'the calibration is of rig {calibration.rig!r}, not {rig.name!r}')
    base = rig.calibration if isinstance(rig, CalibratedRig) else None
    if base is not None:
        raise ValueError('the rig description already carries a calibration')
    fingers = dict(rig.fingers)
    nominal: dict[str, float] = {}
    for name, cal in calibration.fingers.items():
        spec = fingers[name]
        nominal[name] = spec.jamming.friction_coefficient
        fingers[name] = replace(spec, jamming=replace(
            spec.jamming, friction_coefficient=cal.friction_coefficient))
    values = {f.name: getattr(rig, f.name) for f in fields(RigDescription)}
    values['fingers'] = MappingProxyType(fingers)
    return CalibratedRig(**values, calibration=calibration,
                         nominal_mu=MappingProxyType(nominal), calibration_source=source)


def calibration_of(rig: RigDescription) -> Calibration | None:
    """The calibration ``rig`` carries (None for a plain description)."""
    return rig.calibration if isinstance(rig, CalibratedRig) else None


def timing_of(rig: RigDescription, line: str) -> LineTiming | None:
    """The calibrated timing of ``line`` on ``rig``; None when nominal."""
    return rig.timing(line) if isinstance(rig, CalibratedRig) else None


def _extreme_pa(rig: RigDescription, line: str) -> float:
    """The most extreme pressure ``line`` may be at (gauge Pa): where a vent may start."""
    lo, hi = rig.regulator_of(line).range_pa
    if rig.lines[line].kind is LineKind.VACUUM:
        return max(lo, rig.safety.vacuum_limit_pa)
    return min(hi, rig.safety.pressure_limit_pa)


def _timeout(predicted: Iterable[float | None], nominal_s: float) -> float:
    worst = 0.0
    for t in predicted:
        if t is None or not math.isfinite(t):
            return nominal_s
        worst = max(worst, t)
    return TIMEOUT_FACTOR * worst + TIMEOUT_MARGIN_S


def pump_timeout_s(rig: RigDescription, lines: Iterable[str], target_pa: float,
                   tolerance_pa: float, nominal_s: float) -> float:
    """The default timeout (s) of driving ``lines`` from ambient to ``target_pa +/- tolerance``.

    Calibrated lines: ``TIMEOUT_FACTOR x`` the slowest predicted time ``+ TIMEOUT_MARGIN_S``;
    ``nominal_s`` when a line is not calibrated or its calibration says it never gets there.
    """
    level = target_pa - math.copysign(tolerance_pa, target_pa)
    predicted = []
    for line in lines:
        timing = timing_of(rig, line)
        predicted.append(None if timing is None else
                         timing.time_to_fill(0.0, target_pa, level, TIMEOUT_SIGMAS))
    return _timeout(predicted, nominal_s)


def vent_timeout_s(rig: RigDescription, lines: Iterable[str], nominal_s: float) -> float:
    """The default timeout (s) of venting ``lines`` from their most extreme allowed pressure.

    Vented means ``|p| <= behaviour.vent_threshold_pa``. Nominal as for :func:`pump_timeout_s`.
    """
    threshold = rig.behaviour.vent_threshold_pa
    predicted = []
    for line in lines:
        timing = timing_of(rig, line)
        predicted.append(None if timing is None else
                         timing.time_to_vent(_extreme_pa(rig, line), threshold, TIMEOUT_SIGMAS))
    return _timeout(predicted, nominal_s)


def release_timeout_s(rig: RigDescription, nominal_s: float) -> float:
    """The default timeout (s) of a release: cables home, then every line vented.

    On a rig whose every line is calibrated: the larger of ``nominal_s`` and the relax time
    (the farthest cable travel at ``behaviour.release_speed_m_s``, a commanded motion, plus
    ``TIMEOUT_MARGIN_S``) plus :func:`vent_timeout_s` of every line; else ``nominal_s``.
    """
    if any(timing_of(rig, line) is None for line in rig.lines):
        return nominal_s
    speed = rig.behaviour.release_speed_m_s
    farthest = max((max(abs(lo - spec.home_travel_m), abs(hi - spec.home_travel_m))
                    for spec in rig.fingers.values()
                    for lo, hi in (spec.travel_limits_m,)), default=0.0)
    relax = farthest / speed + TIMEOUT_MARGIN_S
    return max(nominal_s, relax + vent_timeout_s(rig, rig.lines, nominal_s))
