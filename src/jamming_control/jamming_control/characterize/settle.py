"""When a drive's cable reading has settled after a move (pure, no ROS, no I/O).

A turnbuckle drive that has just reached a new travel does not read the cable's static tension
yet: for a few hundred milliseconds its torque estimate also carries the rotor's dynamic torque
(the position loop overshooting and springing back against the cable). Measured over ROS on
the simulated rig (``bench/bench_characterize_ros_pairs.py``), 0.15 s after ``move_cable``
returned the reported tension was off the cable's static law at the reported travel by
-0.05 N (loading from below) to +0.08 N (springing back), and once by -5.9 N when a delivery
stall left only a sample from mid-overshoot; a jammed finger's fit turns such offsets into
mu 5-17 % high. A reading is therefore taken only once the samples have settled:
:func:`settled_reading` accepts the newest samples spanning ``window_s`` when their tension and
travel each vary within a tolerance, and returns their mean (travel, tension).

Samples are ``(stamp_s, travel_m, tension_n)``: the drive node's header stamp (any clock, only
differences are used), cable travel (m) and tension (N), in increasing stamp order.

Thread-safety: stateless functions over immutable inputs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from jamming_control.characterize.errors import CharacterizeError

CableSample = tuple[float, float, float]  # (stamp s, travel m, tension N)


@dataclass(frozen=True)
class SettleSettings:
    """What counts as a settled cable reading.

    :param window_s: the newest samples spanning at least this long (by stamp) are judged.
    :param tension_tol_n: their tension spread (max - min) must be at most this.
    :param travel_tol_m: their travel spread must be at most this (the drive's velocity
        integrator still creeps the last few um towards the target, about 0.7 um per 20 ms on
        the sim, with the tension following the cable's law: that is a settled reading).
    :param max_wait_s: how long a caller waits for a settled reading before it takes the mean
        of the newest window as it is (a drive whose torque estimate is noisier than
        ``tension_tol_n`` never settles by this rule; its mean over the window is the reading).
    """

    window_s: float = 0.06
    tension_tol_n: float = 0.01
    travel_tol_m: float = 5.0e-6
    max_wait_s: float = 1.5

    def __post_init__(self) -> None:
        for name in ('window_s', 'tension_tol_n', 'travel_tol_m', 'max_wait_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise CharacterizeError(f'cable settle {name} must be finite and > 0, got '
                                        f'{value}')


def newest_window(samples: Sequence[CableSample], window_s: float) -> list[CableSample] | None:
    """The shortest run of newest samples whose stamps span at least ``window_s``, or None.

    None when the samples span less than ``window_s`` (fewer than two included).
    """
    if len(samples) < 2:
        return None
    newest = samples[-1][0]
    for i in range(len(samples) - 2, -1, -1):
        if newest - samples[i][0] >= window_s - 1e-9:
            return list(samples[i:])
    return None


def window_mean(window: Sequence[CableSample]) -> tuple[float, float]:
    """Mean (travel m, tension N) of ``window`` (non-empty)."""
    n = len(window)
    return (math.fsum(s[1] for s in window) / n, math.fsum(s[2] for s in window) / n)


def settled_reading(samples: Sequence[CableSample],
                    settings: SettleSettings) -> tuple[float, float] | None:
    """Mean (travel m, tension N) of the newest ``window_s`` of samples if settled, else None.

    Settled: over that window the tension varies by at most ``tension_tol_n`` and the travel
    by at most ``travel_tol_m``; a non-finite sample in the window is never settled.
    """
    window = newest_window(samples, settings.window_s)
    if window is None:
        return None
    travels = [s[1] for s in window]
    tensions = [s[2] for s in window]
    if not all(math.isfinite(v) for v in (*travels, *tensions)):
        return None
    if max(tensions) - min(tensions) > settings.tension_tol_n:
        return None
    if max(travels) - min(travels) > settings.travel_tol_m:
        return None
    return window_mean(window)
