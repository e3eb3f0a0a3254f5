"""How old a driver command is, across two hosts whose clocks differ (issue 19). Pure: no ROS.

Why: DDS reliable writers keep what was written while the network was down and resend it once the
link is back, as long as the outage was shorter than the participants' lease. A cable target,
a ``set_pressure`` or valve call, or a ``MoveCable`` goal sent during a partition would then be
applied after it, by a driver whose watchdog took the rig to its safe state in the meantime.
So each command carries a ``stamp``: its sender's clock when it was sent (ROS time, ns since the
UNIX epoch), and a driver refuses one older than its ``command_max_age_s``.

**The clocks of two hosts differ**, by milliseconds with NTP and by any amount without it, so a
driver cannot compare a stamp with its own clock directly. :class:`ClockOffset` estimates the
offset of the supervisor's clock from the heartbeats the driver already receives (10 Hz,
``std_msgs/Header`` stamped by the mode manager): each beat gives ``received - stamp = offset +
delay`` with ``delay >= 0``, and the estimate is the smallest such value over the last
:data:`HEARTBEAT_WINDOW` beats, i.e. the offset plus the shortest delivery seen. A command's age
is then ``(received - stamp) - estimate``: its delivery time beyond the fastest heartbeat's,
whatever the clocks' offset. It is short of the true delivery time by the fastest beat's delay
(well under a millisecond on a LAN), so a skewed clock never makes a fresh command look stale.

Why the minimum and not a mean: delays are one-sided (queueing and resending only add), so the
minimum is the value nearest the offset (the filter NTP uses for the same reason), and the late
beats DDS resends after an outage are never the minimum. Why a count of beats and not a time
window: during an outage no beat arrives, and a count keeps the estimate from before it.
What it follows late: an offset that grows (the supervisor's clock stepped back, or another
supervisor behind the first) shows only once the older beats have left the window
(:data:`HEARTBEAT_WINDOW` beats, 5 s at 10 Hz); until then commands look older by the step, and
a refusal names the offset used. An offset that shrinks is followed at once. Before the first
stamped beat (a driver started by hand) the clocks are assumed to agree (offset 0: one host, or
hosts synchronized by NTP). Beats with a zero stamp (``ros2 topic pub ... std_msgs/msg/Header``
without one) are not samples. One heartbeat publisher is assumed (the mode manager).

**A zero stamp means unstamped**: a command typed by hand (``ros2 service call`` without a stamp,
the tools that do not stamp yet). It is accepted by default (``accept_unstamped``), so every
existing caller keeps working, and counted; a driver that requires stamps refuses it. A stamp
ahead of the estimate (age below zero: a clock step, or jitter below the fastest beat's delay)
is not stale and is accepted.

Not thread-safe: the driver nodes call it from their executor thread only.
"""

from __future__ import annotations

import math
from collections import deque

from jamming_control.errors import JammingControlError

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000

#: Heartbeats the clock-offset estimate looks back over (5 s at the mode manager's 10 Hz).
HEARTBEAT_WINDOW = 50


class StaleCommandError(JammingControlError):
    """A command too old, or unstamped where stamps are required, was refused; nothing was sent."""


def stamp_ns(sec: int, nanosec: int) -> int:
    """A ``builtin_interfaces/Time`` as ns since the epoch; 0 for the zero (unstamped) stamp."""
    return int(sec) * NS_PER_S + int(nanosec)


class ClockOffset:
    """Offset of the heartbeat publisher's clock, as ``min(received - stamp)`` over recent beats.

    ``offset_ns`` is in ns (the receiver's clock minus the sender's, plus the fastest delivery
    seen); None before the first stamped beat. See the module docstring for why the minimum.
    """

    def __init__(self, window: int = HEARTBEAT_WINDOW) -> None:
        if window < 1:
            raise ValueError(f'window must be at least 1 beat, got {window}')
        self._samples: deque[int] = deque(maxlen=window)

    def add(self, stamp: int, received: int) -> None:
        """One heartbeat: its ``stamp`` and when it was received, ns; a zero stamp is ignored."""
        if stamp != 0:
            self._samples.append(received - stamp)

    @property
    def offset_ns(self) -> int | None:
        return min(self._samples) if self._samples else None

    @property
    def beats(self) -> int:
        """How many beats the estimate is the minimum of (at most the window)."""
        return len(self._samples)


