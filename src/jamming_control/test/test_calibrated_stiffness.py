"""Set-stiffness on a calibrated rig: its pump-down is timed by the measured lines (issue 18).

The rigs are the calibration tests' own (``calibration_helpers``): finger lines 2.25 x slower
than the rig description's nominal ones, characterized in the sim, then the calibration applied.
The stiffness model is injected as a fixed choice of vacuum, so only the timing is under test.
"""

from __future__ import annotations

import re

import pytest
from calibration_helpers import characterized, rig_with_finger_lines
from jamming_control.characterize.sim_loop import SimLoop
from jamming_control.modes.behaviours import FaultMonitor, StiffnessBehaviour
from jamming_control.modes.calibrated_timing import with_calibration
from jamming_sim.rig.rig import Rig

pytestmark = pytest.mark.slow

CHOSEN_PA = -85_000.0  # what the injected "model" chooses for any stiffness


def _choose(_ei_nm2: float) -> float:
    return CHOSEN_PA


def test_on_a_slower_rig_set_stiffness_times_out_on_nominal_values_and_succeeds_calibrated(
) -> None:
    desc = rig_with_finger_lines(1.5, 2.0e-5)  # 1.5 s per line against 0.67 s nominal
    calibrated = with_calibration(desc, characterized(desc))

    nominal = StiffnessBehaviour(desc, ['left', 'right'], 0.006, _choose)
    assert nominal.timeout_s == desc.behaviour.stiffness_timeout_s
    outcome, _, _ = SimLoop(Rig(desc, rate_hz=200.0), seed=3).run(nominal, FaultMonitor(desc))
    assert outcome is not None and not outcome.success
    assert re.search(r'within 5\.0 s timeout', outcome.message), outcome.message

    timed = StiffnessBehaviour(calibrated, ['left', 'right'], 0.006, _choose)
    assert timed.timeout_s > desc.behaviour.stiffness_timeout_s
    outcome, fault, seconds = SimLoop(Rig(desc, rate_hz=200.0), seed=3).run(
        timed, FaultMonitor(calibrated))
    assert fault is None and outcome is not None and outcome.success, outcome
    assert outcome.values['chosen_vacuum_pa'] == CHOSEN_PA
    assert desc.behaviour.stiffness_timeout_s < seconds < timed.timeout_s


def test_an_explicit_timeout_is_kept_on_a_calibrated_rig() -> None:
    desc = rig_with_finger_lines(1.5, 2.0e-5)
    calibrated = with_calibration(desc, characterized(desc))
    assert StiffnessBehaviour(calibrated, ['left'], 0.006, _choose,
                              timeout_s=2.5).timeout_s == 2.5
