"""Jam before lift: when a pinch may start tensioning its cables (pure).

A pinch jams its fingers, then tensions the cables. How stiff a finger must be by then comes
from the model (:func:`jamming_sim.rig_models.finger_model` of the rig description's finger, so
on a :class:`~jamming_control.modes.calibrated_timing.CalibratedRig` with the fitted mu): at the
end moment of the pinch's target tension (``cable_moment(target_tension_n)``) the grasp needs
``STIFFNESS_FRACTION`` of the bending stiffness the goal's vacuum gives,
``EI_need = STIFFNESS_FRACTION x EI(M, |vacuum_pa|)``; ``required_pa`` is the vacuum that gives
it (``Finger.vacuum_for_stiffness``), never shallower than ``behaviour.jammed_threshold_pa``.

:meth:`JamBeforeLift.ready` says when tensioning may start, per finger:

- a finger whose line has no calibration (nominal): its line reads within
  ``behaviour.jam_tolerance_pa`` of the goal's vacuum (the pump-down the pinch always waited
  for);
- a calibrated line: the line reads within ``behaviour.hold_band_pa`` of the goal's vacuum
  and at or below the jammed threshold (the pinch holds the line from the tension phase on, and
  the hold monitor faults a held line outside that band), and the calibrated first-order
  model (:class:`~jamming_control.modes.calibrated_timing.LineTiming`, from the present reading
  toward where the chamber settles) says it is at ``required_pa`` by the time
  the cable has taken up its measured slack at the grasp speed (``lead_s = cable_slack_m /
  speed``; 0 without a finger calibration), when the cable starts to load the finger.

So on a calibrated rig the pinch starts tensioning as soon as the model says the finger will be
stiff enough when the load comes, instead of after the whole pump-down. Immutable after
construction; thread-safe.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from jamming_sim.rig_description import RigDescription
from jamming_sim.rig_models import finger_model

from jamming_control.modes.calibrated_timing import LineTiming, calibration_of, timing_of
from jamming_control.modes.observation import Observation

__all__ = ['STIFFNESS_FRACTION', 'FingerLift', 'JamBeforeLift']

#: The grasp needs this fraction of the bending stiffness its goal vacuum gives.
STIFFNESS_FRACTION = 0.95


@dataclass(frozen=True)
class FingerLift:
    """What one finger needs before its cable is tensioned (gauge Pa, s)."""

    finger: str
    line: str
    required_pa: float
    lead_s: float
    timing: LineTiming | None


class JamBeforeLift:
    """The jam-before-lift predicate of a pinch (see the module docstring).

    :raises ModelInputError: the finger model cannot be built or solved for a finger.
    """

    def __init__(self, rig: RigDescription, fingers: Sequence[str], vacuum_pa: float,
                 target_tension_n: float, speed_m_s: float) -> None:
        self.rig = rig
        self.vacuum_pa = vacuum_pa
        behaviour = rig.behaviour
        calibration = calibration_of(rig)
        lifts: dict[str, FingerLift] = {}
        for name in fingers:
            spec = rig.fingers[name]
            model = finger_model(spec)
            moment = float(model.cable_moment(target_tension_n))
            full = float(model.equivalent_bending_stiffness(moment, -vacuum_pa))
            need = float(model.vacuum_for_stiffness(STIFFNESS_FRACTION * full, moment,
                                                    -vacuum_pa))
            required = min(-need, behaviour.jammed_threshold_pa)
            cal = calibration.fingers.get(name) if calibration is not None else None
            slack = max(cal.cable_slack_m, 0.0) if cal is not None else 0.0
            lead = slack / speed_m_s if speed_m_s > 0.0 else 0.0
            lifts[name] = FingerLift(name, spec.line, required, lead, timing_of(rig, spec.line))
        self.fingers: Mapping[str, FingerLift] = MappingProxyType(lifts)

    def ready_finger(self, name: str, obs: Observation) -> bool:
        """Whether finger ``name`` may be tensioned now (see the module docstring)."""
        lift = self.fingers[name]
        observed = obs.lines.get(lift.line)
        reading = None if observed is None else observed.reading
        if reading is None:
            return False
        behaviour = self.rig.behaviour
        if abs(reading - self.vacuum_pa) <= behaviour.jam_tolerance_pa:
            return True
        if lift.timing is None or reading > behaviour.jammed_threshold_pa \
                or abs(reading - self.vacuum_pa) > behaviour.hold_band_pa:
            return False
        final = lift.timing.settled_pa(self.vacuum_pa)
        predicted = final + (reading - final) * math.exp(
            -lift.lead_s / lift.timing.fill_time_constant_s)
        return predicted <= lift.required_pa

    def ready(self, obs: Observation) -> bool:
        """Whether every finger may be tensioned now."""
        return all(self.ready_finger(name, obs) for name in self.fingers)
