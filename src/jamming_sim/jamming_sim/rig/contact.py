"""2-D contact of the two fingers with a ball or cylinder, and the dislodging (perturbation) test.

Grasper frame (m): the palm is the line y = 0; finger ``left`` has its base at
``(-s/2, 0)``, finger ``right`` at ``(+s/2, 0)``; both extend along +y and bend towards each other
(the cable side faces the object). The object is a circle of radius ``R`` (a ball's or a
cylinder's cross-section: the model is planar, so both behave alike) centred at
``sim.object.position_m`` (x, y). A finger is a chain of capsules: its centreline, swept by its
half thickness (substrate + stack) and by the fingertip radius at the tip. ``s`` defaults to
``D + 2 (half thickness + clearance)``: the grasper is set up around the object as in the paper's
demonstrations, with ``clearance`` on each side.

First touch: along the free bending path (the finger's shape for end moments 0..M_max from the
model library, vectorized) the smallest moment ``M_c`` at which a centreline sample comes within
``R + r(s)`` of the object centre; linear interpolation between moment samples. The contact
mechanics past first touch are in :mod:`.fingers` (normal force ``N``, stiffness ``K`` against
opening, with the cable clamped at the motor and the fingertip pad in series).

Dislodging (the paper's perturbation test, in the pull-out direction ``d = +y``, away from the
palm, with gravity along ``d`` as for a hand holding the object aloft): the object moves out by
``x`` along ``d`` while each finger stays at its contact height ``h_i`` (relative to the object
centre, along d) and must open to the object's half-width at that height::

    w_i(x) = sqrt(rho_i^2 - (h_i - x)^2),   rho_i = R + r_i,   opening = w_i(x) - l_i
    N_i(x) = max(0, N_i + K_i (w_i(x) - l_i))
    F(x)   = sum_i N_i(x) ((h_i - x) + mu_c w_i(x)) / rho_i

(normal-force component along -d plus Coulomb friction on the slide). The holding force is
``H = max(0, max over x of F(x))`` for x from 0 until the object clears every finger. A contact
beyond the equator (``h > 0``) cages the object and resists with the finger stiffness ``K``; a
contact at the equator holds by friction only; one below it squeezes the object out. The grasp
holds when ``H >= m g + perturbation_force_n``.

For contacts beyond the equator (``0 < h < rho``) the maximum lies between ``x = 0`` and
``x = h`` and, for two mirrored fingers (up to the sampling of ``x``)::

    2 mu_c (N + K delta) <= H <= 2 (N + K delta)(mu_c + h / rho)

with the cage depth ``delta = rho - l = rho - sqrt(rho^2 - h^2) ~ h^2 / (2 rho)``: the squeeze
``N`` holds by friction, the finger stiffness only through ``K delta``.
:meth:`Grasp.holding_force_at_squeeze` runs the test with every touching finger pressing with a
given ``N`` (a grasp stopped at contact), :meth:`Grasp.evaluate` with the present forces (a grasp
at a given cable tension). Parameter sources: object from the rig description; ``mu_c``
(silicone fingertip on the object) and the clearance are ESTIMATES in :class:`GraspParams`.

Pure, deterministic, not thread-safe (the rig serializes access).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jamming_sim.errors import ModelInputError, RigConfigError
from jamming_sim.rig.fingers import FingerBody
from jamming_sim.rig_description import SimObjectSpec


@dataclass(frozen=True)
class GraspParams:
    """Grasp parameters the rig description does not carry (documented ESTIMATES)."""

    finger_spacing_m: float | None = None  # None: D + 2 (half thickness + clearance)
    clearance_m: float = 0.002
    contact_friction: float = 0.8
    gravity_m_s2: float = 9.81
    pull_samples: int = 64

    def __post_init__(self) -> None:
        if self.finger_spacing_m is not None and not self.finger_spacing_m > 0.0:
            raise RigConfigError(f'grasp: finger_spacing_m must be positive, '
                                 f'got {self.finger_spacing_m!r}')
        for name in ('clearance_m', 'contact_friction', 'gravity_m_s2'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise RigConfigError(f'grasp: {name} must be finite and >= 0, got {value!r}')
        if self.pull_samples < 8:
            raise RigConfigError('grasp: pull_samples must be >= 8')


@dataclass(frozen=True)
class FingerMount:
    """Where a finger sits: base x (m) and the side it bends to (+1 towards +x, -1 towards -x)."""

    base_x_m: float
    side: float

    def to_finger(self, x: float, y: float) -> tuple[float, float]:
        """Grasper (x, y) -> finger frame (u along the finger, v towards its bending side)."""
        return y, self.side * (x - self.base_x_m)

    def to_grasper(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Finger frame (u, v) -> grasper (x, y)."""
        return self.base_x_m + self.side * v, u


