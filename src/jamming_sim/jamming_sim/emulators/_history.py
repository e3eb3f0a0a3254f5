"""Bounded inspection histories for the emulators (a long simulation must not grow without end).

Emulators keep what they received and did in plain lists so tests can read and slice them.
:func:`append_bounded` keeps the newest ``keep`` to ``2 keep`` entries: appending stays O(1)
amortised, and indices stay valid within any window shorter than ``keep`` entries.
"""

from __future__ import annotations

from typing import TypeVar

T = TypeVar('T')

#: Entries every history keeps at least (about a minute of the busiest, the ODrive's frames).
KEEP = 20_000


def append_bounded(history: list[T], item: T, keep: int = KEEP) -> None:
    """Append ``item``; when the list passes ``2 keep`` entries drop the oldest ``keep``."""
    history.append(item)
    if len(history) > 2 * keep:
        del history[:keep]
