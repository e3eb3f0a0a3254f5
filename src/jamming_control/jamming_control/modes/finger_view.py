"""The model in the loop: each finger's predicted stiffness and slip regime, the stack's own.

From the jamming model library (:func:`jamming_sim.rig_models.finger_model`, the same library
the simulator uses, but fed only what the stack measures: the finger line's gauge pressure from
its sensor and the cable tension its drive reports), never from the simulator's ``/sim/*``
topics, so the rig and the sim give the same view:

- vacuum: the line's gauge reading as a pressure difference (Pa, >= 0); a line within
  ``behaviour.vent_threshold_pa`` of ambient, or without a reading, counts as vented (0 Pa), so
  a vented finger is UNJAMMED (the sensor's few pascals of noise never make it "jammed");
- end moment: cable tension x the model's cable arm (``Finger.cable_moment``);
- load history: each finger's ``jamming_sim.model.finger_history`` state is stepped with every
  prediction (moment, vacuum), so a finger unloaded after a pinch is as stiff (and as stuck) as
  the model says, not as a fresh monotonic load would be;
- bending stiffness: the secant ``M L / tip rotation`` of that state (the library's
  ``Finger.equivalent_bending_stiffness`` at zero moment, and under monotonic loading);
- tip stiffness: the model's linear tip-force stiffness at that vacuum
  (``Finger.tip_force_stiffness``);
- slip regime: UNJAMMED when vented, else PRE_SLIP / TRANSITION / FULL_SLIP by how many stacks
  have no moment left before they slip in the present loading direction
  (``finger_history.moment_range``);
- free bending (:class:`FreeBending`, for contact detection): how much cable the finger's own
  bending takes at each tension while it touches nothing (``arm * tip rotation``), and the
  tension at which its stacks start to slip. The cable's own stretch is not in the model (the rig
  description has no cable stiffness); the grasps measure it on the drive (see
  :mod:`jamming_control.modes.behaviours.grasp`).

Deterministic for a given sequence of calls; the models are built once (raises
``ModelInputError`` for a non-physical finger). Thread-safety: none (stateful); call it from one
thread (the mode manager's control loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from jamming_sim.model import finger_history
from jamming_sim.model.finger import Finger
from jamming_sim.model.materials import ATMOSPHERIC_PRESSURE
from jamming_sim.rig_description import RigDescription
from jamming_sim.rig_models import finger_model

__all__ = ['FingerPrediction', 'FingerPredictor', 'FreeBending', 'Regime', 'free_bending']


class Regime(IntEnum):
    """Slip regime of a finger; values match ``FingerState.REGIME_*``."""

    UNJAMMED = 0
    PRE_SLIP = 1
    TRANSITION = 2
    FULL_SLIP = 3


@dataclass(frozen=True)
class FingerPrediction:
    """The model's view of one finger: E I (N m^2), tip stiffness (N/m), slip regime."""

    bending_stiffness_nm2: float
    tip_stiffness_n_m: float
    regime: Regime
    vacuum_pa: float  # the pressure difference the model was given, Pa (>= 0)


@dataclass(frozen=True)
class FreeBending:
    """A finger bending freely (touching nothing) at one vacuum: cable it takes per tension.

    ``tensions_n`` (increasing, from 0) and ``finger_travel_m``: the cable the finger's bending
    takes, ``arm * tip rotation`` (m), at those tensions (the model's pure end moment
    ``M = T arm``, slip-limited stacks). ``slip_tension_n``: the lowest tension at which a jammed
    stack starts to slip (``mu P b H l / 3 / arm``, the model's ESTIMATE; 0 when vented): below
    it the jammed finger is its stiffest (cohesive stacks). ``vacuum_pa``: the pressure
    difference (Pa, >= 0) the model was given.
    """

    vacuum_pa: float
    slip_tension_n: float
    tensions_n: tuple[float, ...]
    finger_travel_m: tuple[float, ...]

    def travel_m(self, tension_n: float) -> float:
        """Cable (m) the finger's free bending takes at ``tension_n`` (linear beyond the table)."""
        ts, xs = self.tensions_n, self.finger_travel_m
        if tension_n <= ts[-1]:
            return float(np.interp(max(tension_n, 0.0), ts, xs))
        slope = (xs[-1] - xs[-2]) / (ts[-1] - ts[-2])
        return xs[-1] + slope * (tension_n - ts[-1])

    def compliance_m_per_n(self, low_n: float, high_n: float) -> float:
        """Secant cable per newton (m/N) of the free bending between two tensions."""
        if high_n <= low_n:
            raise ValueError(f'compliance needs low < high, got {low_n} and {high_n} N')
        return (self.travel_m(high_n) - self.travel_m(low_n)) / (high_n - low_n)


