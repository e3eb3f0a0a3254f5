"""Pinch grasp: jam the fingers, then tension the cables until contact or target."""

from __future__ import annotations

from collections.abc import Sequence

from jamming_sim.rig_description import RigDescription

from jamming_control.errors import LimitError
from jamming_control.modes.behaviours._text import _kpa
from jamming_control.modes.behaviours.base import (
    _or_default,
    _Script,
    _vacuum_for_lines,
)
from jamming_control.modes.behaviours.grasp import _GraspBehaviour
from jamming_control.modes.jam_before_lift import JamBeforeLift
from jamming_control.modes.observation import (
    CableMode,
    MoveCable,
)


class PinchBehaviour(_GraspBehaviour):
    """Pinch grasp: jam the fingers first, then tension the cables until contact or target.

    Phases: ``jam``, ``tension``, ``hold``. Refuses to tension a finger whose line is not at or
    below the jammed threshold. Success leaves GRASP_HOLD with the finger lines held.
    ``timeout_s`` covers the whole goal.
    """

    name = 'pinch'

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str] = (),
        *,
        vacuum_pa: float = 0.0,
        target_tension_n: float = 0.0,
        max_travel_m: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        super().__init__(rig, fingers, target_tension_n=target_tension_n,
                         default_tension_n=rig.behaviour.pinch_target_tension_n,
                         max_travel_m=max_travel_m, timeout_s=timeout_s)
        vacuum = _vacuum_for_lines(
            rig, self._lines, _or_default(vacuum_pa, rig.behaviour.jam_vacuum_pa, 'vacuum_pa'),
            'vacuum_pa')
        threshold = rig.behaviour.jammed_threshold_pa
        if vacuum > threshold:
            raise LimitError(f'vacuum_pa {_kpa(vacuum)} does not jam the fingers (jammed means at '
                             f'most {_kpa(threshold)}): a pinch needs jammed fingers')
        self.vacuum_pa = vacuum
        # When tensioning may start: the model's stiffness need with the calibrated timing
        # (on a plain rig description: the full pump-down, as before).
        self.lift = JamBeforeLift(rig, self.finger_names, vacuum, self.target_tension_n,
                                  self.speed_m_s)

    def _script(self) -> _Script:
        lines = self._lines
        defaults = self.rig.behaviour
        self._enter('jam')
        self._pump(lines, self.vacuum_pa)
        self._hold_cables_where_they_are()
        while not self.lift.ready(self.obs):
            if self._elapsed >= self.timeout_s:
                return self._failure(self._pressure_timeout(
                    lines, self.vacuum_pa, defaults.jam_tolerance_pa, self.timeout_s), hold=True)
            yield
        unjammed = []
        for finger, line in zip(self.finger_names, lines, strict=True):
            reading = self._reading(line)
            if reading is None or reading > defaults.jammed_threshold_pa:
                shown = 'no reading' if reading is None else _kpa(reading)
                unjammed.append(f'finger {finger} ({line} at {shown})')
        if unjammed:
            return self._failure(
                f'pinch refuses to tension unjammed fingers: {", ".join(unjammed)}; jammed '
                f'means at most {_kpa(defaults.jammed_threshold_pa)}', hold=True)
        holds = dict.fromkeys(lines, self.vacuum_pa)
        why = yield from self._tension(holds)
        if why is not None:
            return self._failure(why, hold=True)
        self._enter('hold')
        return self._grasp_outcome(holds)


    def _hold_cables_where_they_are(self) -> None:
        """Arm the drives during the pump-down: a travel target where each cable is now.

        An idle ODrive arms only on a heartbeat that confirms closed loop (one per drive, up to
        100 ms each, one drive after the other); done while the fingers pump down, the tension
        phase starts at once. Nothing moves: the target is the present travel (within limits).
        """
        for name in self.finger_names:
            finger = self._finger(name)
            if finger is None:
                continue  # no reading yet: the tension phase arms it (or reports it missing)
            low, high = self.rig.fingers[name].travel_limits_m
            self._emit(MoveCable(name, CableMode.TRAVEL, min(max(finger.travel_m, low), high),
                                 0.0, self.speed_m_s))
