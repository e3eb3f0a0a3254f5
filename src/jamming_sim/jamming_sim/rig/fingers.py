"""Cable-driven variable-kinematics fingers: turnbuckle -> cable -> end moment -> shape.

Chain, per finger (SI; a finger's own frame has its base at the origin, the finger along +u and
bending towards +v, as in :mod:`jamming_sim.model.finger`):

* turnbuckle: cable travel ``delta = motor_rev * travel_per_motor_rev_m`` (rig description;
  motor position 0 = zero travel), effective stretch input ``delta_e = delta - home_travel_m -
  cable_slack_m`` (no tension while ``delta_e <= 0``: a cable cannot push);
* cable: tension ``T = k_c * (delta_e - arm * theta_tip)``, a linear spring of stiffness
  ``k_c`` in series with the finger, because a cable at offset ``arm`` from the neutral axis
  shortens by ``arm`` times the total bending angle (``arm * integral kappa ds``);
* finger: pure end moment ``M = T * arm`` (the paper's approximation); curvature per segment and
  shape from the model library (:meth:`Finger.segment_curvature`, :meth:`Finger.shape`): with
  vacuum the stacks are cohesive (``E b (n h)^3 / 12``), so the compliance concentrates in the
  gaps (joints); without vacuum (stiffness / n^2) the finger bends almost uniformly. The slip-
  limited ESTIMATE of the library is used by default (``FingerParams.slip_limited``), so a
  jammed finger softens beyond the stacks' pre-slip moment ``mu P b H l / 3``;
* free bending: ``delta_e = T / k_c + arm * theta_free(T arm)`` is tabulated over T and inverted
  (monotonic), once per vacuum level (cached: recomputed when the vacuum moves by more than
  ``vacuum_step_pa`` and at most every ``relinearize_period_s``, or when the object moves);
* contact (:mod:`.contact` finds the moment ``M_c`` at which the free shape first touches the
  object, at arc length ``s_c``): beyond it the contact blocks the contact point. With
  ``A1 = int_0^s_c (s_c - s)/EI ds``, ``A2 = int_0^s_c (s_c - s)^2/EI ds`` (tangent EI at
  ``M_c``), ``C = int_0^L ds/EI`` and a contact stiffness ``k_o``, for ``dM = M - M_c``::

      F_contact = dM A1 / (A2 + 1/k_o)        (normal force on the object)
      theta_tip = theta_free(M_c) + dM (C - A1^2 / (A2 + 1/k_o))
      T = T_c + (delta_e - delta_c) / (1/k_c + arm^2 (C - A1^2/(A2 + 1/k_o)))

  so the cable stiffens on contact: the motor sees the tension (and the stall) rise. How much
  (reasoning; the paper gives no tension-travel curve, so the size rests on the ESTIMATES
  below): relative to the free slope at the same load, never by more than the series cable
  allows (``k_c``). A point contact blocks the finger's deflection at ``s_c`` but neither its
  rotation there nor the bending of the part beyond it (``C - A1^2 / (A2 + 1/k_o)`` keeps
  ``int_s_c^L ds / EI`` and a quarter of the proximal compliance for a uniform finger), and the
  pad is negligible against ``A2`` for a slid finger (1/k_o = 0.5 mm/N, A2 ~ 18 mm/N). On the
  config finger and the 25 mm ball at 85 kPa: 4.8 N/mm while the jammed stacks stick, 3.0 N/mm
  once they slip (8.8 N, before the ball is reached at 10.5 N), 3.7 N/mm in contact; the
  cable's own 0.2 mm/N takes 59 % (slid) to 96 % (stuck) of the travel. So the slope RISES
  at contact against the slope just before it (+25 %), but stays below the jammed finger's
  first, pre-slip slope: a contact detector must compare with the free-bending curve at the
  same tension, not with the start of the pull. Not modelled (a known simplification): the part
  of the finger below the contact whose moment falls after contact (base side of
  ``s* = s_c - dM/F``) would re-stick to its jammed stiffness (the load history's unloading
  branch); estimated on the same case, the slope in contact would be 3.78 instead of 3.70
  N/mm and the contact force 54 % larger per newton of cable;
* motor load: the cable tension reaches the rotor as the load torque
  ``tau_L = T / torque_to_tension_n_per_nm`` (rig description), opposing tightening.

Parameter sources: geometry, layers, strip material, drive ratios and fingertip radius from the
rig description's ``fingers.<name>``; substrate: the rig description's stiffness or, absent,
the paper's geometric mean of jammed and unjammed stack stiffness, realised as a Sylgard 184
substrate of that ``E b t^3 / 12``. Cable arm (2.5 mm, the library's default; the paper gives
no channel position), cable stiffness (5 kN/m: braided Spectra in series with the washer bedding
into the silicone end) and contact stiffness are ESTIMATES in :class:`FingerParams`.

Thread-safety: :class:`FingerBody` is owned by the rig's stepping thread; :meth:`load_torque`
only reads one immutable snapshot (:class:`CableLaw`) and may be called from the emulator
thread.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from jamming_sim.errors import RigConfigError
from jamming_sim.model import finger_history
from jamming_sim.model.finger import Finger
from jamming_sim.model.materials import FloatArray
from jamming_sim.rig_description import FingerSpec
from jamming_sim.rig_models import finger_model

REGIME_UNJAMMED = 0
REGIME_PRE_SLIP = 1
REGIME_TRANSITION = 2
REGIME_FULL_SLIP = 3


@dataclass(frozen=True)
class FingerParams:
    """Finger and cable parameters the rig description does not carry (documented ESTIMATES)."""

    cable_arm_m: float = 2.5e-3
    cable_stiffness_n_m: float = 5.0e3
    cable_slack_m: float = 0.0
    contact_stiffness_n_m: float = 2.0e3  # Ecoflex 00-10 fingertip pad on the object
    slip_limited: bool = True
    # The law follows the chamber within 50 Pa (rebuilds stay capped by relinearize_period_s),
    # so a sweep at a settled vacuum runs on its own law: at 1 kPa the law could stay up to
    # 1 kPa short of a settled chamber and a characterization fitted mu 1-5 % low.
    vacuum_step_pa: float = 50.0
    relinearize_period_s: float = 0.02
    table_points: int = 48
    contact_points: int = 60

    def __post_init__(self) -> None:
        for name in ('cable_arm_m', 'cable_stiffness_n_m', 'contact_stiffness_n_m',
                     'vacuum_step_pa', 'relinearize_period_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise RigConfigError(f'fingers: {name} must be finite and positive, '
                                     f'got {value!r}')
        if not (math.isfinite(self.cable_slack_m) and self.cable_slack_m >= 0.0):
            raise RigConfigError(f'fingers: cable_slack_m must be >= 0, got {self.cable_slack_m}')
        if self.table_points < 8 or self.contact_points < 8:
            raise RigConfigError('fingers: table_points and contact_points must be >= 8')


def build_finger_model(spec: FingerSpec, params: FingerParams) -> Finger:
    """The model-library finger described by ``spec`` (see ``rig_models.finger_model``).

    The stack's mode manager builds the same finger from the same description, so the sim and
    the stack's predictions share one geometry.
    """
    return finger_model(spec, cable_arm_m=params.cable_arm_m)


def segments(model: Finger) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(start, length, is_stack) of the finger's segments, in the library's order."""
    starts: list[float] = []
    lengths: list[float] = []
    kinds: list[float] = []
    edge = 0.0
    for st in model.stacks:
        if st.start > edge + 1e-12:
            starts.append(edge)
            lengths.append(st.start - edge)
            kinds.append(0.0)
        end = min(st.start + st.length, model.length)
        starts.append(st.start)
        lengths.append(end - st.start)
        kinds.append(1.0)
        edge = end
    if edge < model.length - 1e-12:
        starts.append(edge)
        lengths.append(model.length - edge)
        kinds.append(0.0)
    return np.array(starts), np.array(lengths), np.array(kinds)


