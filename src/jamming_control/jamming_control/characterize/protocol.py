"""The characterization protocol as data (pure, no ROS, no I/O).

A :class:`Protocol` names the lines and fingers to characterize and every setpoint, duration and
limit of the run. :func:`default_protocol` derives one from a rig description:

* lines (grouped by regulator; a regulator's lines step together, at one setpoint):
  three setpoints per line kind, 1/3, 2/3 and 3/3 of the jam vacuum (``behaviour.jam_vacuum_pa``)
  for vacuum lines and 1/2, 1, 3/2 of ``behaviour.lock_actuator_pressure_pa`` (capped at 90 % of
  ``safety.pressure_limit_pa``) for pressure lines. Per setpoint: the regulator settles with the
  line on HOLD (``regulator_settle_s``), then PRESSURIZE (the pump-down / fill step), recorded
  until settled; at the last (deepest) setpoint a leak test on HOLD for ``leak_test_s``; then
  VENT (the exhaust step), recorded until settled;
* fingers (their line vented first): an unjammed sweep of cable travel from home to
  ``low_tension_n`` (slack and series stiffness), then one sweep per vacuum level (1/3, 2/3, 3/3
  of the jam vacuum) to ``high_tension_n`` (bending stiffness, mu), the cable back home and the
  line vented after each sweep.

Every value is checked in :meth:`Protocol.check` against the rig: unknown names and setpoints
beyond the regulator range or the safety limits raise
:class:`~jamming_control.characterize.errors.CharacterizeError` and nothing runs.

Thread-safety: immutable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from jamming_sim.rig_description import LineKind, RigDescription

from jamming_control.characterize.errors import CharacterizeError


@dataclass(frozen=True)
class Protocol:
    """What to measure and how (SI units; pressures gauge, negative = vacuum)."""

    lines: tuple[str, ...]
    fingers: tuple[str, ...]
    line_setpoints_pa: tuple[tuple[str, tuple[float, float, float]], ...]  # per line
    finger_vacuum_pa: tuple[float, float, float]  # vacuum levels of the finger sweeps (< 0)
    regulator_settle_s: float = 1.0
    step_max_s: float = 12.0  # longest a fill or vent step is recorded
    settle_window_s: float = 0.5  # settled = the last window moved less than settle_tol_counts
    settle_tol_counts: float = 2.0
    leak_test_s: float = 8.0
    low_tension_n: float = 5.0
    high_tension_n: float = 28.0
    sweep_points: int = 16  # points per sweep (each read once settled: about 0.45 s over ROS)
    max_slack_m: float = 0.006  # a cable slacker than this is refused (check the turnbuckle)

    def setpoints_of(self, line: str) -> tuple[float, float, float]:
        """The three setpoints of ``line`` (Pa)."""
        return dict(self.line_setpoints_pa)[line]

    def check(self, rig: RigDescription) -> None:
        """Refuse a protocol the rig cannot run. :raises CharacterizeError: names the value."""
        for line in self.lines:
            if line not in rig.lines:
                raise CharacterizeError(f'unknown line {line!r}; lines: {", ".join(rig.lines)}')
        for finger in self.fingers:
            if finger not in rig.fingers:
                raise CharacterizeError(f'unknown finger {finger!r}; fingers: '
                                        f'{", ".join(rig.fingers)}')
        for line, points in self.line_setpoints_pa:
            lo, hi = rig.regulator_of(line).range_pa
            for sp in points:
                if not (math.isfinite(sp) and lo <= sp <= hi and sp != 0.0):
                    raise CharacterizeError(f'line {line}: setpoint {sp} Pa outside the '
                                            f'regulator range [{lo}, {hi}] or zero')
                if sp < rig.safety.vacuum_limit_pa or sp > rig.safety.pressure_limit_pa:
                    raise CharacterizeError(f'line {line}: setpoint {sp} Pa beyond the safety '
                                            'limits')
        for vac in self.finger_vacuum_pa:
            if not (math.isfinite(vac) and rig.safety.vacuum_limit_pa <= vac < 0.0):
                raise CharacterizeError(f'finger vacuum level {vac} Pa must be in '
                                        f'[{rig.safety.vacuum_limit_pa}, 0)')
        for finger in self.fingers:
            spec = rig.fingers[finger]
            if not 0.0 < self.low_tension_n < self.high_tension_n <= spec.max_tension_n:
                raise CharacterizeError(f'finger {finger}: need 0 < low_tension_n < '
                                        f'high_tension_n <= max_tension_n '
                                        f'({spec.max_tension_n} N)')
        for name in ('regulator_settle_s', 'step_max_s', 'settle_window_s', 'leak_test_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise CharacterizeError(f'protocol {name} must be finite and > 0, got {value}')
        if self.sweep_points < 8:
            raise CharacterizeError(f'sweep_points must be >= 8, got {self.sweep_points}')


def default_protocol(rig: RigDescription, lines: Sequence[str] | None = None,
                     fingers: Sequence[str] | None = None) -> Protocol:
    """The standard protocol for ``rig`` (all lines and fingers unless named).

    :raises CharacterizeError: an unknown line or finger, or a rig whose limits leave no room.
    """
    chosen_lines = tuple(rig.lines) if lines is None else tuple(lines)
    chosen_fingers = tuple(rig.fingers) if fingers is None else tuple(fingers)
    b = rig.behaviour
    jam = max(b.jam_vacuum_pa, rig.safety.vacuum_limit_pa)
    vac_levels = (jam / 3.0, 2.0 * jam / 3.0, jam)
    setpoints: list[tuple[str, tuple[float, float, float]]] = []
    for line in chosen_lines:
        if line not in rig.lines:
            raise CharacterizeError(f'unknown line {line!r}; lines: {", ".join(rig.lines)}')
        if rig.lines[line].kind is LineKind.VACUUM:
            setpoints.append((line, vac_levels))
        else:
            top = min(1.5 * b.lock_actuator_pressure_pa, 0.9 * rig.safety.pressure_limit_pa,
                      rig.regulator_of(line).range_pa[1])
            setpoints.append((line, (top / 3.0, 2.0 * top / 3.0, top)))
    high = 0.7 * min((rig.fingers[f].max_tension_n for f in chosen_fingers
                      if f in rig.fingers), default=40.0)
    protocol = Protocol(lines=chosen_lines, fingers=chosen_fingers,
                        line_setpoints_pa=tuple(setpoints), finger_vacuum_pa=vac_levels,
                        low_tension_n=min(5.0, high / 4.0), high_tension_n=high)
    protocol.check(rig)
    return protocol