@dataclass(frozen=True)
class ContactState:
    """Result of :meth:`Grasp.evaluate` (SI)."""

    contact_forces_n: tuple[float, ...]
    holding_force_n: float
    held: bool


class Grasp:
    """The object and the finger mounts; finds first touches and evaluates the grasp."""

    def __init__(self, obj: SimObjectSpec, fingers: list[FingerBody],
                 params: GraspParams | None = None, perturbation_force_n: float = 0.0) -> None:
        if not 1 <= len(fingers) <= 2:
            raise RigConfigError(f'grasp: the planar grasper has one or two fingers, '
                                 f'got {len(fingers)}')
        self.params = params or GraspParams()
        self.shape = obj.shape
        self.radius_m = obj.diameter_m / 2.0
        self.mass_kg = obj.mass_kg
        self.position = [float(obj.position_m[0]), float(obj.position_m[1]),
                         float(obj.position_m[2])]
        self.perturbation_force_n = perturbation_force_n
        half = max(f.half_thickness_m for f in fingers)
        spacing = self.params.finger_spacing_m
        if spacing is None:
            spacing = obj.diameter_m + 2.0 * (half + self.params.clearance_m)
        self.spacing_m = spacing
        sides = [(-spacing / 2.0, 1.0), (spacing / 2.0, -1.0)]
        self.mounts = {f.name: FingerMount(*sides[i]) for i, f in enumerate(fingers)}
        self.dislodged = False

    # ------------------------------------------------------------------ first touch
    def first_touch(self, finger: FingerBody, vacuum: float
                    ) -> tuple[float, float, tuple[float, float]] | None:
        """(M_c, s_c, (u, v)) where the free bending path first meets the object, or None."""
        mount = self.mounts[finger.name]
        uo, vo = mount.to_finger(self.position[0], self.position[1])
        p = finger.params
        moments = np.linspace(0.0, finger._max_tension * p.cable_arm_m, p.contact_points)
        sh = finger.model.shape(moments, vacuum, n_points=40, slip_limited=p.slip_limited)
        radius = np.full(sh.s.shape, finger.half_thickness_m)
        radius[-1] = finger.tip_radius_m
        gap = np.hypot(sh.x - uo, sh.y - vo) - self.radius_m - radius
        g_min = gap.min(axis=1)
        hits = np.nonzero(g_min <= 0.0)[0]
        if hits.size == 0:
            return None
        i = int(hits[0])
        if i == 0:
            m_c = 0.0
        else:
            g0, g1 = float(g_min[i - 1]), float(g_min[i])
            m_c = float(moments[i - 1] + (moments[i] - moments[i - 1]) * g0 / (g0 - g1))
        j = int(np.argmin(gap[i]))
        return m_c, float(sh.s[j]), (float(sh.x[i, j]), float(sh.y[i, j]))

    # ------------------------------------------------------------------ evaluation
    def holding_force(self, contacts: list[tuple[float, float, float, float, float]]) -> float:
        """H (N) from contacts (h, l, rho, N, K) per finger; see the module docstring."""
        if not contacts:
            return 0.0
        arr = np.array(contacts)
        h, ell, rho, n0, k = (arr[:, i][:, None] for i in range(5))
        clear = float(np.max(arr[:, 0] + arr[:, 2]))
        if clear <= 0.0:
            return 0.0
        x = np.linspace(0.0, clear, self.params.pull_samples)[None, :]
        hx = h - x
        inside = np.abs(hx) < rho
        w = np.sqrt(np.maximum(rho * rho - hx * hx, 0.0))
        normal = np.where(inside, np.maximum(n0 + k * (w - ell), 0.0), 0.0)
        force = np.sum(normal * (hx + self.params.contact_friction * w) / rho, axis=0)
        return max(0.0, float(np.max(force)))

    def contacts_of(self, fingers: list[FingerBody], squeeze_n: float | None = None
                    ) -> list[tuple[float, float, float, float, float]]:
        """(h, l, rho, N, K) of every finger pressing on the object (m, m, m, N, N/m).

        ``N`` is each finger's present normal force; with ``squeeze_n`` (N, > 0) every finger
        whose cable law has a first touch is taken to press with ``squeeze_n`` instead (the
        contact geometry and ``K`` do not depend on the squeeze in this model).
        """
        out = []
        for f in fingers:
            law = f.law
            if law is None or law.contact is None:
                continue
            n = f.contact_force_n() if squeeze_n is None else squeeze_n
            if n <= 0.0:
                continue
            c = law.contact
            mount = self.mounts[f.name]
            uo, vo = mount.to_finger(self.position[0], self.position[1])
            h = c.point[0] - uo
            ell = abs(c.point[1] - vo)
            out.append((h, ell, math.hypot(h, ell), n, c.unload_stiffness_n_m))
        return out

    def holding_force_at_squeeze(self, fingers: list[FingerBody], squeeze_n: float) -> float:
        """H (N) of the dislodging test with every touching finger pressing with ``squeeze_n``.

        The protocol of a pinch stopped at contact: each finger is at its first touch plus the
        cable travel that gives the normal force ``squeeze_n`` (N), whatever its present tension;
        the pull-out is :meth:`holding_force` on :meth:`contacts_of` with that squeeze. Reads the
        fingers' cached cable laws (their vacuum levels); changes nothing. Fingers that do not
        reach the object do not count (0 N if none does).

        :raises ModelInputError: ``squeeze_n`` is not finite and positive.
        """
        if not (math.isfinite(squeeze_n) and squeeze_n > 0.0):
            raise ModelInputError(f'grasp: squeeze_n must be finite and positive, '
                                  f'got {squeeze_n!r}')
        return self.holding_force(self.contacts_of(fingers, squeeze_n))

    def evaluate(self, fingers: list[FingerBody]) -> ContactState:
        """Contact forces, holding force and whether the grasp holds the perturbation."""
        forces = tuple(f.contact_force_n() for f in fingers)
        contacts = self.contacts_of(fingers)
        holding = self.holding_force(contacts)
        weight = self.mass_kg * self.params.gravity_m_s2
        held = bool(contacts) and holding >= weight + self.perturbation_force_n
        return ContactState(contact_forces_n=forces, holding_force_n=holding, held=held)

    def perturb(self, fingers: list[FingerBody], force_n: float) -> bool:
        """Pull the object out with ``force_n`` (N) on top of its weight; True if it stays.

        If the grasp does not resist, the object is dislodged: it moves out along +y past every
        finger (the caller must rebuild the fingers' contact laws).
        """
        contacts = self.contacts_of(fingers)
        weight = self.mass_kg * self.params.gravity_m_s2
        if contacts and self.holding_force(contacts) >= weight + force_n:
            return True
        reach = max(f.model.length + f.tip_radius_m for f in fingers)
        self.position[1] = max(self.position[1], reach) + 2.0 * self.radius_m
        self.dislodged = True
        return False
