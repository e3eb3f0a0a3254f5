"""Bounded inspection histories for the emulators (a long simulation must not grow without end).

Emulators keep what they received and did in plain lists so tests can read and slice them.
:func:`append_bounded` keeps the newest ``keep`` to ``2 keep`` entries: appending stays O(1)
amortised, and indices stay valid within any window shorter than ``keep`` entries.
"""

from __future__ import annotations

from typing import TypeVar

T = TypeVar('T')

#: Entries every history keeps at least: 20-35 s of the soak's traffic on the busiest (the Numato
#: board's ~100 commands/s, the ODrive's ~60 targets/s). At 20 000 a 15-minute soak ended before
#: the lists were full, which read as 5.5 MiB of RSS growth; at 2 000 they fill within a minute.
KEEP = 2_000


def append_bounded(history: list[T], item: T, keep: int = KEEP) -> None:
    """Append ``item``; when the list passes ``2 keep`` entries drop the oldest ``keep``."""
    history.append(item)
    if len(history) > 2 * keep:
        del history[:keep]
