"""Pressure unit conversions against hand-written constants."""

from __future__ import annotations

import pytest
from jamming_control.devices import units
from jamming_control.errors import ConfigError


def test_one_psi_is_6894_757_pascals() -> None:
    psig = units.parse_pressure_unit('PSIG')
    assert psig.reference is units.PressureReference.GAUGE
    assert psig.to_pa(1.0) == pytest.approx(6894.757, abs=1e-3)


def test_an_absolute_reading_of_one_atmosphere_is_zero_gauge() -> None:
    psia = units.parse_pressure_unit('PSIA')
    assert units.device_to_gauge_pa(14.69595, psia, 101_325.0) == pytest.approx(0.0, abs=0.1)
    assert units.gauge_pa_to_device(-101_325.0, psia, 101_325.0) == pytest.approx(0.0)


def test_labels_without_a_reference_take_the_default() -> None:
    kpa = units.parse_pressure_unit('kPa', units.PressureReference.GAUGE)
    assert kpa.to_pa(-70.0) == -70_000.0
    assert units.parse_pressure_unit('barA').reference is units.PressureReference.ABSOLUTE
    with pytest.raises(ConfigError, match="pressure unit 'kPa' does not say gauge or absolute"):
        units.parse_pressure_unit('kPa')


def test_unknown_units_and_implausible_ambients_are_refused() -> None:
    with pytest.raises(ConfigError, match="unknown pressure unit 'furlong'"):
        units.parse_pressure_unit('furlong')
    with pytest.raises(ConfigError, match='ambient_pa must be a finite pressure'):
        units.check_ambient(float('nan'))
