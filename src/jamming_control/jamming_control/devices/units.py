"""Pressure unit conversions between device units and SI pascals.

Convention of this stack: gauge pressure is signed, in Pa, negative = vacuum; absolute pressure is
in Pa and never negative. Device units keep their label in names (``setpoint_psig``).
All functions are pure and thread-safe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from jamming_control.errors import ConfigError

#: Standard atmosphere, Pa (the default ambient pressure).
STANDARD_ATMOSPHERE_PA = 101_325.0

#: Pascals per one unit of the named pressure unit (exact where the unit is defined exactly).
PA_PER_UNIT: dict[str, float] = {
    'PA': 1.0,
    'HPA': 100.0,
    'KPA': 1_000.0,
    'MPA': 1_000_000.0,
    'MBAR': 100.0,
    'BAR': 100_000.0,
    'PSI': 6_894.757293168361,  # 0.45359237 kgf * 9.80665 / 0.0254**2
    'ATM': STANDARD_ATMOSPHERE_PA,
    'TORR': STANDARD_ATMOSPHERE_PA / 760.0,
    'MMHG': 133.322387415,
    'INHG': 3_386.389,
    'INH2O': 249.08891,
    'CMH2O': 98.0665,
}


class PressureReference(Enum):
    """Whether a device reading is relative to ambient (gauge) or to vacuum (absolute)."""

    GAUGE = 'gauge'
    ABSOLUTE = 'absolute'


@dataclass(frozen=True)
class PressureUnit:
    """A device pressure unit: label as the device prints it, scale to Pa, reference."""

    label: str
    pa_per_unit: float
    reference: PressureReference

    def to_pa(self, value: float) -> float:
        """Convert a reading in this unit to Pa in the same reference (gauge or absolute)."""
        return value * self.pa_per_unit

    def from_pa(self, value_pa: float) -> float:
        """Convert Pa (in this unit's reference) to this unit."""
        return value_pa / self.pa_per_unit


def parse_pressure_unit(label: str, default_reference: PressureReference | None = None) -> (
    PressureUnit
):
    """Decode a device unit label such as ``PSIG``, ``PSIA``, ``kPa``, ``kPaG``, ``barA``.

    A trailing ``G``/``A`` selects gauge/absolute; a label without one (``kPa``, ``mbar``)
    takes ``default_reference``. Case-insensitive.

    :raises ConfigError: unknown label, or no reference can be decided.
    """
    text = label.strip()
    key = text.upper()
    reference: PressureReference | None = None
    base = key
    if key not in PA_PER_UNIT and len(key) > 1 and key[-1] in 'GA' and key[:-1] in PA_PER_UNIT:
        base = key[:-1]
        reference = PressureReference.GAUGE if key[-1] == 'G' else PressureReference.ABSOLUTE
    if base not in PA_PER_UNIT:
        known = ', '.join(sorted(PA_PER_UNIT))
        raise ConfigError(
            f'unknown pressure unit {label!r}: expected one of {known}, optionally suffixed '
            'G (gauge) or A (absolute)'
        )
    if reference is None:
        reference = default_reference
    if reference is None:
        raise ConfigError(
            f'pressure unit {label!r} does not say gauge or absolute: suffix G or A or '
            'configure the reference'
        )
    return PressureUnit(label=text, pa_per_unit=PA_PER_UNIT[base], reference=reference)


def gauge_to_absolute(gauge_pa: float, ambient_pa: float = STANDARD_ATMOSPHERE_PA) -> float:
    """Absolute pressure (Pa) of a gauge pressure (Pa, negative = vacuum) at ``ambient_pa``."""
    return gauge_pa + ambient_pa


def absolute_to_gauge(absolute_pa: float, ambient_pa: float = STANDARD_ATMOSPHERE_PA) -> float:
    """Gauge pressure (Pa, negative = vacuum) of an absolute pressure (Pa) at ``ambient_pa``."""
    return absolute_pa - ambient_pa


def check_ambient(ambient_pa: float) -> float:
    """Return ``ambient_pa`` if it is a plausible ambient pressure, else raise ConfigError."""
    if not math.isfinite(ambient_pa) or not 10_000.0 <= ambient_pa <= 120_000.0:
        raise ConfigError(
            f'ambient_pa must be a finite pressure in [10000, 120000] Pa, got {ambient_pa!r}'
        )
    return ambient_pa


def device_to_gauge_pa(value: float, unit: PressureUnit, ambient_pa: float) -> float:
    """Convert a device reading in ``unit`` to gauge Pa (absolute units minus ``ambient_pa``)."""
    pa = unit.to_pa(value)
    if unit.reference is PressureReference.ABSOLUTE:
        return absolute_to_gauge(pa, ambient_pa)
    return pa


def gauge_pa_to_device(gauge_pa: float, unit: PressureUnit, ambient_pa: float) -> float:
    """Gauge Pa as a value in device ``unit`` (absolute units add ``ambient_pa``)."""
    if unit.reference is PressureReference.ABSOLUTE:
        return unit.from_pa(gauge_to_absolute(gauge_pa, ambient_pa))
    return unit.from_pa(gauge_pa)
