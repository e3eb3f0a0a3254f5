"""Settled cable readings: a drive's transient after a move against the sim's own cable law.

The drive is the sim's ODrive axis emulator (:class:`jamming_sim.emulators.odrive.AxisSim`, with
the simulated rig's turnbuckle gains) pulling on the cable law of the sim's finger
(:class:`jamming_sim.rig.fingers.FingerBody`, jammed at 57 kPa). Its travel setpoints come as the
turnbuckle node sends them: every 20 ms, ramped at 10 mm/s with the ramp speed as velocity
feed-forward; the move ends at the first tick with the ramp done and the travel within 0.2 mm
of the goal. The samples a port sees are the axis's (time, travel, tension) every 20 ms after
that. The reference is the law's static tension at the reading's own travel, computed here.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from jamming_control.characterize.errors import CharacterizeError
from jamming_control.characterize.settle import (
    CableSample,
    SettleSettings,
    newest_window,
    settled_reading,
)
from jamming_sim.emulators.odrive import CLOSED_LOOP, AxisSim
from jamming_sim.rig import devices
from jamming_sim.rig.fingers import FingerBody
from jamming_sim.rig_description import load_rig_description

ROOT = Path(__file__).resolve().parents[3]
TICK_S = 0.02  # the turnbuckle node's poll and cable_states period (50 Hz)


def _finger() -> FingerBody:
    rig = load_rig_description(ROOT / 'config' / 'rig_sim.yaml')
    return FingerBody(rig.fingers['left'])


def _after_a_step(start_m: float, step_m: float,
                  duration_s: float = 1.0) -> tuple[FingerBody, list[CableSample], float]:
    """Samples after a ``step_m`` move from a settled ``start_m``, and when the move ended."""
    body = _finger()
    spec = body.spec
    law = body.build_law(56_667.0, None)
    lead, ratio = spec.travel_per_motor_rev_m, spec.torque_to_tension_n_per_nm
    axis = AxisSim(node_id=0, inertia_kg_m2=devices.TURNBUCKLE_INERTIA_KG_M2,
                   damping_nm_per_rev_s=devices.TURNBUCKLE_DAMPING_NM_PER_REV_S,
                   vel_gain=devices.TURNBUCKLE_VEL_GAIN_NM_PER_REV_S,
                   vel_integrator_gain=devices.TURNBUCKLE_VEL_INTEGRATOR_GAIN_NM_PER_REV,
                   pos_gain=devices.TURNBUCKLE_POS_GAIN_PER_S)
    axis.set_load_torque(lambda _now, pos, _vel: law.tension(
        body.effective_travel(pos * lead)) / ratio)
    axis.state = CLOSED_LOOP
    axis.pos = axis.input_pos = start_m / lead
    now = 0.0
    axis.step(now)
    now += 3.0
    axis.step(now)  # settled at the start
    goal, setpoint, speed = axis.pos * lead + step_m, axis.pos * lead, 0.010
    samples: list[CableSample] = []
    ended = math.nan
    while now < 3.0 + duration_s:
        if setpoint < goal:
            setpoint = min(goal, setpoint + speed * TICK_S)
            axis.input_pos = setpoint / lead
            axis.vel_ff = speed / lead if setpoint < goal else 0.0
        now += TICK_S
        axis.step(now)
        travel = axis.pos * lead
        if math.isnan(ended) and setpoint >= goal and abs(travel - goal) <= 0.2e-3:
            ended = now
        elif not math.isnan(ended):
            samples.append((now, travel, axis.torque * ratio))
    return body, samples, ended


def _law_tension(body: FingerBody, travel_m: float) -> float:
    return body.build_law(56_667.0, None).tension(body.effective_travel(travel_m))


def test_a_reading_taken_0_15_s_after_the_move_is_off_the_cable_law_by_the_drive_transient(
) -> None:
    body, samples, ended = _after_a_step(4.135e-3, 0.4e-3)
    at = next(s for s in samples if s[0] >= ended + 0.15)
    assert abs(at[2] - _law_tension(body, at[1])) > 0.025  # what the port used to read


@pytest.mark.parametrize(('start_m', 'step_m'), [(4.135e-3, 0.4e-3), (1.6e-3, 0.07e-3),
                                                 (9.0e-3, 0.42e-3)])
def test_the_settled_reading_is_on_the_cable_law_within_10_millinewtons(start_m: float,
                                                              step_m: float) -> None:
    body, samples, _ended = _after_a_step(start_m, step_m)
    settings = SettleSettings()
    reading = None
    for n in range(1, len(samples) + 1):  # as a port sees them arrive
        reading = settled_reading(samples[:n], settings)
        if reading is not None:
            break
    assert reading is not None
    travel, tension = reading
    assert tension == pytest.approx(_law_tension(body, travel), abs=0.01)
    assert n * TICK_S < 1.0  # the drive settles well before max_wait_s


def test_a_window_inside_the_transient_is_not_settled() -> None:
    _body, samples, ended = _after_a_step(4.135e-3, 0.4e-3)
    early = [s for s in samples if s[0] <= ended + 0.12]
    assert settled_reading(early, SettleSettings()) is None


def test_samples_spanning_less_than_the_window_or_with_a_nan_are_not_settled() -> None:
    settings = SettleSettings(window_s=0.06)
    flat = [(0.00, 0.001, 5.0), (0.02, 0.001, 5.0), (0.04, 0.001, 5.0)]
    assert settled_reading(flat, settings) is None
    assert settled_reading([*flat, (0.06, 0.001, 5.0)], settings) == pytest.approx((0.001, 5.0))
    assert settled_reading([*flat, (0.06, math.nan, 5.0)], settings) is None
    assert newest_window([(0.0, 0.0, 0.0)], 0.06) is None


def test_a_travel_still_moving_with_a_flat_tension_is_not_settled() -> None:
    moving = [(0.02 * i, 1e-3 + 4e-6 * i, 0.0) for i in range(5)]  # slack: no tension yet
    assert settled_reading(moving, SettleSettings()) is None


def test_settle_settings_refuse_a_non_positive_or_nan_value_naming_it() -> None:
    with pytest.raises(CharacterizeError, match='cable settle tension_tol_n must be finite'):
        SettleSettings(tension_tol_n=0.0)
    with pytest.raises(CharacterizeError, match='cable settle window_s must be finite'):
        SettleSettings(window_s=math.nan)
