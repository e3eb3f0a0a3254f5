"""The sim's cable law at contact: the slope rises against the free slope just before it.

Hand values (config/rig_sim.yaml, SI): strips E = 6 GPa, b = 20 mm, h = 0.1 mm, n = 20, three
30 mm stacks with 1 mm gaps (L = 92 mm); jammed stack E b (n h)^3 / 12 = 0.08 N m^2, unjammed
/ n^2 = 2e-4, the substrate their geometric mean EI_s = 4e-3 (the paper's sizing). A slid or
vented stack section is EI_s + n E b h^3 / 12 = 4.2e-3 (free layers). Cable: arm 2.5 mm in
series with k_c = 5 kN/m (the sim's documented ESTIMATES); pad 1/k_o = 1/2000 m/N. Free
bending slope 1 / (1/k_c + arm^2 C), C = sum l / EI; in contact at s_c (where the sim's law
puts it) 1 / (1/k_c + arm^2 (C - A1^2 / (A2 + 1/k_o))) with the piecewise integrals
A1 = int_0^s_c (s_c - s)/EI, A2 = int_0^s_c (s_c - s)^2/EI.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from jamming_sim.rig import Rig
from jamming_sim.rig.fingers import FingerBody
from jamming_sim.rig_description import load_rig_description

CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'rig_sim.yaml'
K_CABLE, ARM, PAD = 5.0e3, 2.5e-3, 1.0 / 2.0e3
EI_JAM_STACK = 6e9 * 0.02 * (20 * 1e-4) ** 3 / 12.0  # 0.08 N m^2
EI_S = (EI_JAM_STACK * EI_JAM_STACK / 20**2) ** 0.5  # 4e-3 N m^2
EI_SLID = EI_S + 20 * 6e9 * 0.02 * (1e-4) ** 3 / 12.0  # 4.2e-3 N m^2
# (start, length, EI) of the slid or vented finger: stack, gap, stack, gap, stack
SEGMENTS = ((0.0, 0.03, EI_SLID), (0.03, 0.001, EI_S), (0.031, 0.03, EI_SLID),
            (0.061, 0.001, EI_S), (0.062, 0.03, EI_SLID))
VACUUM_PA = 85_000.0


def hand_slopes(s_c: float) -> tuple[float, float]:
    """(free slope, in-contact slope), N/m, of the slid finger touching at ``s_c``."""
    c = sum(length / ei for _, length, ei in SEGMENTS)
    a1 = a2 = 0.0
    for start, length, ei in SEGMENTS:
        a, b = min(start, s_c), min(start + length, s_c)
        a1 += ((s_c - a) ** 2 - (s_c - b) ** 2) / (2.0 * ei)
        a2 += ((s_c - a) ** 3 - (s_c - b) ** 3) / (3.0 * ei)
    free = 1.0 / (1.0 / K_CABLE + ARM**2 * c)
    touching = 1.0 / (1.0 / K_CABLE + ARM**2 * (c - a1 * a1 / (a2 + PAD)))
    return free, touching


def slope(finger: FingerBody, travel_m: float, dx: float = 5e-5) -> float:
    """dT/d travel (N/m) of the finger's cached law, forward difference from ``travel_m``."""
    return (finger.tension_at(travel_m + dx) - finger.tension_at(travel_m)) / dx


def test_a_jammed_finger_on_the_25_mm_ball_stiffens_at_contact_against_its_slid_free_slope(
) -> None:
    rig = Rig(load_rig_description(CONFIG), rate_hz=200.0)
    finger = rig.finger_by_name['left']
    finger.update_law(VACUUM_PA, 0.0, rig.grasp, force=True)
    law = finger.law
    assert law is not None and law.contact is not None
    touch = law.contact.travel_m
    free, touching = hand_slopes(law.contact.arc_length_m)
    # Just before the touch the stacks have slid (8.84 N < 10.5 N at the touch): the free slope
    # is the slid finger's; just after, the contact's.
    assert law.contact.tension_n > 0.0221 / ARM  # mu P b H l / 3 / arm = 8.84 N
    assert slope(finger, touch - 2e-4) == pytest.approx(free, rel=0.05)
    assert slope(finger, touch + 1e-4) == pytest.approx(touching, rel=1e-3)
    assert touching > 1.2 * free  # 3.70 against 2.97 N/mm
    assert touching < K_CABLE  # never stiffer than the cable alone


def test_the_jammed_fingers_pre_slip_slope_exceeds_its_slope_in_contact() -> None:
    # Why a detector must not compare with the start of the pull: the stuck stacks (bonded
    # composite, far stiffer than the slid finger) leave nearly all the travel to the cable.
    rig = Rig(load_rig_description(CONFIG), rate_hz=200.0)
    finger = rig.finger_by_name['left']
    finger.update_law(VACUUM_PA, 0.0, rig.grasp, force=True)
    law = finger.law
    assert law is not None and law.contact is not None
    _, touching = hand_slopes(law.contact.arc_length_m)
    stuck = slope(finger, 0.5e-3)
    assert 0.95 * K_CABLE < stuck < K_CABLE  # 4.80 N/mm: the cable's 5 N/mm and 4 % finger
    assert stuck > 1.25 * touching
