"""The calibration in the stack's decisions: timeouts, timing predictions, mu, jam-before-lift.

References are computed here independently: the first-order step with dead time is integrated
numerically (explicit Euler, 10 us steps) to find when it crosses a level, and the vacuum a
stiffness needs is found by bisection on the model's stiffness curve.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from calibration_helpers import calibration, finger_entry, line_entry, sim_rig
from jamming_control.modes.behaviours import (
    JamBehaviour,
    ReleaseBehaviour,
    ShapeLockBehaviour,
)
from jamming_control.modes.calibrated_timing import (
    TIMEOUT_FACTOR,
    TIMEOUT_MARGIN_S,
    calibration_of,
    with_calibration,
)
from jamming_control.modes.finger_view import FingerPredictor
from jamming_control.modes.jam_before_lift import STIFFNESS_FRACTION, JamBeforeLift
from jamming_control.modes.observation import LineObservation, Observation, ValveState
from jamming_sim.rig_description import RigDescription
from jamming_sim.rig_models import finger_model


def euler_crossing(start: float, final: float, level: float, tau: float, dead: float) -> float:
    """When p(t) (p0 = start until ``dead``, then dp/dt = (final - p) / tau) passes ``level``."""
    dt, t, p = 1e-5, 0.0, start
    while (p - level) * (start - level) > 0.0:
        if t >= dead:
            p += (final - p) / tau * dt
        t += dt
        if t > 100.0 * tau + dead:
            return math.inf
    return t


def fingers_calibrated(rig: RigDescription, fill_s: float, *, offset_pa: float = 0.0,
                       sigma_s: float = 0.0, mu: float | None = None,
                       slack_m: float = 0.0) -> RigDescription:
    lines = {n: line_entry(rig, n, fill_s, 0.5 * fill_s, dead_s=0.05, offset_pa=offset_pa,
                           sigma_s=sigma_s) for n in ('finger_left', 'finger_right')}
    fingers = ({n: finger_entry(mu, slack_m) for n in rig.fingers} if mu is not None else {})
    return with_calibration(rig, calibration(rig, lines, fingers))


def test_the_predicted_pump_down_time_is_where_the_first_order_step_crosses_the_tolerance(
) -> None:
    rig = sim_rig()
    crig = fingers_calibrated(rig, 0.5, offset_pa=-300.0)
    timing = crig.timing('finger_left')
    assert timing is not None
    # Settled 300 Pa short of the -85 kPa regulator; reached at -82 kPa (3 kPa tolerance).
    expected = euler_crossing(0.0, -84_700.0, -82_000.0, 0.5, 0.05)
    assert timing.time_to_fill(0.0, -85_000.0, -82_000.0) == pytest.approx(expected, rel=1e-3)
    vented = euler_crossing(-85_000.0, 0.0, -2_000.0, 0.25, 0.05)
    assert timing.time_to_vent(-85_000.0, 2_000.0) == pytest.approx(vented, rel=1e-3)
    assert timing.time_to_fill(0.0, -85_000.0, -84_800.0) == math.inf  # beyond where it settles


def test_a_calibrated_jam_times_out_at_twice_the_predicted_pump_down_plus_a_second() -> None:
    rig = sim_rig()
    crig = fingers_calibrated(rig, 0.4, sigma_s=0.01)
    # tau + 3 sigma = 0.43 s, from ambient to -82 kPa of -85 kPa.
    predicted = euler_crossing(0.0, -85_000.0, -82_000.0, 0.43, 0.05)
    assert JamBehaviour(crig).timeout_s == pytest.approx(
        TIMEOUT_FACTOR * predicted + TIMEOUT_MARGIN_S, rel=1e-3)
    assert TIMEOUT_FACTOR * predicted + TIMEOUT_MARGIN_S < rig.behaviour.jam_timeout_s
    vent = euler_crossing(rig.safety.vacuum_limit_pa, 0.0, -rig.behaviour.vent_threshold_pa,
                          0.23, 0.05)  # exhaust 0.2 s + 3 sigma
    assert JamBehaviour(crig, unjam=True).timeout_s == pytest.approx(
        TIMEOUT_FACTOR * vent + TIMEOUT_MARGIN_S, rel=1e-3)


def test_a_slow_calibrated_line_gets_the_longer_timeout_it_needs() -> None:
    rig = sim_rig()
    crig = fingers_calibrated(rig, 2.0)
    predicted = euler_crossing(0.0, -85_000.0, -82_000.0, 2.0, 0.05)
    assert predicted > rig.behaviour.jam_timeout_s  # the nominal timeout would fail it
    assert JamBehaviour(crig).timeout_s == pytest.approx(
        TIMEOUT_FACTOR * predicted + TIMEOUT_MARGIN_S, rel=1e-3)


def test_uncalibrated_lines_unreachable_targets_and_goal_timeouts_keep_their_values() -> None:
    rig = sim_rig()
    assert JamBehaviour(rig).timeout_s == rig.behaviour.jam_timeout_s
    left_only = with_calibration(rig, calibration(
        rig, {'finger_left': line_entry(rig, 'finger_left', 0.3, 0.2)}))
    assert JamBehaviour(left_only, ('left',)).timeout_s < rig.behaviour.jam_timeout_s
    assert JamBehaviour(left_only).timeout_s == rig.behaviour.jam_timeout_s  # right: nominal
    # The chamber settles 4 kPa short of the regulator: a 3 kPa tolerance is never reached.
    short = fingers_calibrated(rig, 0.3, offset_pa=-4_000.0)
    assert JamBehaviour(short).timeout_s == rig.behaviour.jam_timeout_s
    assert JamBehaviour(fingers_calibrated(rig, 0.3), timeout_s=7.5).timeout_s == 7.5


def test_each_shape_lock_phase_gets_the_timeout_of_the_line_it_drives() -> None:
    rig = sim_rig()
    crig = with_calibration(rig, calibration(rig, {
        'actuator': line_entry(rig, 'actuator', 0.8, 0.6),
        'lock': line_entry(rig, 'lock', 0.3, 0.2)}))
    lock = ShapeLockBehaviour(crig)
    b = rig.behaviour
    pressurize = euler_crossing(0.0, b.lock_actuator_pressure_pa,
                                b.lock_actuator_pressure_pa - b.lock_tolerance_pa, 0.8, 0.05)
    jam = euler_crossing(0.0, b.lock_vacuum_pa, b.lock_vacuum_pa + b.lock_tolerance_pa, 0.3,
                         0.05)
    top = min(rig.regulator_of('actuator').range_pa[1], rig.safety.pressure_limit_pa)
    vent = euler_crossing(top, 0.0, b.vent_threshold_pa, 0.6, 0.05)
    want = {'pressurize': pressurize, 'jam': jam, 'vent_actuator': vent}
    for phase, seconds in want.items():
        assert lock.phase_timeouts_s[phase] == pytest.approx(
            TIMEOUT_FACTOR * seconds + TIMEOUT_MARGIN_S, rel=1e-3), phase
    assert lock.timeout_s == max(lock.phase_timeouts_s.values())
    assert ShapeLockBehaviour(rig).phase_timeouts_s == dict.fromkeys(
        lock.phase_timeouts_s, b.lock_timeout_s)


def test_a_release_is_never_given_less_than_its_nominal_timeout() -> None:
    rig = sim_rig()
    nominal = rig.behaviour.release_timeout_s

    def everything(fill_s: float, exhaust_s: float) -> RigDescription:
        return with_calibration(rig, calibration(rig, {
            n: line_entry(rig, n, fill_s, exhaust_s) for n in rig.lines}))

    assert ReleaseBehaviour(everything(0.3, 0.2)).timeout_s == nominal
    slow = ReleaseBehaviour(everything(3.0, 3.0)).timeout_s
    farthest = max(max(abs(lo - s.home_travel_m), abs(hi - s.home_travel_m))
                   for s in rig.fingers.values() for lo, hi in (s.travel_limits_m,))
    relax = farthest / rig.behaviour.release_speed_m_s + TIMEOUT_MARGIN_S
    starts = []
    for name in rig.lines:
        lo, hi = rig.regulator_of(name).range_pa
        vacuum = rig.lines[name].kind.name == 'VACUUM'
        starts.append(max(lo, rig.safety.vacuum_limit_pa) if vacuum
                      else min(hi, rig.safety.pressure_limit_pa))
    vent_s = max(euler_crossing(p, 0.0, math.copysign(rig.behaviour.vent_threshold_pa, p), 3.0,
                                0.05) for p in starts)
    assert slow == pytest.approx(relax + TIMEOUT_FACTOR * vent_s + TIMEOUT_MARGIN_S, rel=1e-3)
    assert slow > nominal


def test_the_fitted_mu_is_the_one_set_stiffness_and_the_live_prediction_use() -> None:
    rig = sim_rig()
    crig = fingers_calibrated(rig, 0.5, mu=0.9)
    assert calibration_of(crig) is not None and calibration_of(rig) is None
    nominal_mu = rig.fingers['left'].jamming.friction_coefficient
    assert crig.nominal_mu == {'left': nominal_mu, 'right': nominal_mu}
    spec = rig.fingers['left']
    by_hand = finger_model(dataclasses.replace(spec, jamming=dataclasses.replace(
        spec.jamming, friction_coefficient=0.9)))
    moment = float(by_hand.cable_moment(rig.behaviour.pinch_target_tension_n))
    calibrated = finger_model(crig.fingers['left'])  # what set_stiffness builds
    assert calibrated.equivalent_bending_stiffness(moment, 60_000.0) == pytest.approx(
        by_hand.equivalent_bending_stiffness(moment, 60_000.0), rel=1e-12)
    live = FingerPredictor(crig).predict('left', -60_000.0, 0.0)
    nominal_live = FingerPredictor(rig).predict('left', -60_000.0, 0.0)
    assert live.bending_stiffness_nm2 == pytest.approx(
        float(by_hand.equivalent_bending_stiffness(1e-12, 60_000.0)), rel=1e-9)
    assert live.tip_stiffness_n_m == pytest.approx(
        float(by_hand.tip_force_stiffness(60_000.0)), rel=1e-9)
    assert FingerPredictor(crig).predict('left', -60_000.0, 30.0).bending_stiffness_nm2 != \
        FingerPredictor(rig).predict('left', -60_000.0, 30.0).bending_stiffness_nm2
    assert nominal_live.vacuum_pa == live.vacuum_pa == 60_000.0


def test_a_calibration_of_another_rig_is_not_applied() -> None:
    rig = sim_rig()
    other = dataclasses.replace(rig, name='another_rig')
    cal = calibration(rig, {'finger_left': line_entry(rig, 'finger_left', 0.3, 0.2)})
    with pytest.raises(ValueError,
                       match="calibration is of rig 'jamming_grasper_sim', not 'another_rig'"):
        with_calibration(other, cal)
    with pytest.raises(ValueError, match='already carries a calibration'):
        with_calibration(with_calibration(rig, cal), cal)


# ------------------------------------------------------------------ jam before lift
def _obs(t: float, left: float, right: float) -> Observation:
    return Observation(t, {'finger_left': LineObservation(left, ValveState.PRESSURIZE),
                           'finger_right': LineObservation(right, ValveState.PRESSURIZE)}, {})


def _needed_vacuum(rig: RigDescription, finger: str, target_pa: float) -> float:
    model = finger_model(rig.fingers[finger])
    moment = float(model.cable_moment(rig.behaviour.pinch_target_tension_n))
    need = STIFFNESS_FRACTION * float(model.equivalent_bending_stiffness(moment, target_pa))
    lo, hi = 0.0, target_pa
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if model.equivalent_bending_stiffness(moment, mid) < need else (lo,
                                                                                         mid)
    return -hi


def test_without_a_calibration_a_pinch_lifts_only_once_the_pump_down_is_complete() -> None:
    rig = sim_rig()
    b = rig.behaviour
    lift = JamBeforeLift(rig, ('left', 'right'), b.jam_vacuum_pa, b.pinch_target_tension_n,
                         b.grasp_speed_m_s)
    assert not lift.ready(_obs(0.0, -81_000.0, -83_000.0))
    assert lift.ready(_obs(0.0, -82_100.0, -83_000.0))


def test_with_a_calibration_a_pinch_lifts_once_the_model_says_the_fingers_will_be_stiff_enough(
) -> None:
    rig = sim_rig()
    b = rig.behaviour
    crig = fingers_calibrated(rig, 0.5, mu=0.9, slack_m=0.001)
    lift = JamBeforeLift(crig, ('left', 'right'), b.jam_vacuum_pa, b.pinch_target_tension_n,
                         b.grasp_speed_m_s)
    required = _needed_vacuum(crig, 'left', -b.jam_vacuum_pa)
    assert lift.fingers['left'].required_pa == pytest.approx(
        min(required, b.jammed_threshold_pa), abs=1.0)
    lead = 0.001 / b.grasp_speed_m_s
    assert lift.fingers['left'].lead_s == pytest.approx(lead)
    # The reading from which, lead_s later, the first-order fill is at the required vacuum.
    at_lift = -85_000.0 + (lift.fingers['left'].required_pa + 85_000.0) / math.exp(-lead / 0.5)
    assert at_lift > b.jam_vacuum_pa + b.jam_tolerance_pa  # earlier than the full pump-down
    early = max(at_lift, b.jam_vacuum_pa + b.hold_band_pa)
    assert lift.ready(_obs(0.0, early - 150.0, early - 150.0))
    assert not lift.ready(_obs(0.0, early + 150.0, early - 150.0))
    assert not lift.ready(_obs(0.0, b.jammed_threshold_pa + 1.0, -84_000.0))
