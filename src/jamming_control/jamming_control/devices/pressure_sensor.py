"""Ratiometric analog pressure sensors on a 10-bit ADC (each line's chamber sensor).

Transfer function (Honeywell ABP / TruStability family, "10 % to 90 % of supply"):
``V_out / V_supply = 0.1 + 0.8 (p - p_min) / (p_max - p_min)``; the ADC is referenced to the
same supply, so ``counts = 1023 V_out / V_supply``. Hence

    p = p_min + (counts / 1023 - 0.1) / 0.8 * (p_max - p_min)        [Pa, gauge]

Counts outside the 10-90 % band by more than ``margin`` mean a broken wire or a sensor out of
range: that is an error, never a clamped or NaN value. Resolution is
``(p_max - p_min) / (0.8 * 1023)``: 122 Pa per count for a 100 kPa span.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from jamming_control.errors import ConfigError, ProtocolError

ADC_FULL_SCALE = 1023


@dataclass(frozen=True)
class RatiometricSensor:
    """One sensor: its gauge range (Pa) and the tolerated excursion beyond 10-90 % (fraction)."""

    min_pa: float
    max_pa: float
    margin: float = 0.05

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_pa) and math.isfinite(self.max_pa)
                and self.min_pa < self.max_pa):
            raise ConfigError(f'pressure sensor range must be finite min < max, got '
                              f'[{self.min_pa}, {self.max_pa}] Pa')
        if not 0.0 <= self.margin < 0.1:
            raise ConfigError(f'pressure sensor margin must be in [0, 0.1), got {self.margin}')

    @property
    def resolution_pa(self) -> float:
        """Pressure step of one ADC count, Pa."""
        return (self.max_pa - self.min_pa) / (0.8 * ADC_FULL_SCALE)

    def counts_to_pa(self, counts: int) -> float:
        """Gauge pressure (Pa) for an ADC count.

        :raises ProtocolError: the count is outside the sensor's output band (open wire, short,
            or pressure beyond the sensor's range).
        """
        fraction = counts / ADC_FULL_SCALE
        if not 0.1 - self.margin <= fraction <= 0.9 + self.margin:
            raise ProtocolError(
                f'pressure sensor reads {counts} counts ({fraction * 100:.1f} % of supply), '
                'outside its 10-90 % output band: check the wiring')
        return self.min_pa + (fraction - 0.1) / 0.8 * (self.max_pa - self.min_pa)
