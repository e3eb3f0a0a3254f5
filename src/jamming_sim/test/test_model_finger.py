"""Variable-kinematics finger: arcs, sizing rule, discreteness, stiffness vs vacuum, shape lock."""

from __future__ import annotations

import math

import numpy as np
import pytest
from jamming_sim.errors import InfeasibleDesignError, ModelInputError
from jamming_sim.model import (
    Finger,
    JamStack,
    paper_finger,
    substrate_thickness_for_geometric_mean,
)

EI_SUB = 19.1e6 * 0.02 * 0.005**3 / 12  # PDMS 5 mm x 20 mm, plain E as the paper sized it
EI_ON = 6.0e9 * 0.02 * 0.002**3 / 12  # 20 copy-paper layers, cohesive
EI_OFF = EI_ON / 400


def test_geometric_mean_sizing_gives_the_papers_5_mm_substrate() -> None:
    t = substrate_thickness_for_geometric_mean(0.02, 19.1e6, EI_ON, EI_OFF)
    assert t == pytest.approx(5.0e-3, abs=0.02e-3)


def test_a_bare_substrate_bends_into_a_circular_arc() -> None:
    bare = Finger(length=0.1, width=0.02, substrate_thickness=0.005, stacks=())
    ei = 19.1e6 * 0.02 * 0.005**3 / 12
    moment = math.pi * ei / 0.1  # half a turn
    shape = bare.shape(moment, 0.0)
    radius = ei / moment
    assert float(shape.tip_angle) == pytest.approx(math.pi)
    assert float(shape.tip_x) == pytest.approx(0.0, abs=1e-12)
    assert float(shape.tip_y) == pytest.approx(2 * radius, rel=1e-12)
    full = bare.shape(2 * moment, 0.0)
    assert float(full.tip_x) == pytest.approx(0.0, abs=1e-12)
    assert float(full.tip_y) == pytest.approx(0.0, abs=1e-12)
    assert float(full.discreteness) == pytest.approx(1.0)


def test_segment_curvature_is_moment_over_the_summed_stiffness() -> None:
    f = paper_finger()
    m = 0.01
    k_off = f.segment_curvature(m, 0.0)
    k_on = f.segment_curvature(m, 71_100.0, slip_limited=False)
    np.testing.assert_allclose(k_off[[0, 2, 4]], m / (EI_SUB + EI_OFF), rtol=1e-12)
    np.testing.assert_allclose(k_on[[0, 2, 4]], m / (EI_SUB + EI_ON), rtol=1e-12)
    np.testing.assert_allclose(k_on[[1, 3]], m / EI_SUB, rtol=1e-12)


def test_vacuum_makes_the_gaps_act_as_joints() -> None:
    f = paper_finger()
    stack_len = (0.15 - 0.002) / 3
    mean_compliance = (3 * stack_len / (EI_SUB + EI_ON) + 0.002 / EI_SUB) / 0.15
    expected_on = (1 / EI_SUB) / mean_compliance
    shapes = f.shape(np.array([0.05, 0.05]), np.array([0.0, 71_100.0]), slip_limited=False)
    assert float(shapes.discreteness[1]) == pytest.approx(expected_on, rel=1e-12)
    assert float(shapes.discreteness[1]) / float(shapes.discreteness[0]) > 6.65


def test_tip_rotation_is_the_integral_of_curvature() -> None:
    f = paper_finger()
    m = 0.03
    expected = m * (3 * (0.148 / 3) / (EI_SUB + EI_OFF) + 0.002 / EI_SUB)
    assert float(f.tip_rotation(m, 0.0)) == pytest.approx(expected, rel=1e-12)
    shape = f.shape(m, 0.0, n_points=500)
    assert float(shape.theta[-1]) == pytest.approx(expected, rel=1e-12)
    steps = np.hypot(np.diff(shape.x), np.diff(shape.y))
    assert float(steps.sum()) == pytest.approx(0.15, rel=1e-4)  # inextensible