class CommandAgeGate:
    """Refuses commands older than ``max_age_s`` (s) by their sender's stamp, skew-free.

    ``accept_unstamped``: whether a zero stamp passes (see the module docstring). Counters
    (``accepted``, ``unstamped``, ``refused``), ``oldest_accepted_s`` (the largest age passed, s:
    the margin left under the limit) and ``last_refusal`` (its message, '' if none) are for the
    driver's ``/diagnostics``.

    :raises ValueError: ``max_age_s`` not finite or not above zero.
    """

    def __init__(self, max_age_s: float, accept_unstamped: bool = True,
                 window: int = HEARTBEAT_WINDOW) -> None:
        if not math.isfinite(max_age_s) or max_age_s <= 0.0:
            raise ValueError(f'max_age_s must be a finite number of seconds above 0, got '
                             f'{max_age_s}')
        self.max_age_s = max_age_s
        self.accept_unstamped = accept_unstamped
        self.clock = ClockOffset(window)
        self.accepted = 0
        self.unstamped = 0
        self.refused = 0
        self.oldest_accepted_s: float | None = None
        self.last_refusal = ''

    def heartbeat(self, stamp: int, received: int) -> None:
        """A supervisor heartbeat stamped ``stamp``, received at ``received`` (ns, own clock)."""
        self.clock.add(stamp, received)

    def age_s(self, stamp: int, received: int) -> float:
        """A stamped command's age, s: ``received - stamp`` less the clock-offset estimate."""
        offset = self.clock.offset_ns or 0
        return (received - stamp - offset) / NS_PER_S

    def check(self, what: str, stamp: int, received: int) -> float | None:
        """Pass or refuse one command (``what`` names it in the message); ns arguments.

        Returns the command's age in s, or None for an unstamped command that is accepted.

        :raises StaleCommandError: older than ``max_age_s``, or unstamped while stamps are
            required; the message names the age, the limit, the offset used and the next step.
        """
        if stamp == 0:
            if not self.accept_unstamped:
                self._refuse(
                    f'unstamped command refused: {what} has a zero stamp and this driver '
                    'requires stamps (accept_unstamped is false); nothing was sent to the '
                    "device; set the command's stamp to the sender's current time")
            self.unstamped += 1
            return None
        age = self.age_s(stamp, received)
        if age > self.max_age_s:
            self._refuse(
                f'stale command refused: {what} stamped {age:.2f} s before it arrived, older '
                f'than command_max_age_s {self.max_age_s:.2f} s ({self.describe_offset()}); it '
                'waited in the network (DDS resends what was sent during an outage) and nothing '
                'was sent to the device; send it again if it is still wanted')
        self.accepted += 1
        if self.oldest_accepted_s is None or age > self.oldest_accepted_s:
            self.oldest_accepted_s = age
        return age

    def describe_offset(self) -> str:
        """The clock-offset estimate in words, for messages and diagnostics."""
        offset = self.clock.offset_ns
        if offset is None:
            return 'no stamped heartbeat yet: the clocks are assumed to agree'
        return (f'clock offset {offset / NS_PER_S:+.3f} s (this host minus the supervisor, the '
                f'least of {self.clock.beats} heartbeat(s))')

    def report(self) -> dict[str, str]:
        """Diagnostic values: limit, counters, offset estimate, last refusal."""
        offset = self.clock.offset_ns
        return {'command_max_age_s': f'{self.max_age_s:.3f}',
                'commands_stamped_accepted': str(self.accepted),
                'commands_unstamped': str(self.unstamped),
                'commands_refused_stale': str(self.refused),
                'oldest_accepted_age_s': ('none' if self.oldest_accepted_s is None
                                          else f'{self.oldest_accepted_s:.3f}'),
                'clock_offset_s': 'unknown' if offset is None else f'{offset / NS_PER_S:.6f}',
                'clock_offset_beats': str(self.clock.beats),
                'last_stale_refusal': self.last_refusal}

    def _refuse(self, message: str) -> None:
        self.refused += 1
        self.last_refusal = message
        raise StaleCommandError(message)
