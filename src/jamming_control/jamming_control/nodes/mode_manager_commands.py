"""The mode manager's command sender: commands out to the drivers' services and topics.

Per device the commands go out in order, one service call in flight at a time; valve commands
that queue up behind a call in flight (a safe state's lines, say) go out together in the next
``set_states`` call, one board transaction, a line named twice taking its last state. Cable
commands are published on ``<turnbuckles>/cable_target`` at once. A call a driver refuses, or
never answers within :data:`COMMAND_REPLY_TIMEOUT_S`, is reported to ``on_failed(command,
owner, message)``; every outcome, good or bad, also to the ``on_result`` given with the
command (:data:`ResultCallback`): the driver's response carries its read-back.

Every request and cable target is stamped with the node's clock when it goes out (not when it
was queued), so the drivers can refuse one that DDS delivers late, e.g. resent after a network
outage (:mod:`jamming_control.command_age`; the drivers measure the age against this clock as
the heartbeat, stamped by the same clock, shows it).

Thread-safety: call :meth:`CommandSender.execute` and :meth:`CommandSender.expire` with
``lock`` held; the service-response callbacks take it themselves.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from jamming_sim.rig_description import RigDescription
from std_srvs.srv import Trigger

from jamming_control.modes.observation import (
    CableMode,
    Command,
    IdleCable,
    MoveCable,
    SetPressure,
    SetValve,
    StopCable,
    valve_batch,
)
from jamming_control.nodes.mode_manager_topics import VALVE_MSG
from jamming_interfaces.msg import CableTarget
from jamming_interfaces.srv import SetLinePressure, SetValveStates

#: A driver command without a reply after this long failed (the driver died mid-call), s.
COMMAND_REPLY_TIMEOUT_S = 3.0

Owner = Any  # the Request a command belongs to, or None for the node's own commands
FailedCallback = Callable[[Command, Owner, str], None]
#: ``on_result(command, accepted, message, response)``: ``response`` is the driver's service
#: response for a SetPressure (its ``setpoint_pa`` read back), for a SetValve a mapping line ->
#: read-back ``LineState.VALVE_*`` of the whole board transaction; None when the call failed or
#: for a cable command (published, no reply).
ResultCallback = Callable[[Command, bool, str, Any], None]
_Entry = tuple[Command, Owner, 'ResultCallback | None']


class CommandSender:
    """Sends commands through the driver nodes' interfaces (see the module docstring)."""

    def __init__(self, node: Any, rig: RigDescription, lock: threading.RLock, valves: str,
                 turnbuckles: str, on_failed: FailedCallback) -> None:
        self.lock = lock
        self._on_failed = on_failed
        self._clock = node.get_clock()
        self.pressure_clients = {r: node.create_client(SetLinePressure, f'{r}/set_pressure')
                                 for r in rig.regulators}
        self.valve_client = node.create_client(SetValveStates, f'{valves}/set_states')
        self.estop_client = node.create_client(Trigger, f'{turnbuckles}/estop')
        self.clear_client = node.create_client(Trigger, f'{turnbuckles}/clear_errors')
        self.cable_pub = node.create_publisher(CableTarget, f'{turnbuckles}/cable_target', 20)
        self.queues: dict[str, deque[_Entry]] = {}
        # device key -> (future, client, [(command, owner, on_result)], sent at): one call in
        # flight per device; the valve commands queued behind it go out together in the next call
        self.in_flight: dict[str, tuple[Any, Any, list[_Entry], float]] = {}

    def execute(self, commands: tuple[Command, ...], owner: Owner,
                on_result: ResultCallback | None = None) -> None:
        """Send commands; per device they go out in order, one call in flight at a time."""
        keys: dict[str, None] = {}  # the devices given commands, in order
        for command in commands:
            if isinstance(command, MoveCable | StopCable | IdleCable):
                self._publish_cable(command)
                if on_result is not None:
                    on_result(command, True, 'published', None)
                continue
            key = command.regulator if isinstance(command, SetPressure) else 'valves'
            self.queues.setdefault(key, deque()).append((command, owner, on_result))
            keys[key] = None
        for key in keys:
            self._pump(key)

    def _pump(self, key: str) -> None:
        if key in self.in_flight or not self.queues.get(key):
            return
        queue = self.queues[key]
        batch = [queue.popleft()]
        command = batch[0][0]
        if isinstance(command, SetPressure):
            client = self.pressure_clients[command.regulator]
            request: Any = SetLinePressure.Request(setpoint_pa=float(command.setpoint_pa),
                                                   stamp=self._stamp())
        else:
            batch += queue
            queue.clear()
            states = valve_batch(c for c, _owner, _cb in batch if isinstance(c, SetValve))
            client = self.valve_client
            request = SetValveStates.Request(
                lines=list(states), states=[VALVE_MSG[state] for state in states.values()],
                stamp=self._stamp())
        if not client.service_is_ready():
            self._failed_batch(batch, f'{client.srv_name} is not available')
            self._pump(key)
            return
        future = client.call_async(request)
        self.in_flight[key] = (future, client, batch, time.monotonic())

        def done(fut: Any) -> None:
            with self.lock:
                entry = self.in_flight.get(key)
                if entry is None or entry[0] is not fut:
                    return  # expired already (see expire)
                del self.in_flight[key]
                response = fut.result() if fut.exception() is None else None
                if response is None:
                    self._failed_batch(batch, f'{client.srv_name} failed: {fut.exception()}')
                elif not response.accepted:
                    self._failed_batch(batch, response.message, response)
                else:
                    # Valves: the read-back per line (the response's states are parallel to
                    # the request's lines, which merge every queued valve command).
                    payload = (dict(zip(request.lines, response.states, strict=False))
                               if isinstance(request, SetValveStates.Request) else response)
                    for command, _owner, on_result in batch:
                        if on_result is not None:
                            on_result(command, True, response.message, payload)
                self._pump(key)

        future.add_done_callback(done)

    def expire(self, now: float) -> None:
        """Fail calls a driver never answered (it died mid-call) so its queue moves on."""
        for key, (future, client, batch, sent) in list(self.in_flight.items()):
            if now - sent < COMMAND_REPLY_TIMEOUT_S:
                continue
            del self.in_flight[key]
            client.remove_pending_request(future)
            future.cancel()
            self._failed_batch(batch, f'{client.srv_name} did not answer within '
                                      f'{COMMAND_REPLY_TIMEOUT_S:.1f} s')
            self._pump(key)

    def _stamp(self) -> Any:
        """Now on the node's clock, as a ``builtin_interfaces/Time`` for a command's stamp."""
        return self._clock.now().to_msg()

    def _failed_batch(self, batch: list[_Entry], message: str, response: Any = None) -> None:
        for command, owner, on_result in batch:
            self._on_failed(command, owner, message)
            if on_result is not None:
                on_result(command, False, message, response)

    def _publish_cable(self, command: MoveCable | StopCable | IdleCable) -> None:
        msg = CableTarget(finger=command.finger, stamp=self._stamp())
        if isinstance(command, MoveCable):
            msg.mode = (CableTarget.MODE_TENSION if command.mode is CableMode.TENSION
                        else CableTarget.MODE_TRAVEL)
            msg.target_travel_m = float(command.target_travel_m)
            msg.target_tension_n = float(command.target_tension_n)
            msg.max_speed_m_s = float(command.max_speed_m_s)
        elif isinstance(command, StopCable):
            msg.mode = CableTarget.MODE_STOP
        else:
            msg.mode = CableTarget.MODE_IDLE
        self.cable_pub.publish(msg)
