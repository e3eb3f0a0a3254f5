"""Shared parts of the grasps: contact watch of one cable and the tensioning loop."""

from __future__ import annotations

import math
from collections.abc import Generator, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from jamming_sim.model.materials import FloatArray
from jamming_sim.rig_description import RigDescription
from jamming_sim.rig_models import finger_model

from jamming_control.errors import LimitError
from jamming_control.modes.behaviours.base import (
    _NO_HOLDS,
    Behaviour,
    Outcome,
    _or_default,
    _positive,
    _select_fingers,
)
from jamming_control.modes.finger_view import FreeBending, free_bending
from jamming_control.modes.machine import Mode
from jamming_control.modes.observation import (
    CableMode,
    FingerObservation,
    MoveCable,
    StopCable,
)

#: Contact from the tension-vs-travel curve (see :class:`_ContactCurve`). Calibration: at least
#: this many samples over at least this much cable travel (m) ...
CURVE_MIN_SAMPLES = 5
CURVE_MIN_SPAN_M = 0.0004
#: ... taken below this fraction of the jammed stacks' slip tension (the stiff, cohesive finger),
#: or, for a vented finger, over the first this much cable travel (m) of the watch.
CURVE_SLIP_FRACTION = 0.85
CURVE_WINDOW_M = 0.0015
#: Contact: the median of the latest CURVE_MEDIAN_OF samples' tension excess over the free-
#: bending curve reaches CURVE_EXCESS_N plus CURVE_SIGMAS standard errors of the calibration's
#: prediction at that travel. Chosen on 15 recorded sim pinches (10 on the 25 mm ball, 5 with
#: no object, under the shared machine's load): no contact without an object (0 of 10 fingers),
#: 15 of 20 fingers on the ball; 1.0 N + 1 sigma also gave 0 of 10 but 14 of 20, 2.0 N + 0 sigma
#: 1 false contact of 10.
CURVE_MEDIAN_OF = 7
CURVE_EXCESS_N = 1.5
CURVE_SIGMAS = 0.5


def _line_fit(x: FloatArray, y: FloatArray) -> tuple[float, float, float]:
    """(slope, intercept, residual standard deviation) of the least-squares line y(x)."""
    mx, my = float(x.mean()), float(y.mean())
    sxx = float(np.sum((x - mx) ** 2))
    slope = float(np.sum((x - mx) * (y - my))) / sxx if sxx > 0.0 else 0.0
    intercept = my - slope * mx
    dof = max(len(x) - 2, 1)
    sigma = math.sqrt(float(np.sum((y - intercept - slope * x) ** 2)) / dof)
    return slope, intercept, sigma


@dataclass(frozen=True)
class CurveContact:
    """Where one finger's cable left its free-bending curve (SI).

    ``travel_m`` / ``tension_n``: the knee, where the excess over the free-bending curve starts;
    ``slack_m``: the travel at which the cable takes up tension (zero-tension intercept of the
    calibration: slack plus the drive's reading lag); ``detected_travel_m`` /
    ``detected_tension_n`` / ``excess_n``: where the excess passed the threshold, and its size.
    """

    travel_m: float
    tension_n: float
    slack_m: float
    detected_travel_m: float
    detected_tension_n: float
    excess_n: float

    def note(self) -> str:
        """The words of a grasp result."""
        return (f'contact at {self.travel_m * 1000.0:.2f} mm of cable '
                f'({(self.travel_m - self.slack_m) * 1000.0:.2f} mm past the slack), '
                f'{self.tension_n:.1f} N (the tension ran {self.excess_n:.1f} N above the '
                f'free-bending curve at {self.detected_travel_m * 1000.0:.1f} mm, '
                f'{self.detected_tension_n:.1f} N)')