def flexibility_integrals(start: FloatArray, length: FloatArray, ei: FloatArray,
                          s_c: float) -> tuple[float, float, float]:
    """(A1, A2, C): int_0^s_c (s_c-s)/EI, int_0^s_c (s_c-s)^2/EI, int_0^L 1/EI (piecewise EI)."""
    a = np.minimum(start, s_c)
    b = np.minimum(start + length, s_c)
    a1 = float(np.sum(((s_c - a) ** 2 - (s_c - b) ** 2) / (2.0 * ei)))
    a2 = float(np.sum(((s_c - a) ** 3 - (s_c - b) ** 3) / (3.0 * ei)))
    c = float(np.sum(length / ei))
    return a1, a2, c


@dataclass(frozen=True)
class Contact:
    """Where and how a finger touches the object (finger frame, m; N m; m/N)."""

    moment_nm: float  # M_c: end moment at first touch
    tension_n: float  # T_c
    travel_m: float  # delta_c (effective stretch input at first touch)
    arc_length_m: float  # s_c
    point: tuple[float, float]  # (u, v) of the finger centreline at the contact
    a1: float
    a2: float
    compliance_after: float  # C - A1^2 / (A2 + 1/k_o)
    unload_stiffness_n_m: float  # finger + cable + pad stiffness against opening (jammed EI)
    theta_free: float  # theta_free(M_c)
    tangent_angle: float = 0.0  # finger tangent angle at the contact (finger frame, rad)
    slide_stiffness_n_m: float = 0.0  # against opening once the stacks slide (unjammed EI)


