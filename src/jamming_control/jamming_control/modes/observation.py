"""Snapshots of the rig that the mode machine and the sequencers read, and the commands they emit.

An :class:`Observation` is what the mode manager node assembles from the driver topics (about
50 Hz); a sequencer never reads anything else, so a scripted sequence of observations replays a
run exactly. Commands are plain data the node executes through the driver services, in order.

Units: gauge Pa (negative = vacuum), N, m, N m, m/s; ``t_s`` is a steady (monotonic) clock in s.
Everything here is immutable and thread-safe.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum, IntEnum

from jamming_sim.rig_description import ValveState

__all__ = [
    'CableMode',
    'Command',
    'FingerObservation',
    'IdleCable',
    'LineObservation',
    'Link',
    'MoveCable',
    'Observation',
    'SetPressure',
    'SetValve',
    'StopCable',
    'ValveState',
]


class Link(IntEnum):
    """Connection state of a device (values of ``Connection.STATE_*``).

    DISCONNECTED .. FAULT are what the device's driver reported; UNDISCOVERED is the observer's
    own: the driver's topics have not delivered a message yet (just started, or not running),
    so nothing is known about the device, and it is never called disconnected for that.
    """

    DISCONNECTED = 0
    CONNECTING = 1
    CONNECTED = 2
    SILENT = 3
    FAULT = 4
    UNDISCOVERED = 5


@dataclass(frozen=True)
class LineObservation:
    """One pneumatic line.

    ``measured_pa`` is the gauge pressure of the line's chamber, Pa; ``valid`` is false until a
    reading arrived since the last (re)connection (``measured_pa`` is then ignored). ``link`` is
    the connection of the regulator feeding the line, ``detail`` its cause text.
    """

    measured_pa: float
    valve: ValveState
    link: Link = Link.CONNECTED
    valid: bool = True
    detail: str = ''

    @property
    def reading(self) -> float | None:
        """Return the measured gauge pressure in Pa, or None when there is no usable reading."""
        if not self.valid or not math.isfinite(self.measured_pa):
            return None
        return self.measured_pa


@dataclass(frozen=True)
class FingerObservation:
    """One finger's cable drive: travel from home (m), tension (N), motor torque (N m).

    ``contact`` is the drive's own contact flag; ``detail`` names active drive errors;
    ``received_t_s`` is when the drive's reading arrived (same steady clock as
    ``Observation.t_s``; None: unknown), so a reading that stopped coming is not taken for a
    cable that stopped moving; ``velocity_m_s`` is the cable speed the drive reports (its motor
    velocity estimate times the travel per motor revolution; None: not known), so a republished
    old reading (the drive says it moves, the travel does not change) is not taken for one.
    """

    travel_m: float
    tension_n: float
    torque_nm: float
    contact: bool = False
    link: Link = Link.CONNECTED
    detail: str = ''
    received_t_s: float | None = None
    velocity_m_s: float | None = None


@dataclass(frozen=True)
class Observation:
    """A snapshot of the whole rig at steady-clock time ``t_s``, s.

    ``undiscovered`` maps each driver node the observer has not discovered yet (its services
    not ready, or its state topic silent since the observer started) to what is missing, e.g.
    ``{'valves': 'service valves/set_states, topic valves/state'}``; ``discovered`` lists the
    drivers seen. Both stay as they were once every driver was discovered (empty / all).
    """

    t_s: float
    lines: Mapping[str, LineObservation]
    fingers: Mapping[str, FingerObservation]
    valve_board: Link = Link.CONNECTED
    valve_board_detail: str = ''
    undiscovered: Mapping[str, str] = field(default_factory=dict)
    discovered: tuple[str, ...] = ()


class CableMode(Enum):
    """How a cable move is controlled; values match ``CableTarget.MODE_*``."""

    TRAVEL = 0
    TENSION = 1


@dataclass(frozen=True)
class SetPressure:
    """Set ``regulator``'s setpoint to ``setpoint_pa`` (gauge Pa)."""

    regulator: str
    setpoint_pa: float


@dataclass(frozen=True)
class SetValve:
    """Put ``line``'s valves into ``state`` (PRESSURIZE, HOLD or VENT)."""

    line: str
    state: ValveState


@dataclass(frozen=True)
class MoveCable:
    """Stream a target to ``finger``'s drive: a travel (m from home) or a tension (N).

    ``target_travel_m`` is the travel target in TRAVEL mode and the travel never to exceed in
    TENSION mode; ``max_speed_m_s`` limits the cable speed.
    """

    finger: str
    mode: CableMode
    target_travel_m: float
    target_tension_n: float
    max_speed_m_s: float


@dataclass(frozen=True)
class StopCable:
    """Stop ``finger``'s cable at once and hold its present travel (closed loop)."""

    finger: str


@dataclass(frozen=True)
class IdleCable:
    """Put ``finger``'s drive into IDLE (unpowered), e.g. on an emergency stop."""

    finger: str


Command = SetPressure | SetValve | MoveCable | StopCable | IdleCable


def valve_batch(commands: Iterable[SetValve]) -> dict[str, ValveState]:
    """Merge valve commands queued in this order into one multi-line request.

    Each line appears once, in the order it was first named, with the state it was given last
    (what the board would show after the commands one by one). Pure; raises nothing.
    """
    states: dict[str, ValveState] = {}
    for command in commands:
        states[command.line] = command.state
    return states