def test_slip_limit_matters_only_above_the_stack_slip_moment() -> None:
    f = paper_finger()
    p = 71_100.0
    m_s = 0.65 * p * 0.02 * 0.002 * (0.148 / 3) / 3  # mu P b H l / 3
    assert f.stack_slip_moment(f.stacks[0], p) == pytest.approx(m_s)
    small = 0.5 * m_s
    np.testing.assert_allclose(
        f.segment_curvature(small, p), f.segment_curvature(small, p, slip_limited=False)
    )
    big = 0.2
    k = f.segment_curvature(big, p)
    kappa_s = m_s / EI_ON
    expected = (big - m_s + EI_OFF * kappa_s) / (EI_SUB + EI_OFF)
    assert float(k[0]) == pytest.approx(expected, rel=1e-12)


def test_secant_stiffness_rises_with_vacuum_and_can_be_inverted() -> None:
    f = paper_finger()
    m = 0.05
    ei = f.equivalent_bending_stiffness(m, np.linspace(0.0, 101_325.0, 11))
    assert np.all(np.diff(ei) > 0)
    lo, hi = f.stiffness_range(m)
    target = 0.5 * (lo + hi)
    p = f.vacuum_for_stiffness(target, m)
    assert float(f.equivalent_bending_stiffness(m, p)) == pytest.approx(target, rel=1e-3)
    assert f.vacuum_for_stiffness(0.5 * lo, m) == 0.0
    with pytest.raises(InfeasibleDesignError, match=r'^target stiffness 1 N m\^2 is above the'):
        f.vacuum_for_stiffness(1.0, m)


def test_tip_force_stiffness_of_a_bare_substrate_is_3_ei_over_l_cubed() -> None:
    bare = Finger(length=0.1, width=0.02, substrate_thickness=0.005, stacks=())
    assert bare.tip_force_stiffness(0.0) == pytest.approx(3 * EI_SUB / 0.1**3)


def test_locked_shape_is_kept_when_jammed_and_lost_without_vacuum() -> None:
    f = Finger(
        length=0.1, width=0.02, substrate_thickness=0.005, stacks=(JamStack(0.0, 0.1, 20, 1e-4),)
    )
    m = 0.002  # small: the stack's increment stays below its slip moment
    k0 = m / (EI_SUB + EI_OFF)
    kept = f.release_locked_shape(m, 85_000.0)
    expected = k0 * (EI_ON - EI_OFF) / (EI_SUB + EI_ON)
    assert float(kept.curvature[0]) == pytest.approx(expected, rel=1e-12)
    assert float(kept.tip_angle) / (k0 * 0.1) > 0.95
    lost = f.release_locked_shape(m, 0.0)
    assert float(lost.tip_angle) == 0.0


def test_bad_finger_input_raises_a_model_error() -> None:
    with pytest.raises(ModelInputError, match=r'^stacks must not overlap'):
        Finger(0.1, 0.02, 0.005, (JamStack(0.0, 0.06, 5, 1e-4), JamStack(0.05, 0.04, 5, 1e-4)))
    with pytest.raises(ModelInputError, match=r'^stacks must lie within the finger length'):
        Finger(0.1, 0.02, 0.005, (JamStack(0.05, 0.06, 5, 1e-4),))
    with pytest.raises(ModelInputError, match=r'^substrate_thickness must be positive'):
        Finger(0.1, 0.02, -0.005, ())
    with pytest.raises(ModelInputError, match=r'^vacuum must not exceed the 101.325 kPa'):
        paper_finger().segment_curvature(0.01, 2e5)
    with pytest.raises(ModelInputError, match=r'^channel_diameter and channel_offset put'):
        Finger(0.1, 0.02, 0.005, (), channel_diameter=0.004, channel_offset=0.001)


def test_a_cable_channel_lowers_the_substrate_stiffness_by_its_second_moment() -> None:
    f = Finger(0.1, 0.02, 0.005, (), channel_diameter=0.002)
    i = 0.02 * 0.005**3 / 12 - math.pi * 0.002**4 / 64
    assert f.substrate_bending_stiffness == pytest.approx(19.1e6 * i, rel=1e-12)
    assert float(f.cable_moment(10.0)) == pytest.approx(10.0 * 2.5e-3)
