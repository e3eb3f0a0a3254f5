"""Shape-lock actuator: a pneumatic bending actuator with a jamming structure on its ventral side.

Paper (Narang et al., "Shape-Locking"): a Dragon Skin 10 bending actuator with a 20-layer
copy-paper jamming structure bonded to its ventral surface; pressurized to 16 kPa, then 85 kPa
of vacuum, then depressurized: the ventral arc kept its shape (R^2 = 0.9835 between the arcs,
each resampled at 100 equally spaced points); without vacuum it returned.

Model (quasi-static, uniform curvature kappa along the actuator length L; moments in N m):

* pressure moment, linear in the actuator gauge pressure p >= 0, calibrated so that the
  *unjammed* actuator reaches ``reference_bend_angle_rad`` at ``reference_pressure_pa``::

      M_p = (EI_a + EI_off) * (theta_ref / L) * p / p_ref

* elastomer: restoring moment ``EI_a kappa`` (stress free straight);
* jamming structure, built with the model library
  (:class:`~jamming_sim.model.finger.Finger`, one stack on a substrate of bending stiffness
  ``EI_a``): unjammed stiffness ``EI_off = E b (n h)^3 / (12 n^2)``, jammed (cohesive) stiffness
  ``EI_on = E b (n h)^3 / 12``, pre-slip moment ``M_s = mu P b H l / 3`` (the library's
  slip-limited ESTIMATE, :meth:`Finger.stack_slip_moment`). Jammed, it acts as an elastic-
  frictional element about the curvature ``kappa_lock`` it was jammed at (a "stop" operator)::

      m_j = (EI_on - EI_off) (kappa - kappa_lock),   |m_j| <= M_s (P)

  exceeding ``M_s`` the laminate slips: ``m_j`` saturates at ``+-M_s`` and ``kappa_lock``
  moves with the shape. Unjammed (P = 0) ``M_s = 0``: the layers slide and ``kappa_lock``
  follows the present curvature.

Equilibrium ``M_p = (EI_a + EI_off) kappa + m_j``: elastic trial
``kappa_t = (M_p + EI_x kappa_lock) / (EI_a + EI_off + EI_x)`` with ``EI_x = EI_on - EI_off``;
if ``|EI_x (kappa_t - kappa_lock)| > M_s`` then ``kappa = (M_p - sign M_s) / (EI_a + EI_off)``
and ``kappa_lock = kappa - sign M_s / EI_x``.

Consequence: jammed before depressurizing, the shape is held while the elastomer's restoring
moment ``EI_a kappa`` stays below ``M_s`` (retained fraction ``EI_x / (EI_x + EI_a + EI_off)``);
not jammed, it returns straight. The ventral arc is the circular arc of curvature ``kappa`` and
length L from the base (tangent +x, bending towards +y), resampled at 100 equally spaced points;
:func:`arc_r2` is the coefficient of determination between two such arcs, 1 - SS_res / SS_tot
over the 2-D points with the reference arc's centroid.

Parameter sources: jamming structure and length from ``shape_lock`` of the rig description;
``EI_a`` is an ESTIMATE (Dragon Skin 10 Medium 100 % modulus 0.152 MPa, Smooth-On data sheet,
over an assumed 20 mm x 12 mm section); ``theta_ref`` = 90 deg at 16 kPa is an ESTIMATE of the
paper's Figure 4E. Pure, deterministic, not thread-safe (the rig serializes access).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jamming_sim.errors import RigConfigError
from jamming_sim.model.finger import Finger, JamStack
from jamming_sim.model.materials import ATMOSPHERIC_PRESSURE, FloatArray, Material
from jamming_sim.rig_description import ShapeLockSpec

ARC_POINTS = 100
"""Samples along the ventral arc, as the paper resampled its traced arcs."""


@dataclass(frozen=True)
class ActuatorParams:
    """Actuator parameters the rig description does not carry (documented ESTIMATES)."""

    bending_stiffness_nm2: float = 4.4e-4  # EI_a of the elastomer body, N m^2
    elastomer_modulus_pa: float = 152e3  # Dragon Skin 10 Medium, 100 % modulus
    reference_pressure_pa: float = 16_000.0  # paper: pressurized to 16 kPa
    reference_bend_angle_rad: float = math.pi / 2.0  # bend angle at the reference pressure

    def __post_init__(self) -> None:
        for name in ('bending_stiffness_nm2', 'elastomer_modulus_pa', 'reference_pressure_pa',
                     'reference_bend_angle_rad'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise RigConfigError(f'actuator: {name} must be finite and positive, '
                                     f'got {value!r}')


def arc_points(curvature: float, length: float, n: int = ARC_POINTS) -> FloatArray:
    """Points (n, 2) of a circular arc of ``curvature`` (1/m) and ``length`` (m) from the base."""
    s = np.linspace(0.0, length, n)
    k = curvature
    if abs(k) * length < 1e-9:
        return np.stack([s, 0.5 * k * s * s], axis=1)
    return np.stack([np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k], axis=1)


def arc_r2(reference: FloatArray, present: FloatArray) -> float:
    """Coefficient of determination of ``present`` against ``reference`` ((n, 2) point arrays)."""
    ss_res = float(np.sum((reference - present) ** 2))
    ss_tot = float(np.sum((reference - reference.mean(axis=0)) ** 2))
    if ss_tot <= 0.0:
        return 1.0 if ss_res <= 0.0 else -math.inf
    return 1.0 - ss_res / ss_tot


class ShapeLockActuator:
    """The actuator's state: curvature, locked curvature, reference arc for R^2."""

    def __init__(self, spec: ShapeLockSpec, params: ActuatorParams | None = None) -> None:
        self.params = params or ActuatorParams()
        j = spec.jamming
        p = self.params
        width = j.strip_width_m
        thickness = (12.0 * p.bending_stiffness_nm2 / (p.elastomer_modulus_pa * width)) ** (1 / 3)
        self.length = spec.actuator_length_m
        self.model = Finger(
            length=self.length, width=width, substrate_thickness=thickness,
            stacks=(JamStack(0.0, min(j.strip_length_m, self.length), j.n_layers,
                             j.strip_thickness_m,
                             Material(j.youngs_modulus_pa, j.poisson_ratio,
                                      min(j.friction_coefficient, 2.0))),),
            substrate=Material(p.elastomer_modulus_pa, 0.49, 1.0))
        stack = self.model.stacks[0]
        self.ei_a = self.model.substrate_bending_stiffness
        self.ei_on = self.model.stack_bending_stiffness(stack, True)
        self.ei_off = self.model.stack_bending_stiffness(stack, False)
        self.ei_x = self.ei_on - self.ei_off
        self._slip_per_pa = self.model.stack_slip_moment(stack, 1.0)
        self._moment_per_pa = ((self.ei_a + self.ei_off) * p.reference_bend_angle_rad
                               / self.length / p.reference_pressure_pa)
        self.curvature = 0.0
        self.locked_curvature = 0.0
        self.vacuum_pa = 0.0
        self._peak_pressure = 0.0
        self.reference_curvature = 0.0

    def slip_moment(self, vacuum_pa: float) -> float:
        """Pre-slip moment of the jamming structure at ``vacuum_pa`` (>= 0, Pa)."""
        return self._slip_per_pa * min(max(vacuum_pa, 0.0), ATMOSPHERIC_PRESSURE)

    def step(self, actuator_gauge_pa: float, lock_gauge_pa: float) -> None:
        """Update the equilibrium for the present actuator and lock-line gauge pressures."""
        p = max(actuator_gauge_pa, 0.0)
        vac = max(-lock_gauge_pa, 0.0)
        self.vacuum_pa = vac
        m_p = self._moment_per_pa * p
        m_s = self.slip_moment(vac)
        soft = self.ei_a + self.ei_off
        if m_s <= 0.0:
            self.curvature = m_p / soft
            self.locked_curvature = self.curvature
        else:
            trial = (m_p + self.ei_x * self.locked_curvature) / (soft + self.ei_x)
            m_j = self.ei_x * (trial - self.locked_curvature)
            if abs(m_j) <= m_s:
                self.curvature = trial
            else:
                m = math.copysign(m_s, m_j)
                self.curvature = (m_p - m) / soft
                self.locked_curvature = self.curvature - m / self.ei_x
        self._track_reference(p)

    def _track_reference(self, pressure: float) -> None:
        # The reference ("pressurized") arc follows the shape while the actuator pressure is at
        # its running peak; the peak resets once the actuator is vented below 1 kPa.
        if pressure < 1_000.0:
            self._peak_pressure = 0.0
            return
        if pressure >= 0.98 * self._peak_pressure:
            self._peak_pressure = max(self._peak_pressure, pressure)
            self.reference_curvature = self.curvature

    @property
    def bend_angle_rad(self) -> float:
        """Bending angle of the actuator tip (rad)."""
        return self.curvature * self.length

    def arc(self) -> FloatArray:
        """The present ventral arc, (100, 2) points (m)."""
        return arc_points(self.curvature, self.length)

    def reference_arc(self) -> FloatArray:
        """The arc at the last pressurization peak, (100, 2) points (m)."""
        return arc_points(self.reference_curvature, self.length)

    def shape_retention_r2(self) -> float:
        """R^2 between the reference (pressurized) arc and the present arc."""
        return arc_r2(self.reference_arc(), self.arc())
