"""The travel ramp and the contact detector used by the turnbuckle node."""

from __future__ import annotations

import math

import pytest
from jamming_control.devices.cable_motion import ContactDetector, ContactSettings, TravelRamp
from jamming_control.errors import ConfigError, LimitError


def test_the_ramp_moves_at_the_given_speed_and_stops_exactly_on_the_goal() -> None:
    ramp = TravelRamp()
    ramp.start(0.0, 0.010, 0.004)  # 10 mm at 4 mm/s: 2.5 s
    points = [ramp.step(0.5) for _ in range(6)]
    assert points == pytest.approx([0.002, 0.004, 0.006, 0.008, 0.010, 0.010])
    assert ramp.done


def test_the_ramp_runs_backwards_when_relaxing() -> None:
    ramp = TravelRamp()
    ramp.start(0.005, 0.0, 0.01)
    assert ramp.step(0.1) == pytest.approx(0.004)


def test_stopping_the_ramp_holds_where_the_cable_is() -> None:
    ramp = TravelRamp()
    ramp.start(0.0, 0.02, 0.01)
    ramp.step(0.5)
    ramp.stop_at(0.0042)
    assert ramp.done
    assert ramp.step(1.0) == pytest.approx(0.0042)


def test_a_ramp_with_a_nan_goal_or_zero_speed_is_refused() -> None:
    ramp = TravelRamp()
    with pytest.raises(LimitError, match='travel ramp goal_m must be finite, got nan'):
        ramp.start(0.0, math.nan, 0.01)
    with pytest.raises(LimitError, match=r'travel ramp speed must be positive, got 0\.0 m/s'):
        ramp.start(0.0, 0.01, 0.0)


def test_contact_is_a_tension_rise_above_the_baseline() -> None:
    detector = ContactDetector(ContactSettings(tension_rise_n=2.0))
    detector.reset(1.0)
    assert not detector.update(0.0, 2.9, 0.001, 0.001)
    assert detector.update(0.1, 3.0, 0.002, 0.002)
    assert detector.reason == 'tension rose 2.00 N above 1.00 N'


def test_contact_is_a_stall_that_lasts_the_stall_time() -> None:
    detector = ContactDetector(ContactSettings(stall_lag_m=0.002, stall_time_s=0.3))
    detector.reset(0.0)
    assert not detector.update(0.0, 0.0, 0.000, 0.003)   # lag 3 mm starts
    assert not detector.update(0.2, 0.0, 0.000, 0.004)
    assert detector.update(0.3, 0.0, 0.000, 0.005)
    assert detector.reason == 'travel stalled 5.0 mm behind the ramp for 0.30 s'


def test_a_lag_that_recovers_is_not_contact() -> None:
    detector = ContactDetector(ContactSettings(stall_lag_m=0.002, stall_time_s=0.3))
    detector.reset(0.0)
    detector.update(0.0, 0.0, 0.000, 0.003)
    detector.update(0.2, 0.0, 0.003, 0.004)   # caught up: the timer restarts
    assert not detector.update(0.4, 0.0, 0.001, 0.004)


def test_contact_settings_must_be_positive() -> None:
    with pytest.raises(ConfigError, match='contact stall_time_s must be finite and positive'):
        ContactSettings(stall_time_s=0.0)
