"""The chamber pressure sensors' transfer function, against hand-computed counts."""

from __future__ import annotations

import pytest
from jamming_control.devices.pressure_sensor import RatiometricSensor
from jamming_control.errors import ConfigError, ProtocolError

VACUUM = RatiometricSensor(-100_000.0, 0.0)


def test_ten_percent_of_supply_is_the_bottom_of_the_range() -> None:
    # 10 % of 1023 counts = 102.3; 102 counts is 0.3 count below: -100 kPa + 0.3 * 122.2 Pa.
    assert VACUUM.counts_to_pa(102) == pytest.approx(-100_000.0 - 0.3 / 818.4 * 100_000.0)


def test_half_supply_is_the_middle_of_the_range() -> None:
    # 0.5 * 1023 = 511.5 counts is mid-range (-50 kPa); 512 counts is half a count above.
    assert VACUUM.counts_to_pa(512) == pytest.approx(-50_000.0 + 0.5 / 818.4 * 100_000.0)


def test_ninety_percent_of_supply_is_the_top_of_the_range() -> None:
    assert VACUUM.counts_to_pa(921) == pytest.approx(0.0 + 0.3 / 818.4 * 100_000.0)


def test_one_count_is_a_hundred_and_twenty_two_pascal_for_a_hundred_kilopascal_span() -> None:
    assert VACUUM.resolution_pa == pytest.approx(122.19, abs=0.01)


@pytest.mark.parametrize('counts', [0, 40, 1000, 1023])
def test_an_open_wire_or_short_is_an_error_not_a_value(counts: int) -> None:
    with pytest.raises(ProtocolError, match=r'outside its 10-90 % output band: check the wiring'):
        VACUUM.counts_to_pa(counts)


def test_a_reversed_range_is_refused() -> None:
    with pytest.raises(ConfigError, match=r'range must be finite min < max, got \[0.0, -1.0\]'):
        RatiometricSensor(0.0, -1.0)
