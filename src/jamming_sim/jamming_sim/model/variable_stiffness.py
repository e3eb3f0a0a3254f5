"""Continuously variable stiffness: stacked jamming structures with independent vacuum inputs.

The composite's pre-slip bending stiffness is the sum over structures of ``n_i^3 k`` (jammed,
cohesive) or ``n_i k`` (unjammed), with ``k`` the bending stiffness of one layer (SI,
"Continuously-Variable Stiffness"). Every on/off combination of the inputs gives one value.

Definitions used here (the paper's Figure S8C compares these, without printing the formulas):
range = max - min; resolution = gap between neighbouring distinct values (best case = smallest
gap, worst case = largest); dynamic range = range / resolution (maximum with the best-case gap,
minimum with the worst-case gap).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from jamming_sim.errors import ModelInputError
from jamming_sim.model.materials import FloatArray, require_layers, require_positive


@dataclass(frozen=True)
class StiffnessSet:
    """Reachable stiffness values of a layer distribution (units of ``layer_stiffness``)."""

    distribution: tuple[int, ...]
    values: FloatArray
    stiffness_range: float
    best_resolution: float
    worst_resolution: float
    max_dynamic_range: float
    min_dynamic_range: float

    @property
    def unique_count(self) -> int:
        """Number of distinct stiffness values."""
        return int(self.values.size)

    @property
    def inputs(self) -> int:
        """Number of independent vacuum inputs (structures)."""
        return len(self.distribution)


def stiffness_set(distribution: Sequence[int], layer_stiffness: float = 1.0) -> StiffnessSet:
    """All stiffnesses reachable by switching each structure's vacuum on or off.

    ``distribution``: layers per structure (e.g. ``(2, 4, 8, 16)``), at most 20 structures.
    Raises :class:`ModelInputError` for an empty or oversized distribution or a bad count.
    """
    counts = tuple(require_layers('layers per structure', n) for n in distribution)
    if not counts:
        raise ModelInputError('distribution must list at least one structure.')
    if len(counts) > 20:
        raise ModelInputError('distribution must have at most 20 structures (2^20 states).')
    k = require_positive('layer_stiffness', layer_stiffness)
    n = np.asarray(counts, dtype=np.float64)
    states = np.asarray(list(itertools.product((0.0, 1.0), repeat=len(counts))))
    totals = states @ (n**3) + (1.0 - states) @ n
    values = np.unique(np.round(totals, 9)) * k
    span = float(values[-1] - values[0])
    if values.size > 1:
        gaps = np.diff(values)
        best, worst = float(gaps.min()), float(gaps.max())
        dr_max, dr_min = span / best, span / worst
    else:
        best = worst = 0.0
        dr_max = dr_min = 0.0
    return StiffnessSet(counts, values, span, best, worst, dr_max, dr_min)


def paper_distributions() -> dict[str, tuple[int, ...]]:
    """Return the SI's three ways of splitting 30 layers (binary, near-equitable, equitable)."""
    return {
        'binary (2, 4, 8, 16)': (2, 4, 8, 16),
        'near-equitable (7, 7, 8, 8)': (7, 7, 8, 8),
        'equitable (15 x 2)': (2,) * 15,
    }


def nearest_state(
    distribution: Sequence[int], target: float, layer_stiffness: float = 1.0
) -> tuple[tuple[bool, ...], float]:
    """Return the on/off pattern closest to ``target`` and its stiffness.

    The pattern has True = vacuum on per structure; ``target`` has the units of
    ``layer_stiffness``.
    """
    counts = tuple(require_layers('layers per structure', n) for n in distribution)
    if not counts or len(counts) > 20:
        raise ModelInputError('distribution must list between 1 and 20 structures.')
    k = require_positive('layer_stiffness', layer_stiffness)
    t = require_positive('target', target)
    best: tuple[tuple[bool, ...], float] | None = None
    for state in itertools.product((False, True), repeat=len(counts)):
        v = k * sum(n**3 if on else n for n, on in zip(counts, state, strict=True))
        if best is None or abs(v - t) < abs(best[1] - t):
            best = (state, float(v))
    assert best is not None
    return best