def free_bending(model: Finger, vacuum_pa: float, max_tension_n: float,
                 points: int = 200) -> FreeBending:
    """The model's :class:`FreeBending` of ``model`` at ``vacuum_pa`` (Pa >= 0) up to 2 x max.

    :raises ModelInputError: a vacuum outside 0..101.325 kPa.
    """
    vacuum = min(max(vacuum_pa, 0.0), ATMOSPHERIC_PRESSURE)
    arm = model.cable_arm
    tensions = np.linspace(0.0, 2.0 * max(max_tension_n, 1.0), points)
    rotation = model.tip_rotation(tensions * arm, vacuum)
    slip = model.segment_slip_moment_per_pa[model.segment_is_stack] * vacuum / arm
    return FreeBending(vacuum_pa=vacuum, slip_tension_n=float(np.min(slip)) if slip.size else 0.0,
                       tensions_n=tuple(float(t) for t in tensions),
                       finger_travel_m=tuple(float(arm * r) for r in rotation))


class FingerPredictor:
    """Predicts every configured finger from measured vacuum and tension (see module doc)."""

    def __init__(self, rig: RigDescription) -> None:
        self._rig = rig
        self._models = {name: finger_model(spec) for name, spec in rig.fingers.items()}
        self._states = {name: finger_history.initial_state(model)
                        for name, model in self._models.items()}
        self._direction = dict.fromkeys(self._models, 1)

    def predict(self, finger: str, line_gauge_pa: float | None,
                tension_n: float) -> FingerPrediction:
        """Step ``finger``'s load history to a reading and a tension; predict there.

        ``line_gauge_pa``: the finger line's gauge reading, Pa (None: no reading);
        ``tension_n``: the cable tension, N.

        :raises KeyError: ``finger`` is not configured.
        """
        model = self._models[finger]
        vent = self._rig.behaviour.vent_threshold_pa
        vacuum = 0.0
        if line_gauge_pa is not None and line_gauge_pa < -vent:
            vacuum = min(-line_gauge_pa, ATMOSPHERIC_PRESSURE)
        tension = tension_n if math.isfinite(tension_n) and tension_n > 0.0 else 0.0
        moment = float(model.cable_moment(tension))
        previous = self._states[finger]
        if moment > previous.moment:
            self._direction[finger] = 1
        elif moment < previous.moment:
            self._direction[finger] = -1
        state = finger_history.step(model, previous, moment, vacuum)
        self._states[finger] = state
        rotation = float(np.sum(state.curvature * model.segment_lengths))
        if abs(moment) < 1e-12 or rotation == 0.0:
            stiffness = float(model.equivalent_bending_stiffness(max(moment, 1e-12), vacuum))
        else:
            stiffness = moment * model.length / rotation
        tip = float(model.tip_force_stiffness(vacuum))
        if vacuum == 0.0:
            regime = Regime.UNJAMMED
        else:
            room = finger_history.moment_range(model, state, self._direction[finger])
            slipped = int(np.count_nonzero(model.segment_is_stack & (room <= 1e-12)))
            regime = (Regime.PRE_SLIP if slipped == 0 else
                      Regime.FULL_SLIP if slipped == len(model.stacks) else Regime.TRANSITION)
        return FingerPrediction(stiffness, tip, regime, vacuum)