@dataclass(frozen=True)
class CableLaw:
    """Immutable snapshot: effective travel -> tension for one vacuum level and object pose."""

    vacuum_pa: float
    travel_table: tuple[float, ...]  # delta_e samples, increasing
    tension_table: tuple[float, ...]  # T at those samples
    end_slope: float  # dT/d delta_e past the table (free bending)
    contact: Contact | None
    cable_rate_after: float  # dT/d delta_e after contact

    def tension(self, travel_e: float) -> float:
        """Cable tension (N) at effective stretch input ``travel_e`` (m)."""
        if travel_e <= 0.0:
            return 0.0
        c = self.contact
        if c is not None and travel_e >= c.travel_m:
            return c.tension_n + (travel_e - c.travel_m) * self.cable_rate_after
        xs, ys = self.travel_table, self.tension_table
        if travel_e >= xs[-1]:
            return ys[-1] + (travel_e - xs[-1]) * self.end_slope
        i = bisect.bisect_right(xs, travel_e)
        x0, x1 = xs[i - 1], xs[i]
        return ys[i - 1] + (ys[i] - ys[i - 1]) * (travel_e - x0) / (x1 - x0)


class FingerBody:
    """One finger: its model, drive ratios, present cable state and cached cable law."""

    def __init__(self, spec: FingerSpec, params: FingerParams | None = None) -> None:
        self.spec = spec
        self.params = params or FingerParams()
        self.model = build_finger_model(spec, self.params)
        self.seg_start, self.seg_length, self.seg_is_stack = segments(self.model)
        k = len(self.seg_start)
        probe = self.model.segment_curvature(1e-6, 0.0)
        if probe.shape[-1] != k:
            raise RigConfigError(f'finger {spec.name}: segment layout mismatch with the model')
        self.half_thickness_m = 0.5 * (self.model.substrate_thickness
                                       + self.model.stacks[0].height)
        self.tip_radius_m = max(spec.fingertip_radius_m, self.half_thickness_m)
        self.name = spec.name
        self.travel_m = 0.0
        self.tension_n = 0.0
        self.vacuum_pa = 0.0
        self.law: CableLaw | None = None
        self._law_time = -math.inf
        self._max_tension = 2.0 * spec.max_tension_n + 10.0
        self.history = finger_history.initial_state(self.model)
        self.moment_direction = 1

    # ------------------------------------------------------------------ cable law
    def _ei_secant(self, moment: float, vacuum: float) -> FloatArray:
        m = max(moment, 1e-9)
        kappa = self.model.segment_curvature(m, vacuum, self.params.slip_limited)
        ei: FloatArray = m / kappa
        return ei

    def _ei_tangent(self, moment: float, vacuum: float) -> FloatArray:
        m = max(moment, 1e-9)
        dm = max(1e-6, 1e-3 * m)
        k0 = self.model.segment_curvature(m, vacuum, self.params.slip_limited)
        k1 = self.model.segment_curvature(m + dm, vacuum, self.params.slip_limited)
        ei: FloatArray = dm / np.maximum(k1 - k0, 1e-300)
        return ei

    def ei_unload(self, vacuum: float) -> FloatArray:
        """Stiffness against a load reversal: cohesive stacks while jammed (stick), else soft."""
        return self.model.section_bending_stiffness(vacuum > 0.0)

    def build_law(self, vacuum: float, touch: ContactFinder | None) -> CableLaw:
        """Tabulate the free cable law at ``vacuum`` (Pa >= 0) and find the contact, if any."""
        p = self.params
        arm, kc = p.cable_arm_m, p.cable_stiffness_n_m
        tensions = np.linspace(0.0, self._max_tension, p.table_points)
        moments = tensions * arm
        theta = self.model.tip_rotation(moments, vacuum, p.slip_limited)
        travels = tensions / kc + arm * theta
        end_slope = float((tensions[-1] - tensions[-2]) / (travels[-1] - travels[-2]))
        contact = None
        rate_after = end_slope
        if touch is not None:
            found = touch.first_touch(self, vacuum)
            if found is not None:
                m_c, s_c, point = found
                t_c = m_c / arm
                theta_c = float(self.model.tip_rotation(m_c, vacuum, p.slip_limited))
                ei_t = self._ei_tangent(m_c, vacuum)
                a1, a2, c = flexibility_integrals(self.seg_start, self.seg_length, ei_t, s_c)
                pad = 1.0 / p.contact_stiffness_n_m
                c_after = max(c - a1 * a1 / (a2 + pad), 1e-12)
                rate_after = 1.0 / (1.0 / kc + arm * arm * c_after)
                ei_u = self.ei_unload(vacuum)
                u1, u2, cu = flexibility_integrals(self.seg_start, self.seg_length, ei_u, s_c)
                k_r = kc * arm * arm
                opening = u2 - k_r * u1 * u1 / (1.0 + k_r * cu)
                soft = self.model.section_bending_stiffness(False)
                v1, v2, cv = flexibility_integrals(self.seg_start, self.seg_length, soft, s_c)
                sliding = v2 - k_r * v1 * v1 / (1.0 + k_r * cv)
                sh = self.model.shape(m_c, vacuum, n_points=200, slip_limited=p.slip_limited)
                contact = Contact(
                    moment_nm=m_c, tension_n=t_c, travel_m=t_c / kc + arm * theta_c,
                    arc_length_m=s_c, point=point, a1=a1, a2=a2, compliance_after=c_after,
                    unload_stiffness_n_m=1.0 / (opening + pad), theta_free=theta_c,
                    tangent_angle=float(np.interp(s_c, sh.s, sh.theta)),
                    slide_stiffness_n_m=1.0 / (sliding + pad))
        return CableLaw(vacuum_pa=vacuum, travel_table=tuple(float(x) for x in travels),
                        tension_table=tuple(float(x) for x in tensions), end_slope=end_slope,
                        contact=contact, cable_rate_after=rate_after)

    def update_law(self, vacuum: float, now: float, touch: ContactFinder | None,
                   force: bool = False) -> None:
        """Recompute the cached law when the vacuum moved enough (rate limited) or on ``force``."""
        law = self.law
        if law is not None and not force:
            crossed = (law.vacuum_pa > 0.0) != (vacuum > 0.0)
            moved = abs(law.vacuum_pa - vacuum) > self.params.vacuum_step_pa
            due = now - self._law_time >= self.params.relinearize_period_s
            if not (crossed or (moved and due)):
                return
        self.law = self.build_law(vacuum, touch)
        self._law_time = now

    # ------------------------------------------------------------------ state
    def effective_travel(self, travel_m: float) -> float:
        """Stretch input delta_e (m) for a cable travel from home ``travel_m``."""
        return travel_m - self.spec.home_travel_m - self.params.cable_slack_m

    def travel_from_motor(self, motor_rev: float) -> float:
        """Cable travel (m) at motor position ``motor_rev`` (0 rev = zero travel)."""
        return motor_rev * self.spec.travel_per_motor_rev_m

    def tension_at(self, travel_m: float) -> float:
        """Cable tension (N) at cable travel ``travel_m`` with the cached law."""
        law = self.law
        if law is None:
            return 0.0
        return law.tension(self.effective_travel(travel_m))

    def load_torque(self, motor_rev: float) -> float:
        """Load torque (N m) on the rotor at ``motor_rev``: tension / torque_to_tension."""
        tension = self.tension_at(self.travel_from_motor(motor_rev))
        return tension / self.spec.torque_to_tension_n_per_nm

    def set_state(self, travel_m: float, vacuum_pa: float) -> None:
        """Record the present cable travel and vacuum; the tension follows from the law.

        The stacks' load history (stick, slip, reverse slip: :mod:`jamming_sim.model.
        finger_history`) advances to the new end moment and vacuum.
        """
        self.travel_m = travel_m
        self.vacuum_pa = vacuum_pa
        self.tension_n = self.tension_at(travel_m)
        m = self.moment_nm
        if m != self.history.moment:
            self.moment_direction = 1 if m > self.history.moment else -1
        self.history = finger_history.step(self.model, self.history, m,
                                           min(max(vacuum_pa, 0.0), 101_325.0))

    def opening_force_limit_n(self) -> float:
        """Contact-force rise (N) an opening push takes before a stack reverse-slips.

        A force ``dN`` at the contact adds the moment ``dN (s_c - s)`` (opening) along the finger
        below it; each stack takes :func:`finger_history.moment_range` against the closing
        direction (twice the friction limit from a sliding state) at its base end. ``inf`` when
        unjammed or without contact.
        """
        law = self.law
        if law is None or law.contact is None or not self.history.jammed:
            return math.inf
        s_c = law.contact.arc_length_m
        room = finger_history.moment_range(self.model, self.history, -1)
        lever = s_c - self.seg_start
        ok = self.model.segment_is_stack & (lever > 0.0)
        if not np.any(ok):
            return math.inf
        return float(np.min(room[ok] / lever[ok]))

    def tangent_bending_stiffness(self, direction: int | None = None) -> float:
        """Equivalent EI (N m^2) for a further moment change (+1 / -1; default: continuing).

        From the load history: a finger being unloaded (``-moment_direction``) has its stacks
        stuck, EI_s + EI_on, until the reverse-slip limit; one loaded further slides.
        """
        d = self.moment_direction if direction is None else direction
        return finger_history.equivalent_bending_stiffness(self.model, self.history, d)

    @property
    def moment_nm(self) -> float:
        """End moment (N m) from the present tension."""
        return self.tension_n * self.params.cable_arm_m

    def contact_force_n(self) -> float:
        """Normal force (N) the finger presses on the object with (0 without contact)."""
        law = self.law
        if law is None or law.contact is None:
            return 0.0
        c = law.contact
        dm = self.moment_nm - c.moment_nm
        if dm <= 0.0:
            return 0.0
        return dm * c.a1 / (c.a2 + 1.0 / self.params.contact_stiffness_n_m)

    def in_contact(self) -> bool:
        """Whether the finger presses on the object."""
        return self.contact_force_n() > 0.0

    def slip_regime(self) -> int:
        """REGIME_* of the stacks from the load history (stacks sliding as the moment moves)."""
        if self.vacuum_pa <= 0.0:
            return REGIME_UNJAMMED
        # a stack whose friction element sits at its cap in the direction of loading slides
        room = finger_history.moment_range(self.model, self.history, self.moment_direction)
        slipped = int(np.count_nonzero(self.model.segment_is_stack & (room <= 1e-12)))
        if slipped == 0:
            return REGIME_PRE_SLIP
        return REGIME_FULL_SLIP if slipped == len(self.model.stacks) else REGIME_TRANSITION

    def predicted_bending_stiffness(self) -> float:
        """Secant equivalent EI (N m^2), ``M L / tip rotation``, from the load history.

        Equal to ``Finger.equivalent_bending_stiffness`` under monotonic loading (what the
        mode manager predicts); after an unloading it includes the locked curvature.
        """
        h = self.history
        m = h.moment
        rot = float(np.sum(h.curvature * self.model.segment_lengths))
        if abs(m) < 1e-12 or rot == 0.0:
            return float(self.model.equivalent_bending_stiffness(
                max(abs(m), 1e-12), min(self.vacuum_pa, 101_325.0), self.params.slip_limited))
        return float(m * self.model.length / rot)

    # ------------------------------------------------------------------ shape
    def shape(self, n_points: int = 50) -> FingerShapeSample:
        """Planar shape and curvature profile now (finger frame)."""
        law = self.law
        vac = min(self.vacuum_pa, 101_325.0)
        m = self.moment_nm
        c = law.contact if law is not None else None
        if c is None or m <= c.moment_nm:
            if self.params.slip_limited and m == self.history.moment:
                sh = self.model.shape_from_curvature(self.history.curvature, n_points)
            else:
                sh = self.model.shape(m, vac, n_points=n_points,
                                      slip_limited=self.params.slip_limited)
            return FingerShapeSample(s=sh.s, u=sh.x, v=sh.y, curvature=sh.curvature,
                                     tip_angle=float(sh.tip_angle),
                                     discreteness=float(sh.discreteness), moment_nm=m)
        # Past contact: curvature at first touch plus the extra moment, less the contact force's
        # lever (s_c - s) below the contact point, over the tangent stiffness.
        s = np.linspace(0.0, self.model.length, n_points)
        idx = np.clip(np.searchsorted(self.seg_start, s, side='right') - 1, 0,
                      len(self.seg_start) - 1)
        kappa_c = self.model.segment_curvature(c.moment_nm, vac, self.params.slip_limited)[idx]
        ei_t = self._ei_tangent(c.moment_nm, vac)[idx]
        dm = m - c.moment_nm
        force = self.contact_force_n()
        kappa = kappa_c + (dm - force * np.maximum(c.arc_length_m - s, 0.0)) / ei_t
        theta = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))])
        ds = np.diff(s)
        mid = 0.5 * (theta[1:] + theta[:-1])
        u = np.concatenate([[0.0], np.cumsum(np.cos(mid) * ds)])
        v = np.concatenate([[0.0], np.cumsum(np.sin(mid) * ds)])
        seg_k = np.abs(self.model.segment_curvature(c.moment_nm, vac, self.params.slip_limited))
        mean = float(np.sum(seg_k * self.seg_length) / self.model.length)
        disc = float(np.max(seg_k) / mean) if mean > 0.0 else 1.0
        return FingerShapeSample(s=s, u=u, v=v, curvature=kappa, tip_angle=float(theta[-1]),
                                 discreteness=disc, moment_nm=m)


@dataclass(frozen=True)
class FingerShapeSample:
    """A finger's shape in its own frame: arc length, (u, v), curvature, tip angle."""

    s: FloatArray
    u: FloatArray
    v: FloatArray
    curvature: FloatArray
    tip_angle: float
    discreteness: float
    moment_nm: float


class ContactFinder(Protocol):
    """Finds the first touch of a finger's free shape with the object (see :mod:`.contact`)."""

    def first_touch(self, finger: FingerBody, vacuum: float
                    ) -> tuple[float, float, tuple[float, float]] | None:
        """(M_c, s_c, (u, v)) of the first touch along the free bending path, or None."""
        ...
