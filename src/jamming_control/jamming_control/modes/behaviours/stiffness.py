"""Set a bending stiffness: the vacuum a model chooses, then a jam to it."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType

from jamming_sim.errors import JammingSimError
from jamming_sim.rig_description import RigDescription

from jamming_control.errors import JammingControlError, LimitError
from jamming_control.modes.behaviours.base import (
    _or_default,
    _select_fingers,
    _vacuum_for_lines,
)
from jamming_control.modes.behaviours.jam import JamBehaviour
from jamming_control.modes.calibrated_timing import pump_timeout_s


class StiffnessBehaviour(JamBehaviour):
    """Set fingers' bending stiffness by the vacuum a model chooses, then jam to it.

    ``vacuum_for_stiffness(E I in N m^2) -> gauge Pa`` is injected (e.g. from the jamming model);
    it raises ``ValueError``/``JammingSimError`` for an unreachable request. ``reachable_nm2``
    (min, max), when given, is checked first and reported. The constructor raises
    :class:`LimitError` saying the request is outside the reachable range; nothing is sent then.
    """

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str],
        bending_stiffness_nm2: float,
        vacuum_for_stiffness: Callable[[float], float],
        *,
        reachable_nm2: tuple[float, float] | None = None,
        tolerance_pa: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        self.bending_stiffness_nm2 = bending_stiffness_nm2
        self.reachable_nm2 = reachable_nm2
        if not math.isfinite(bending_stiffness_nm2) or bending_stiffness_nm2 <= 0.0:
            raise LimitError(f'bending stiffness must be positive and finite, got '
                             f'{bending_stiffness_nm2:g} N m^2')
        span = ''
        if reachable_nm2 is not None:
            span = f' {reachable_nm2[0]:.4g} .. {reachable_nm2[1]:.4g} N m^2'
            if not reachable_nm2[0] <= bending_stiffness_nm2 <= reachable_nm2[1]:
                raise LimitError(f'bending stiffness {bending_stiffness_nm2:.4g} N m^2 is outside '
                                 f'the reachable range{span}: choose a value inside it')
        try:
            vacuum = float(vacuum_for_stiffness(bending_stiffness_nm2))
        except (ValueError, ArithmeticError, JammingSimError) as exc:
            if isinstance(exc, JammingControlError):
                raise
            raise LimitError(f'bending stiffness {bending_stiffness_nm2:.4g} N m^2 is outside the '
                             f'reachable range{span}: {exc}') from exc
        if not math.isfinite(vacuum) or vacuum > 0.0:
            raise LimitError(f'the stiffness model chose {vacuum:g} Pa for '
                             f'{bending_stiffness_nm2:.4g} N m^2: not a vacuum')
        defaults = rig.behaviour
        timeout = _or_default(timeout_s, defaults.stiffness_timeout_s, 'timeout_s')
        if abs(vacuum) <= defaults.vent_threshold_pa:
            super().__init__(rig, fingers, unjam=True, tolerance_pa=tolerance_pa,
                             timeout_s=timeout)
        else:
            names = _select_fingers(rig, fingers)
            lines = [rig.fingers[f].line for f in names]
            try:
                _vacuum_for_lines(rig, lines, vacuum, 'the vacuum the model chose')
            except LimitError as exc:
                raise LimitError(f'bending stiffness {bending_stiffness_nm2:.4g} N m^2 is outside '
                                 f'the reachable range{span}: {exc}') from exc
            # A calibrated rig times the pump-down by its measured lines; else the nominal.
            if not timeout_s:
                timeout = pump_timeout_s(rig, lines, vacuum,
                                         tolerance_pa or defaults.jam_tolerance_pa, timeout)
            super().__init__(rig, fingers, vacuum_pa=vacuum, tolerance_pa=tolerance_pa,
                             timeout_s=timeout)
        self.name = 'stiffness'
        self.vacuum_pa = vacuum

    def _values(self) -> Mapping[str, float]:
        values = dict(super()._values())
        values['chosen_vacuum_pa'] = self.vacuum_pa
        values['predicted_bending_stiffness_nm2'] = self.bending_stiffness_nm2
        if self.reachable_nm2 is not None:
            values['min_reachable_nm2'], values['max_reachable_nm2'] = self.reachable_nm2
        return MappingProxyType(values)
