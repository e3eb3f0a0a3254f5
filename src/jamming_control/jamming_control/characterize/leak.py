"""Online leak estimation of a held line (pure; the mode manager's hold monitor uses it).

:class:`LeakEstimator` takes the chamber sensor (and the regulator reading) of one line while it
holds, and estimates the pressure decay rate by least squares over a sliding window
(``window_s``). :meth:`LeakEstimator.assess` compares it with the calibrated baseline
(``calibration.yaml``'s ``leak_rate_pa_s`` at ``leak_test_pressure_pa``, scaled linearly with
|p|: a leak through a linear conductance decays as ``dp/dt = -p / tau_leak``):

* ``OK``: within ``warn_factor`` x baseline (or not resolved: under 3 sensor counts over the
  window);
* ``WARN``: above it;
* ``FAULT``: at this rate |p| would fall below ``lose_pa`` (the jammed threshold: the grasp or
  the shape lock is lost) within ``fault_horizon_s``; the message gives the rate and the time.

The cause is told apart with the regulator's own sensor: with the inlet open (PRESSURIZE), a
chamber drifting while the regulator reading holds its setpoint is a leak larger than the inlet
can feed, and a regulator reading that drifts with it is a regulator that stopped regulating;
on HOLD (inlet closed) the regulator is not connected to the chamber and any decay is a leak.
With the inlet open and the line's calibration (its inlet time constant ``V / G_in`` and the
settled regulator-minus-chamber offset), the leak the regulator feeds is estimated from the
difference of the two sensors (:meth:`LeakEstimator._assess_fed`), and a regulator short of its
setpoint is a regulator that stopped (not a leak).

Units: s, gauge Pa, Pa/s. Not thread-safe (one per line, fed from one thread).
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import dataclass

from jamming_control.characterize.errors import CharacterizeError

OK, WARN, FAULT = 'OK', 'WARN', 'FAULT'


@dataclass(frozen=True)
class LeakAssessment:
    """One assessment of a held line."""

    level: str  # OK, WARN or FAULT
    rate_pa_s: float  # |p| lost per second (>= 0 when leaking), Pa/s
    baseline_pa_s: float  # the calibrated rate scaled to the present pressure, Pa/s
    time_to_lose_s: float  # until |p| < lose_pa at this rate (inf when not leaking)
    cause: str  # 'leak', 'regulator' or '' (OK)
    resolved: bool
    message: str


class LeakEstimator:
    """Sliding-window decay rate of one line (see the module docstring)."""

    def __init__(self, line: str, resolution_pa: float, window_s: float = 5.0) -> None:
        if not (math.isfinite(resolution_pa) and resolution_pa > 0.0):
            raise CharacterizeError(f'{line}: sensor resolution must be > 0, got {resolution_pa}')
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise CharacterizeError(f'{line}: leak window must be > 0 s, got {window_s}')
        self.line = line
        self.resolution_pa = resolution_pa
        self.window_s = window_s
        self._samples: deque[tuple[float, float, float]] = deque()

    def reset(self) -> None:
        """Forget the samples (the line left HOLD, or its target changed)."""
        self._samples.clear()

    def add(self, t: float, chamber_pa: float, regulator_pa: float = math.nan) -> None:
        """One reading at time ``t`` (s, increasing). Non-finite chamber values are skipped."""
        if not math.isfinite(chamber_pa):
            return
        if self._samples and t <= self._samples[-1][0]:
            return
        self._samples.append((t, chamber_pa, regulator_pa))
        while self._samples and self._samples[0][0] < t - self.window_s:
            self._samples.popleft()

    def _slope(self, index: int) -> tuple[float, float]:
        pts = [(s[0], s[index]) for s in self._samples if math.isfinite(s[index])]
        n = len(pts)
        if n < 3:
            return 0.0, math.inf
        mt = sum(p[0] for p in pts) / n
        my = sum(p[1] for p in pts) / n
        stt = sum((p[0] - mt) ** 2 for p in pts)
        if stt <= 0.0:
            return 0.0, math.inf
        slope = sum((p[0] - mt) * (p[1] - my) for p in pts) / stt
        return slope, math.sqrt(stt / n)

    def _fed_terms(self, sign: float) -> tuple[float, float] | None:
        """(mean |p_r| - |p|, |p| lost per second) over one interval; None if too short.

        The interval runs between the centres ``ta``, ``tb`` of the window's first and last
        10 % (whose averages give |p| there, against the sensor's noise); the difference is
        integrated (trapezoids) over the same interval, so the two terms of the mass balance
        cover the same time even while the chamber still settles.
        """
        samples = [s for s in self._samples if math.isfinite(s[2])]
        if len(samples) < 3:
            return None
        t0, t1 = samples[0][0], samples[-1][0]
        edge = 0.1 * (t1 - t0)
        first = [s for s in samples if s[0] <= t0 + edge]
        last = [s for s in samples if s[0] >= t1 - edge]
        ta = sum(s[0] for s in first) / len(first)
        tb = sum(s[0] for s in last) / len(last)
        if tb <= ta:
            return None
        pa = sign * sum(s[1] for s in first) / len(first)
        pb = sign * sum(s[1] for s in last) / len(last)
        inner = [(s[0], sign * (s[2] - s[1])) for s in samples if ta <= s[0] <= tb]
        if len(inner) < 2:
            return None
        area = sum(0.5 * (a[1] + b[1]) * (b[0] - a[0]) for a, b in itertools.pairwise(inner))
        return area / (inner[-1][0] - inner[0][0]), -(pb - pa) / (tb - ta)

    def assess(self, baseline_rate_pa_s: float, baseline_pressure_pa: float, lose_pa: float,
               warn_factor: float = 3.0, fault_horizon_s: float = 60.0,
               inlet_open: bool = False, inlet_time_constant_s: float | None = None,
               regulator_offset_pa: float = 0.0,
               setpoint_pa: float = math.nan) -> LeakAssessment:
        """Assess the window. ``lose_pa``: |p| below which the hold is lost (Pa, > 0).

        With ``inlet_open`` and ``inlet_time_constant_s`` (``V / G_in`` of a calibration) the
        fed estimate is used (see :meth:`_assess_fed`); otherwise the decay of the chamber.
        """
        if not self._samples:
            return LeakAssessment(OK, 0.0, 0.0, math.inf, '', False, f'{self.line}: no samples')
        p_now = self._samples[-1][1]
        scale = abs(p_now) / abs(baseline_pressure_pa) if baseline_pressure_pa else 1.0
        baseline = max(baseline_rate_pa_s, 0.0) * scale
        if inlet_open and inlet_time_constant_s is not None:
            return self._assess_fed(baseline, lose_pa, warn_factor, fault_horizon_s,
                                    inlet_time_constant_s, regulator_offset_pa, setpoint_pa)
        slope, _ = self._slope(1)
        span = self._samples[-1][0] - self._samples[0][0]
        toward_ambient = slope if p_now < 0.0 else -slope  # |p| lost per second
        rate = max(toward_ambient, 0.0)
        resolved = abs(slope) * span >= 3.0 * self.resolution_pa and span >= 0.5 * self.window_s
        if not resolved or rate <= warn_factor * baseline:
            return LeakAssessment(OK, rate, baseline, math.inf, '', resolved,
                                  f'{self.line}: leak {rate:.3g} Pa/s (baseline {baseline:.3g})')
        margin = abs(p_now) - lose_pa
        time_to_lose = margin / rate if rate > 0.0 else math.inf
        cause = 'leak'
        if inlet_open:
            reg_slope, _ = self._slope(2)
            if abs(reg_slope) * span >= 3.0 * self.resolution_pa:
                cause = 'regulator'
        return self._judged(rate, baseline, time_to_lose, cause, lose_pa, fault_horizon_s)

    def _judged(self, rate: float, baseline: float, time_to_lose: float, cause: str,
                lose_pa: float, fault_horizon_s: float, detail: str = '') -> LeakAssessment:
        why = detail or 'its own reading drifts with the chamber'
        what = (f'the regulator stopped regulating ({why}): the chamber loses'
                if cause == 'regulator' else 'leak of')
        times = f'{rate / max(baseline, 1e-9):.1f} x' if baseline > 0.0 else 'no'
        if time_to_lose <= fault_horizon_s:
            return LeakAssessment(
                FAULT, rate, baseline, time_to_lose, cause, True,
                f'{self.line}: {what} {rate:.3g} Pa/s ({times} baseline {baseline:.3g} Pa/s) '
                f'loses the hold (|p| < {lose_pa:.0f} Pa) in {max(time_to_lose, 0.0):.0f} s')
        lost = ('the regulator keeps it above the lose level' if math.isinf(time_to_lose)
                else f'hold lost in {time_to_lose:.0f} s at this rate')
        return LeakAssessment(
            WARN, rate, baseline, time_to_lose, cause, True,
            f'{self.line}: {what} {rate:.3g} Pa/s, {times} baseline {baseline:.3g} Pa/s; '
            f'{lost}')

    def _assess_fed(self, baseline: float, lose_pa: float, warn_factor: float,
                    fault_horizon_s: float, tau_in: float, offset_pa: float,
                    setpoint_pa: float) -> LeakAssessment:
        """The leak of a line held with its inlet open (the regulator feeds the leak).

        Chamber mass balance in magnitudes (s = sign of the hold): ``d|p|/dt = (|p_r| - |p|) /
        tau_in - R``, R = ``G_leak |p| / V`` the leak rate (what the line would lose per second
        with its inlet closed). Over the window: ``R = baseline + (mean(|p_r| - |p|) -
        s offset) / tau_in + loss``, ``offset`` the calibrated settled regulator-minus-chamber
        difference (it holds the baseline leak's share and the sensors' relative bias) and
        ``loss`` the |p| lost per second, both over the same interval (:meth:`_fed_terms`).
        Resolved once the window is full; a rate counts over ``max(warn_factor x baseline,
        baseline + 3 counts / tau_in)``. The hold is lost only if the fed equilibrium
        ``|p_r| / (1 + G_leak/G_in)`` (``G_leak/G_in = R tau_in / |p|``) is under ``lose_pa``:
        after ``tau ln((|p| - |p_ss|) / (lose_pa - |p_ss|))``, ``tau = tau_in / (1 +
        G_leak/G_in)``; else never. A regulator
        whose own reading is more than ``max(3 counts, 2 %)`` off ``setpoint_pa``, away from
        it toward ambient, stopped regulating: cause 'regulator', the rate is the chamber's
        loss and the time its linear extrapolation.
        """
        p_now = self._samples[-1][1]
        sign = -1.0 if (setpoint_pa < 0.0 if math.isfinite(setpoint_pa) else p_now < 0.0) \
            else 1.0
        span = self._samples[-1][0] - self._samples[0][0]
        floor = 3.0 * self.resolution_pa / tau_in
        terms = self._fed_terms(sign) if span >= 0.9 * self.window_s else None
        if terms is None:
            return LeakAssessment(OK, 0.0, baseline, math.inf, '', False,
                                  f'{self.line}: leak not resolved yet (window filling, '
                                  f'baseline {baseline:.3g} Pa/s)')
        diff, loss = terms
        reg_now = next(s[2] for s in reversed(self._samples) if math.isfinite(s[2]))
        if math.isfinite(setpoint_pa):
            off = sign * (setpoint_pa - reg_now)  # > 0: the regulator is short of its setpoint
            band = max(3.0 * self.resolution_pa, 0.02 * abs(setpoint_pa))
            if off > band:
                rate = max(loss, 0.0)
                margin = abs(p_now) - lose_pa
                time_to_lose = margin / rate if rate > 0.0 else math.inf
                detail = (f'its own reading {reg_now / 1000.0:.1f} kPa is {off / 1000.0:.1f} kPa '
                          f'short of its {setpoint_pa / 1000.0:.1f} kPa setpoint and the chamber '
                          'follows; not a leak: check the regulator and its supply')
                return self._judged(rate, baseline, time_to_lose, 'regulator', lose_pa,
                                    fault_horizon_s, detail)
        rate = max(baseline + (diff - sign * offset_pa) / tau_in + loss, 0.0)
        if rate <= max(warn_factor * baseline, baseline + floor):
            return LeakAssessment(OK, rate, baseline, math.inf, '', True,
                                  f'{self.line}: leak {rate:.3g} Pa/s (baseline {baseline:.3g}, '
                                  f'fed by the open inlet)')
        p_abs = abs(p_now)
        ratio = rate * tau_in / p_abs if p_abs > 0.0 else math.inf  # G_leak / G_in
        settled = abs(reg_now) / (1.0 + ratio)
        if settled >= lose_pa:
            time_to_lose = math.inf
        elif p_abs <= lose_pa:
            time_to_lose = 0.0
        else:
            time_to_lose = tau_in / (1.0 + ratio) * math.log(
                (p_abs - settled) / (lose_pa - settled))
        return self._judged(rate, baseline, time_to_lose, 'leak', lose_pa, fault_horizon_s)