class _ContactCurve:
    """Contact of one finger from its drive's tension and travel, against the free-bending curve.

    Physics (:mod:`jamming_sim.rig.fingers` is the sim's version): cable travel is the cable's own
    stretch plus what the finger's bending takes, ``x = x_0 + c T + arm theta(T)``. A finger that
    touches an object bends less per newton (the contact carries part of the moment), so from
    contact on the tension runs above the free-bending curve ``T_free(x)`` at the same travel.
    The slope alone does not show it for a jammed finger: its stacks slip at ``T_s`` (the model's
    ``mu P b H l / 3 / arm``), which softens the free bending more (4.8 -> 3.0 N/mm on the sim's
    finger) than the contact stiffens it again (3.0 -> 3.7 N/mm), and on the 25 mm ball the
    contact comes only 1.7 N after the slip.

    So: ``arm theta(T)`` comes from the stack's model (:func:`finger_view.free_bending`, measured
    vacuum); ``x_0`` and the cable compliance ``c`` (not in the rig description) are calibrated on
    the drive's own samples where the finger cannot have touched yet and its model is most
    certain: a jammed finger below ``CURVE_SLIP_FRACTION T_s`` (its cohesive stacks take ~4 % of
    the travel; the cable the rest), a vented one over its first ``CURVE_WINDOW_M``. The
    calibration fits tension on travel (the travel reading is exact, the current-based tension is
    noisy), drops samples beyond three robust sigmas and fits again. Afterwards each sample's
    excess ``e = T - T_free(x)`` is kept; contact is confirmed when the median of the latest
    ``CURVE_MEDIAN_OF`` excesses reaches ``CURVE_EXCESS_N`` plus ``CURVE_SIGMAS`` standard errors
    of the calibration line's prediction at that travel (a short calibration extrapolates
    worse). The knee is the hinge ``e = k max(0, x - x_k)`` of least squares.

    An object the finger reaches before the calibration ends (a jammed finger touching below
    ``CURVE_SLIP_FRACTION T_s``) is not seen this way: its calibration is already stiff.
    """

    def __init__(self, bending: FreeBending, start_travel_m: float,
                 confirm_travel_m: float) -> None:
        self.bending = bending
        self.start_travel_m = start_travel_m
        self.confirm_travel_m = confirm_travel_m
        self._calibration: list[tuple[float, float]] = []
        self._samples: list[tuple[float, float, float]] = []  # (travel, tension, excess)
        self._curve: tuple[FloatArray, FloatArray] | None = None  # (travels, tensions)
        self._fit: tuple[float, float, float, int] | None = None  # (sigma, mean x, sxx, n)
        self.slack_m = math.nan
        self.cable_compliance_m_per_n = math.nan
        self.unusable = ''
        self.contact: CurveContact | None = None

    def feed(self, travel_m: float, tension_n: float) -> CurveContact | None:
        """Feed one fresh sample; return the contact once it is confirmed (then always)."""
        if self.contact is not None or self.unusable:
            return self.contact
        if (travel_m - self.start_travel_m < 0.5 * self.confirm_travel_m
                or not (math.isfinite(travel_m) and math.isfinite(tension_n))):
            # The rotor is still accelerating: its current is not the cable's. The calibration
            # starts at half the confirm travel (the transient lasts ~0.25 mm at grasp speed on
            # the sim; its spikes are dropped as outliers) to get more of the short stiff range.
            return None
        if self._curve is None:
            slip = self.bending.slip_tension_n
            self._calibration.append((travel_m, tension_n))
            if slip > 0.0:
                # One noisy sample does not end it: the median of the latest three does.
                latest = sorted(t for _, t in self._calibration[-3:])[len(
                    self._calibration[-3:]) // 2]
                calibrating = latest <= CURVE_SLIP_FRACTION * slip
            else:
                calibrating = travel_m - self._calibration[0][0] < CURVE_WINDOW_M
            if calibrating:
                return None
            limit = CURVE_SLIP_FRACTION * slip if slip > 0.0 else math.inf
            self._calibration = [(x, t) for x, t in self._calibration if t <= limit]
            self._calibrate()
            if self._curve is None:
                return None
        return self._monitor(travel_m, tension_n)

    def _calibrate(self) -> None:
        samples = self._calibration
        if len(samples) < CURVE_MIN_SAMPLES:
            self.unusable = (f'{len(samples)} samples before the stacks slip, '
                             f'{CURVE_MIN_SAMPLES} needed')
            return
        xs = np.array([x for x, _ in samples])
        ts = np.array([t for _, t in samples])
        slope, intercept, sigma = _line_fit(xs, ts)
        residual = ts - intercept - slope * xs
        mad = float(np.median(np.abs(residual - np.median(residual))))
        keep = np.abs(residual) <= 3.0 * 1.4826 * mad if mad > 0.0 else np.ones(len(xs), bool)
        if int(np.count_nonzero(keep)) >= CURVE_MIN_SAMPLES:
            xs, ts = xs[keep], ts[keep]
            slope, intercept, sigma = _line_fit(xs, ts)
        span = float(xs.max() - xs.min())
        if span < CURVE_MIN_SPAN_M or slope <= 0.0:
            self.unusable = (f'calibration over {span * 1000.0:.2f} mm at '
                             f'{slope / 1000.0:.2f} N/mm')
            return
        low = intercept + slope * float(xs.min())
        high = intercept + slope * float(xs.max())
        finger = self.bending.compliance_m_per_n(max(low, 0.0), max(high, low + 1e-3))
        cable = 1.0 / slope - finger
        if cable <= 0.0:
            self.unusable = (f'the cable measured {1.0 / slope * 1000.0:.3f} mm/N, softer than '
                             f'the model finger alone ({finger * 1000.0:.3f} mm/N)')
            return
        self.slack_m = -intercept / slope
        self.cable_compliance_m_per_n = cable
        tensions = np.asarray(self.bending.tensions_n)
        bend = np.asarray(self.bending.finger_travel_m) - self.bending.finger_travel_m[0]
        self._curve = (self.slack_m + cable * tensions + bend, tensions)
        mx = float(xs.mean())
        self._fit = (sigma, mx, float(np.sum((xs - mx) ** 2)), len(xs))

    def free_tension_n(self, travel_m: float) -> float:
        """Tension (N) of the free-bending curve at ``travel_m`` (calibrated; NaN before)."""
        if self._curve is None:
            return math.nan
        return float(np.interp(travel_m, *self._curve))

    def _monitor(self, travel_m: float, tension_n: float) -> CurveContact | None:
        assert self._fit is not None
        excess = tension_n - self.free_tension_n(travel_m)
        self._samples.append((travel_m, tension_n, excess))
        if len(self._samples) < CURVE_MEDIAN_OF:
            return None
        latest = float(np.median([e for _, _, e in self._samples[-CURVE_MEDIAN_OF:]]))
        sigma, mx, sxx, n = self._fit
        error = sigma * math.sqrt(1.0 / n + (travel_m - mx) ** 2 / sxx)
        if latest < CURVE_EXCESS_N + CURVE_SIGMAS * error:
            return None
        knee = self._knee()
        self.contact = CurveContact(
            travel_m=knee, tension_n=self.free_tension_n(knee), slack_m=self.slack_m,
            detected_travel_m=travel_m, detected_tension_n=tension_n, excess_n=latest)
        return self.contact

    def _knee(self) -> float:
        """Travel (m) of the least-squares hinge ``e = k max(0, x - x_k)`` of the excesses."""
        x = np.array([s[0] for s in self._samples])
        e = np.array([s[2] for s in self._samples])
        best, where = math.inf, float(x[0])
        for candidate in np.unique(x):
            h = np.maximum(x - candidate, 0.0)
            hh = float(h @ h)
            if hh <= 0.0:
                continue
            k = float(h @ e) / hh
            if k <= 0.0:
                continue
            sse = float(np.sum((e - k * h) ** 2))
            if sse < best:
                best, where = sse, float(candidate)
        return where


class _CableWatch:
    """Contact and stall detection of one finger while its cable is tensioned.

    Contact shows in the drive's signals as a motor torque rise over the start value, or the
    tension leaving the cable's free-bending curve (:class:`_ContactCurve`, given the finger's
    :class:`FreeBending`). A curve contact is noted (``curve.contact``) and the tensioning goes
    on to the target tension; a torque rise ends it. A cable that stops moving short of the
    target is a stall: a failure, never a hold. So is the drive's own contact flag short of the
    target: the drive raises it on the same torque rise (seen here first) or when its travel
    falls behind its ramp (``contact_stall_lag_m``), i.e. the motor cannot pull the cable (on
    the sim stack a drive train bound at 5 mN m ended the pinch "drive reported contact
    (6.9 N)", holding, before this).

    Stall: no ``stall_travel_m`` of progress within ``stall_time_s`` of FRESH readings. A reading
    is stale, and restarts the stall window, when it arrived ``stall_time_s / 2`` ago or more
    (the drive went quiet: the link check's to judge), when it says the drive moves
    (``velocity_m_s`` at least the stall rate) while its travel does not, or, without a velocity,
    when a newly arrived reading repeats the last one in travel, tension and torque: the drive
    node republishes its last encoder and torque frames while none come in (a starved CAN
    adapter or simulator), and a powered drive's fresh estimates never repeat exactly. A
    starved drive whose readings resume is therefore not a stalled cable (measured: a 0.3 s
    freeze of the sim at 1.5 mm ended the pinch "stalled at 1.7 mm at 7.4 N" before this).

    The drive's tension and torque are estimated from motor current, which also carries the
    torque that accelerates the rotor: the first samples of a move can read tens of newtons
    with the cable slack. Until the cable has moved ``confirm_travel_m``
    (``behaviour.tension_confirm_travel_m``) since the watch began, a tension at the target or
    a torque rise therefore counts only once it has lasted ``confirm_s``
    (``behaviour.tension_confirm_time_s``) without a break; once the cable has moved that far
    the rotor is at speed and a reading counts at once.
    """

    def __init__(self, t_s: float, finger: FingerObservation, confirm_s: float,
                 confirm_travel_m: float = 0.0, bending: FreeBending | None = None) -> None:
        self.baseline_torque_nm = finger.torque_nm
        self.start_travel_m = finger.travel_m
        self.start_tension_n = finger.tension_n
        self.progress_t_s = t_s
        self.progress_travel_m = finger.travel_m
        self.confirm_s = confirm_s
        self.confirm_travel_m = confirm_travel_m
        self.done = False
        self.contact = False
        self.cause = ''
        self.moved = False
        self._since: dict[str, float] = {}
        self._last: FingerObservation = finger
        self.curve = (None if bending is None else
                      _ContactCurve(bending, finger.travel_m, confirm_travel_m))

    def track_curve(self, finger: FingerObservation) -> str:
        """Feed one reading to the curve; return (and keep) the contact note once it shows."""
        if self.curve is None:
            return ''
        if self._fresh(finger):
            self.curve.feed(finger.travel_m, finger.tension_n)
        found = self.curve.contact
        return '' if found is None else found.note()

    def _fresh(self, finger: FingerObservation) -> bool:
        """Whether ``finger`` is a new reading (not the one seen last, nor a republished one)."""
        last = self._last
        if finger.received_t_s is not None and finger.received_t_s == last.received_t_s:
            return False  # the same message, observed again
        if finger.received_t_s is None and finger == last:
            return False
        return not self._repeats(finger)

    def _repeats(self, finger: FingerObservation) -> bool:
        """Whether a newly arrived reading repeats the last one (no new drive frame)."""
        last = self._last
        return (finger.received_t_s is not None and last.received_t_s is not None
                and finger.received_t_s != last.received_t_s
                and (finger.travel_m, finger.tension_n, finger.torque_nm)
                == (last.travel_m, last.tension_n, last.torque_nm))

    def lasting(self, what: str, now: bool, t_s: float, travel_m: float) -> bool:
        """Whether condition ``what`` counts (``now``: it holds in the sample at ``t_s``).

        It counts at once when the cable (now at ``travel_m``) has moved ``confirm_travel_m``
        since the watch began, else once it has held since ``confirm_s`` ago.
        """
        if not now:
            self._since.pop(what, None)
            return False
        since = self._since.setdefault(what, t_s)
        if self.confirm_travel_m > 0.0 and (
                travel_m - self.start_travel_m >= self.confirm_travel_m):
            return True
        return t_s - since >= self.confirm_s - 1e-9  # sample times are floats: 1.2 - 1.1 < 0.1

    def update(
        self,
        t_s: float,
        finger: FingerObservation,
        rise_nm: float,
        stall_travel_m: float,
        stall_time_s: float,
    ) -> tuple[str, str] | None:
        """Return ('contact', cause) or ('stall', cause) when it shows now, else None."""
        self.track_curve(finger)
        repeated = self._repeats(finger)
        self._last = finger
        rise = finger.torque_nm - self.baseline_torque_nm
        if self.lasting('rise', rise >= rise_nm, t_s, finger.travel_m):
            return 'contact', f'motor torque rose {rise * 1000.0:.1f} mN m'
        if finger.contact:
            # The drive flags a torque rise (the same threshold as above, checked here
            # already) or its travel stuck behind its ramp: short of the target, a stall.
            return 'stall', (f'cable stalled at {finger.travel_m * 1000.0:.1f} mm (the drive '
                             'flagged its travel stuck behind its ramp)')
        late = (finger.received_t_s is not None
                and t_s - finger.received_t_s > 0.5 * stall_time_s)
        if finger.velocity_m_s is not None:
            stale = late or finger.velocity_m_s >= stall_travel_m / stall_time_s
        else:
            stale = late or repeated
        if finger.travel_m - self.progress_travel_m >= stall_travel_m:
            self.progress_t_s = t_s
            self.progress_travel_m = finger.travel_m
            self.moved = True
        elif stale:
            # No new reading: the drive's silence is the link check's to judge (SILENT after
            # the observation timeout), not a stalled cable; the stall window starts again
            # once fresh readings come.
            self.progress_t_s = t_s
        elif t_s - self.progress_t_s >= stall_time_s * (1.0 if self.moved else 3.0):
            # Before the cable first moves the drive may still be arming (a heartbeat or
            # two): only a longer standstill then counts as a stall.
            return 'stall', f'cable stalled at {finger.travel_m * 1000.0:.1f} mm'
        return None


class _GraspBehaviour(Behaviour):
    """Shared parts of pinch and wrap: goal defaults and the tensioning loop."""

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str],
        *,
        target_tension_n: float,
        default_tension_n: float,
        max_travel_m: float,
        timeout_s: float,
    ) -> None:
        names = _select_fingers(rig, fingers)
        super().__init__(rig, [rig.fingers[f].line for f in names], names)
        defaults = rig.behaviour
        self.finger_names = names
        tension = _or_default(target_tension_n, default_tension_n, 'target_tension_n')
        travel = _or_default(max_travel_m, defaults.grasp_max_travel_m, 'max_travel_m')
        for name in names:
            spec = rig.fingers[name]
            if not 0.0 < tension <= spec.max_tension_n:
                raise LimitError(f'target_tension_n {tension:.1f} N for finger {name} is '
                                 f'outside (0, {spec.max_tension_n:.1f}] N')
            room = spec.travel_limits_m[1] - spec.home_travel_m
            if not 0.0 < travel <= room:
                raise LimitError(f'max_travel_m {travel * 1000.0:.1f} mm for finger {name} is '
                                 f'outside (0, {room * 1000.0:.1f}] mm from home')
        self.target_tension_n = tension
        self.max_travel_m = travel
        self.speed_m_s = defaults.grasp_speed_m_s
        self.timeout_s = _positive(_or_default(timeout_s, defaults.grasp_timeout_s, 'timeout_s'),
                                   'timeout_s')
        self._watch: dict[str, _CableWatch] = {}
        self._models = {name: finger_model(rig.fingers[name]) for name in names}

    def _free_bending(self, name: str) -> FreeBending:
        """The model's free bending of finger ``name`` at its line's measured vacuum now.

        A line within ``behaviour.vent_threshold_pa`` of ambient, or without a reading, is
        vented (0 Pa), as in :mod:`jamming_control.modes.finger_view`.
        """
        reading = self._reading(self.rig.fingers[name].line)
        vent = self.rig.behaviour.vent_threshold_pa
        vacuum = -reading if reading is not None and reading < -vent else 0.0
        return free_bending(self._models[name], vacuum, self.rig.fingers[name].max_tension_n)

    def _timeout_message(self, phase: str) -> str | None:
        if self._elapsed < self.timeout_s:
            return None
        return f'{self.name} timed out after {self.timeout_s:.1f} s in phase {phase!r}'

    def _tension(self, holds: Mapping[str, float]) -> Generator[None, None, str | None]:
        """Tension every finger until contact or target tension; None on success, else why."""
        self._enter('tension')
        self._set_holds(holds)
        defaults = self.rig.behaviour
        for name in self.finger_names:
            finger = self._finger(name)
            if finger is None:
                return f'no reading from finger {name} drive'
            self._watch[name] = _CableWatch(self.obs.t_s, finger,
                                            defaults.tension_confirm_time_s,
                                            defaults.tension_confirm_travel_m,
                                            self._free_bending(name))
            cap = self.rig.fingers[name].home_travel_m + self.max_travel_m
            self._emit(MoveCable(name, CableMode.TENSION, cap, self.target_tension_n,
                                 self.speed_m_s))
        while True:
            yield
            for name in self.finger_names:
                watch = self._watch[name]
                finger = self._finger(name)
                if watch.done or finger is None:
                    continue
                # Reached by pulling: the cable moved (a drive train that binds reads its motor's
                # full torque as tension without moving), or it was there from the start.
                at_target = (finger.tension_n
                             >= self.target_tension_n - defaults.tension_tolerance_n
                             and (watch.moved
                                  or finger.travel_m - watch.progress_travel_m
                                  >= defaults.contact_stall_travel_m
                                  or watch.start_tension_n
                                  >= self.target_tension_n - defaults.tension_tolerance_n))
                if watch.lasting('target', at_target, self.obs.t_s, finger.travel_m):
                    watch.done = True
                    watch.cause = f'target tension {self.target_tension_n:.1f} N reached'
                    seen = watch.track_curve(finger)
                    if seen:
                        watch.cause += f', {seen}'
                    watch.contact = finger.contact or bool(seen)
                    continue
                found = watch.update(self.obs.t_s, finger, defaults.contact_torque_rise_nm,
                                     defaults.contact_stall_travel_m,
                                     defaults.contact_stall_time_s)
                if found is not None and found[0] == 'stall':
                    self._emit(StopCable(name))
                    short = (finger.tension_n
                             < self.target_tension_n - defaults.tension_tolerance_n)
                    reading = (f'at {finger.tension_n:.1f} N, short of the '
                               f'{self.target_tension_n:.1f} N target' if short else
                               f'reading {finger.tension_n:.1f} N (the motor torque of a drive '
                               f'that does not move the cable, not its tension; target '
                               f'{self.target_tension_n:.1f} N)')
                    return (f'finger {name} {found[1]} {reading}: the cable or the turnbuckle '
                            'is blocked (check them); the grasp does not hold')
                if found is not None:
                    watch.done = watch.contact = True
                    watch.cause = found[1]
                    self._emit(StopCable(name))
                    continue
                home = self.rig.fingers[name].home_travel_m
                if finger.travel_m - home >= self.max_travel_m:
                    return (f'finger {name} pulled {self.max_travel_m * 1000.0:.1f} mm of cable '
                            f'(the maximum travel) at {finger.tension_n:.1f} N without contact; '
                            'check the object position')
            if all(w.done for w in self._watch.values()):
                return None
            if self._elapsed >= self.timeout_s:
                parts = []
                for name in self.finger_names:
                    finger = self._finger(name)
                    if self._watch[name].done or finger is None:
                        continue
                    parts.append(f'cable tension on {name} reached {finger.tension_n:.1f} N of '
                                 f'{self.target_tension_n:.1f} N target within '
                                 f'{self.timeout_s:.1f} s timeout, no contact detected')
                return '; '.join(parts)

    def _grasp_outcome(self, holds: Mapping[str, float]) -> Outcome:
        contact = all(w.contact for w in self._watch.values())
        parts = []
        for name in self.finger_names:
            finger = self._finger(name)
            tension = float('nan') if finger is None else finger.tension_n
            parts.append(f'{name}: {self._watch[name].cause} ({tension:.1f} N)')
        message = f'{self.name} grasp holds; ' + '; '.join(parts)
        if not contact:
            message += ('; the drives did not confirm contact on every finger (the grasp ended on '
                        'its target tension): check that the object is there')
        return Outcome(True, message, Mode.GRASP_HOLD, contact=contact, values=self._values(),
                       holds=MappingProxyType(dict(holds)))

    def _values(self) -> Mapping[str, float]:
        if self._obs is None:
            return _NO_HOLDS
        values: dict[str, float] = {}
        for name in self.finger_names:
            finger = self._finger(name)
            if finger is not None:
                values[f'{name}.tension_n'] = finger.tension_n
                values[f'{name}.travel_m'] = finger.travel_m
        return MappingProxyType(values)
