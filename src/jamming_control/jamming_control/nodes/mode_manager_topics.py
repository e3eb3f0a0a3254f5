"""The mode manager's view of the drivers: their topics, kept newest-first, as an Observation.

Observations come from the drivers' topics: ``<regulator>/state``, ``valves/state`` (valve
states read back and each line's chamber pressure sensor) and ``turnbuckles/cable_states``. A
line's pressure is its chamber sensor when it has one, else the regulator's reading while the
line's inlet is open, else unknown. A driver silent for ``watchdog.observation_timeout_s`` is
SILENT. A driver's latched ``~/connection`` report newer than its last data message and not
CONNECTED (a port gone, a bus lost: the driver stops publishing data then) gives the link state
and its cause at once, without waiting for the silence timeout.

Discovery: a driver node counts as discovered once every service client the mode manager
calls it through is ready, every topic it commands the driver on has a matched subscriber (the
turnbuckles' ``cable_target``: a target published before the driver's subscription matched is
dropped silently, so after a restart the first move could be lost), and its state topic
delivered a message (for the turnbuckles, one per finger); until then its devices are
UNDISCOVERED, never DISCONNECTED (only a driver's own report says that). Discovery is
latched per driver: a driver lost later shows as its link.

Taking: the data topics (states, cable states, ground truth: about 180 messages a second) are
subscribed on a second node that no executor spins (``<node>_taker``), and
:meth:`DriverTopics.observe` takes what they queued at the start of every control tick,
serialized, and deserializes only what counts (the newest per topic, per finger for the cable
states); a slot's time is the middleware's receive time of its message (on the steady
clock), not the time it was taken. Every message through an executor costs a wake-up and a
wait-set rebuild in Python, while the loop only ever reads the newest: taken in one pass per
tick they cost a fraction (``docs/performance.md``). The connection reports stay executor
callbacks, since each one wakes the loop at once (a lost device is acted on at once).

Thread-safety: the connection callbacks replace a slot's message and time in one assignment
each; :meth:`DriverTopics.observe` runs on the control loop's thread, which alone takes the
data topics, and reads each slot once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from jamming_sim.rig_description import RigDescription
from rclpy.serialization import deserialize_message

from jamming_control.modes.observation import (
    FingerObservation,
    LineObservation,
    Link,
    Observation,
    ValveState,
)
from jamming_control.nodes.driver_base import LATCHED_QOS
from jamming_interfaces.msg import (
    CableState,
    Connection,
    LineState,
    SimGroundTruth,
    ValveBankState,
)

LINK = {Connection.STATE_DISCONNECTED: Link.DISCONNECTED,
        Connection.STATE_CONNECTING: Link.CONNECTING,
        Connection.STATE_CONNECTED: Link.CONNECTED,
        Connection.STATE_SILENT: Link.SILENT,
        Connection.STATE_FAULT: Link.FAULT,
        Connection.STATE_UNDISCOVERED: Link.UNDISCOVERED}
VALVE = {LineState.VALVE_UNKNOWN: ValveState.UNKNOWN,
         LineState.VALVE_PRESSURIZE: ValveState.PRESSURIZE,
         LineState.VALVE_HOLD: ValveState.HOLD, LineState.VALVE_VENT: ValveState.VENT}
VALVE_MSG = {value: key for key, value in VALVE.items()}


@dataclass
class Latest:
    """The newest message of one driver topic and when it arrived (steady clock, s)."""

    msg: Any = None
    at: float = -math.inf


class DriverTopics:
    """Subscribes to every driver topic of ``rig`` on ``node``; assembles observations.

    ``wake`` is called on every connection report (a lost device is acted on at once);
    ``services`` maps each driver node name to the service clients the node calls it through,
    ``commanded`` to the publishers it commands the driver on (each needs a matched subscriber
    before the driver counts as discovered); ``taker`` is the node the data topics are
    subscribed on (default ``node``; see the module docstring).
    """

    def __init__(self, node: Any, rig: RigDescription, valves: str, turnbuckles: str,
                 wake: Callable[[], None], services: Mapping[str, Sequence[Any]],
                 taker: Any = None, commanded: Mapping[str, Sequence[Any]] | None = None
                 ) -> None:
        self.rig = rig
        self.started_at = time.monotonic()
        self._services = services
        self._commanded = dict(commanded or {})
        #: driver node name -> steady time it was discovered (latched)
        self.discovered_at: dict[str, float] = {}
        self.valve_node, self.turnbuckle_node = valves, turnbuckles
        self._wake = wake
        self.ground_truth: SimGroundTruth | None = None
        self.regulator_state: dict[str, Latest] = {r: Latest() for r in rig.regulators}
        self.valve_state = Latest()
        self.cable_state: dict[str, Latest] = {f: Latest() for f in rig.fingers}
        # (subscription, its message type, what to do with (message, steady receive time),
        #  the fingers whose newest message is kept, or None: only the newest message counts)
        self._taken: list[tuple[Any, Any, Callable[[Any, float], None], frozenset[str] | None]]
        self._taken = []
        taker = node if taker is None else taker
        for regulator in rig.regulators:
            self._take(taker, LineState, f'{regulator}/state', 10,
                       self._store_at(self.regulator_state[regulator]))
        self._take(taker, ValveBankState, f'{valves}/state', 10, self._store_at(self.valve_state))
        self._take(taker, CableState, f'{turnbuckles}/cable_states', 20, self._on_cable,
                   per_finger=frozenset(rig.fingers))
        self._take(taker, SimGroundTruth, 'sim/ground_truth', 10, self._on_truth)
        self.connections: dict[str, Latest] = {
            name: Latest() for name in (*rig.regulators, valves, turnbuckles)}
        for name, slot in self.connections.items():
            node.create_subscription(Connection, f'{name}/connection',
                                     self._store(slot, wake=True), LATCHED_QOS)

    def _take(self, taker: Any, msg_type: Any, topic: str, depth: int,
              apply: Callable[[Any, float], None],
              per_finger: frozenset[str] | None = None) -> None:
        subscription = taker.create_subscription(msg_type, topic, lambda _msg: None, depth)
        self._taken.append((subscription, msg_type, apply, per_finger))

    def take(self) -> None:
        """Take every queued data message; apply the newest (per finger for cable states).

        Messages are taken serialized and only the ones that count are deserialized: the newest
        of each topic, and of the cable states the newest of each finger (newest first until
        every finger has one). They are applied oldest first. Control loop's thread only.
        """
        offset = time.monotonic() - time.time_ns() * 1e-9  # UNIX -> steady clock, s
        for subscription, msg_type, apply, per_finger in self._taken:
            handle = subscription.handle
            queued: list[tuple[bytes, Any]] = []
            while True:
                with handle:
                    taken = handle.take_message(msg_type, True)
                if taken is None:
                    break
                queued.append(taken)
            chosen: list[tuple[Any, Any]] = []
            seen: set[str] = set()
            for data, info in reversed(queued):
                msg = deserialize_message(data, msg_type)
                if per_finger is None:
                    chosen.append((msg, info))
                    break
                if msg.finger not in seen:
                    seen.add(msg.finger)
                    chosen.append((msg, info))
                if seen >= per_finger:
                    break
            for msg, info in reversed(chosen):
                received = info.get('received_timestamp') if isinstance(info, dict) else None
                at = received * 1e-9 + offset if received else time.monotonic()
                apply(msg, at)

    @staticmethod
    def _store_at(slot: Latest) -> Callable[[Any, float], None]:
        def store(msg: Any, at: float) -> None:
            slot.msg, slot.at = msg, at
        return store

    def _store(self, slot: Latest, wake: bool = False) -> Any:
        def store(msg: Any) -> None:
            slot.msg, slot.at = msg, time.monotonic()
            if wake:
                self._wake()
        return store

    def _on_cable(self, msg: CableState, at: float) -> None:
        slot = self.cable_state.get(msg.finger)
        if slot is not None:
            slot.msg, slot.at = msg, at

    def _on_truth(self, msg: SimGroundTruth, _at: float) -> None:
        self.ground_truth = msg

    def _topics_of(self, driver: str) -> dict[str, list[Latest]]:
        if driver == self.valve_node:
            return {f'{driver}/state': [self.valve_state]}
        if driver == self.turnbuckle_node:
            return {f'{driver}/cable_states': list(self.cable_state.values())}
        return {f'{driver}/state': [self.regulator_state[driver]]}

    def discovery(self, now: float) -> tuple[dict[str, str], tuple[str, ...]]:
        """Return (undiscovered driver -> what is missing, discovered drivers), latching each."""
        missing: dict[str, str] = {}
        for driver, clients in self._services.items():
            if driver in self.discovered_at:
                continue
            parts = [f'service {client.srv_name.lstrip("/")}' for client in clients
                     if not client.service_is_ready()]
            parts += [f'subscriber of {publisher.topic_name.lstrip("/")}'
                      for publisher in self._commanded.get(driver, ())
                      if publisher.get_subscription_count() == 0]
            parts += [f'topic {topic}' for topic, slots in self._topics_of(driver).items()
                      if any(slot.msg is None for slot in slots)]
            if parts:
                missing[driver] = ', '.join(parts)
            else:
                self.discovered_at[driver] = now
        seen = tuple(d for d in self._services if d in self.discovered_at)
        return missing, seen

    def observe(self, now: float) -> Observation:
        """Take the queued messages, assemble an Observation from the newest (module docstring)."""
        self.take()
        undiscovered, discovered = self.discovery(now)
        timeout = self.rig.watchdog.observation_timeout_s
        board = self.valve_state
        board_link, board_detail = link_of(board, 'valve board', now, timeout,
                                           self.connections[self.valve_node])
        valves = {}
        if board.msg is not None:
            valves = {v.line: v for v in board.msg.lines}
        lines = {}
        for name, spec in self.rig.lines.items():
            regulator = self.regulator_state[spec.regulator]
            link, detail = link_of(regulator, spec.regulator, now, timeout,
                                   self.connections[spec.regulator])
            valve = valves.get(name)
            state = VALVE.get(valve.state, ValveState.UNKNOWN) if valve else ValveState.UNKNOWN
            if spec.sensor is not None:
                fresh = board_link is Link.CONNECTED and valve is not None
                valid = fresh and bool(valve.chamber_pressure_valid)
                measured = valve.chamber_pressure_pa if valid else 0.0
            else:  # no chamber sensor: the regulator's sensor reads the chamber while fed
                reading = regulator.msg
                valid = (reading is not None and reading.valid and link is Link.CONNECTED
                         and state is ValveState.PRESSURIZE)
                measured = reading.measured_pa if valid else 0.0
            lines[name] = LineObservation(measured_pa=measured, valve=state, link=link,
                                          valid=valid, detail=detail)
        fingers = {}
        for name, slot in self.cable_state.items():
            link, detail = link_of(slot, f'finger {name} drive', now, timeout,
                                   self.connections[self.turnbuckle_node])
            msg = slot.msg
            if msg is None:
                continue
            # The cable speed the drive reports (motor velocity x travel per motor revolution).
            velocity = (msg.motor_velocity_rad_s / (2.0 * math.pi)
                        * self.rig.fingers[name].travel_per_motor_rev_m)
            fingers[name] = FingerObservation(
                travel_m=msg.cable_travel_m, tension_n=msg.cable_tension_n,
                torque_nm=msg.motor_torque_nm, contact=msg.contact, link=link, detail=detail,
                received_t_s=slot.at, velocity_m_s=velocity)
        return Observation(t_s=now, lines=lines, fingers=fingers, valve_board=board_link,
                           valve_board_detail=board_detail, undiscovered=undiscovered,
                           discovered=discovered)


def link_of(slot: Latest, device: str, now: float, timeout: float,
            report: Latest) -> tuple[Link, str]:
    """The link state of a device from its newest data message and connection report."""
    if slot.msg is None:
        if report.msg is not None and report.msg.state != Connection.STATE_CONNECTED:
            return LINK.get(report.msg.state, Link.DISCONNECTED), report.msg.detail
        return Link.UNDISCOVERED, f'no message from {device} yet'
    if report.msg is not None and report.at >= slot.at and (
            report.msg.state != Connection.STATE_CONNECTED):
        return LINK.get(report.msg.state, Link.DISCONNECTED), report.msg.detail
    if now - slot.at > timeout:
        return Link.SILENT, f'no message from {device} for {now - slot.at:.1f} s'
    connection = slot.msg.connection
    return LINK.get(connection.state, Link.DISCONNECTED), connection.detail
