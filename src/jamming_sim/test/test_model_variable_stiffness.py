"""Continuously variable stiffness: the SI's 30-layer comparison, values worked out by hand."""

from __future__ import annotations

import pytest
from jamming_sim.errors import ModelInputError
from jamming_sim.model import nearest_state, stiffness_set


def test_binary_distribution_has_the_widest_range_and_highest_dynamic_range() -> None:
    s = stiffness_set((2, 4, 8, 16))
    # all on: 8 + 64 + 512 + 4096 = 4680; all off: 30
    assert s.values[0] == 30 and s.values[-1] == 4680
    assert s.stiffness_range == 4650
    assert s.unique_count == 16
    assert s.best_resolution == 6  # 2^3 - 2
    assert s.worst_resolution == 4080 - 570  # jump when the 16-layer stack switches
    assert s.max_dynamic_range == pytest.approx(775)
    assert s.min_dynamic_range == pytest.approx(4650 / 3510)


def test_near_equitable_distribution_has_nine_values() -> None:
    s = stiffness_set((7, 7, 8, 8))
    # increments 7^3 - 7 = 336 and 8^3 - 8 = 504, each used 0, 1 or 2 times
    assert s.unique_count == 9
    assert s.stiffness_range == 2 * 336 + 2 * 504
    assert (s.best_resolution, s.worst_resolution) == (168, 336)


def test_fifteen_two_layer_structures_give_uniform_steps() -> None:
    s = stiffness_set((2,) * 15)
    assert s.unique_count == 16
    assert s.stiffness_range == 90
    assert s.best_resolution == s.worst_resolution == 6
    assert s.min_dynamic_range == pytest.approx(15)


def test_layer_stiffness_scales_every_value() -> None:
    assert stiffness_set((2, 4), layer_stiffness=0.5).stiffness_range == pytest.approx(
        0.5 * (6 + 60)
    )


def test_nearest_state_picks_the_closest_pattern() -> None:
    state, value = nearest_state((2, 4, 8, 16), 600.0)
    assert state == (True, True, True, False)  # 8 + 64 + 512 + 16
    assert value == 600.0


def test_bad_distributions_raise_a_model_error() -> None:
    with pytest.raises(ModelInputError, match=r'^distribution must list at least one structure'):
        stiffness_set(())
    with pytest.raises(ModelInputError, match=r'^layers per structure must be at least 1'):
        stiffness_set((2, 0))
