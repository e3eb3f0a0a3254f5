"""Safe-state reports: which device confirmed its safe command, by read-back, and which did not.

An e-stop, a fault's safe state (the FaultMonitor's or a lost driver's) and their like send one
command set (:func:`~jamming_control.modes.behaviours.estop_commands`,
:func:`~jamming_control.modes.behaviours.safe_state_commands`). A :class:`SafeReport` follows
each device's command to its read-back:

- a regulator's 0 Pa setpoint: confirmed by the ``setpoint_pa`` its node read back from the
  device in the ``set_pressure`` response;
- the valve board's safe states: confirmed by the ``states`` the valve node read back from the
  relay board in the ``set_states`` response, line by line;
- a finger drive told to idle (e-stop) or to stop (fault): confirmed by a ``CableState``
  published after the command with the axis IDLE, or turning below
  :data:`STOPPED_RAD_S`;
- the turnbuckle node's e-stop latch (``<turnbuckles>/estop``, e-stop only): confirmed by its
  Trigger response (the Estop frame went out to every axis).

A device whose driver refused the call (link lost, port gone) or that shows no read-back within
:data:`CONFIRM_TIMEOUT_S` is NOT confirmed, with the reason. :attr:`SafeReport.success` is true
only when every device confirmed. Thread-safety: call it with the mode manager's lock held.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from jamming_sim.rig_description import RigDescription

from jamming_control.modes.observation import (
    Command,
    IdleCable,
    Link,
    Observation,
    SetPressure,
    SetValve,
    StopCable,
    valve_batch,
)
from jamming_control.nodes.awaiting import Signal
from jamming_control.nodes.mode_manager_topics import VALVE, Latest

#: A device that shows no read-back of its safe command within this long is not confirmed, s.
CONFIRM_TIMEOUT_S = 3.0
#: A stopped turnbuckle turns slower than this, rad/s (0.11 mm/s of cable).
STOPPED_RAD_S = 0.5
#: A set-pressure read-back within this of 0 Pa confirms it, Pa (the Alicat's 0.01 kPa digit).
ZERO_TOLERANCE_PA = 50.0
AXIS_IDLE = 1


class SafeReport:
    """Follows one safe command set to every device's read-back (see the module docstring)."""

    def __init__(self, label: str, rig: RigDescription, commands: tuple[Command, ...],
                 started: float, obs: Observation | None, estop_service: str = '') -> None:
        self.label = label
        self.started = started
        self.done = Signal()  # the ESTOP service awaits it
        self._building = True  # no verdict before every device is listed
        #: device -> (confirmed, text), in the order the devices were commanded
        self.results: dict[str, tuple[bool, str]] = {}
        self._pending: dict[str, str] = {}  # device -> what confirms it
        self._drives: dict[str, str] = {}  # finger -> 'idle' or 'stop'
        self._valves = valve_batch(c for c in commands if isinstance(c, SetValve))
        for command in commands:
            if isinstance(command, SetPressure):
                regulator = command.regulator
                self._pending[regulator] = f'{regulator} {command.setpoint_pa:g} Pa'
            elif isinstance(command, IdleCable | StopCable):
                kind = 'idle' if isinstance(command, IdleCable) else 'stop'
                self._drives[command.finger] = kind
                device = f'finger {command.finger} drive'
                self._pending[device] = f'{device} {"IDLE" if kind == "idle" else "stopped"}'
                finger = obs.fingers.get(command.finger) if obs is not None else None
                if finger is None or finger.link is not Link.CONNECTED:
                    state = 'no reading' if finger is None else finger.link.name
                    detail = f': {finger.detail}' if finger is not None and finger.detail else ''
                    self._settle(device, False, f'not reachable ({state}{detail})')
        if estop_service:
            self._pending[estop_service] = f'{estop_service} Estop'
        if self._valves:
            shown = ', '.join(f'{line} {state.name}' for line, state in self._valves.items())
            self._pending['valves'] = f'valves {shown}'
        self._building = False
        self._check_done()

    # -- results ---------------------------------------------------------------------------

    def on_result(self, command: Command, accepted: bool, message: str, response: Any) -> None:
        """The CommandSender's ``on_result`` for this report's commands."""
        if isinstance(command, SetPressure):
            device = command.regulator
            if not accepted or response is None:
                self._settle(device, False, f'refused: {message}')
                return
            read = float(response.setpoint_pa)
            ok = math.isfinite(read) and abs(read - command.setpoint_pa) <= ZERO_TOLERANCE_PA
            self._settle(device, ok, f'read back {read:.1f} Pa')
        elif isinstance(command, SetValve):
            if 'valves' not in self._pending or 'valves' in self.results:
                return
            if not accepted or response is None:
                self._settle('valves', False, f'refused: {message}')
                return
            wrong = []
            for line, want in self._valves.items():
                got = VALVE.get(int(response[line])) if line in response else None
                if got is not want:
                    wrong.append(f'{line} read back {got.name if got is not None else "nothing"}')
            self._settle('valves', not wrong, 'read back' if not wrong else '; '.join(wrong))

    def on_trigger(self, service: str, accepted: bool, message: str) -> None:
        """The answer of the e-stop Trigger call ``service`` (or why there was none)."""
        self._settle(service, accepted, message if accepted else f'refused: {message}')

    def check(self, now: float, cables: Mapping[str, Latest]) -> None:
        """Confirm drives from the CableStates published since the start; time out the rest."""
        for finger, kind in self._drives.items():
            device = f'finger {finger} drive'
            if device in self.results:
                continue
            slot = cables.get(finger)
            msg = slot.msg if slot is not None and slot.at >= self.started else None
            if msg is not None:
                if kind == 'idle' and msg.axis_state == AXIS_IDLE:
                    self._settle(device, True, 'read back axis IDLE')
                elif kind == 'stop' and (abs(msg.motor_velocity_rad_s) < STOPPED_RAD_S
                                         or msg.axis_state == AXIS_IDLE):
                    self._settle(device, True, f'read back {msg.motor_velocity_rad_s:.2f} rad/s')
        if now - self.started >= CONFIRM_TIMEOUT_S:
            for device in list(self._pending):
                if device not in self.results:
                    self._settle(device, False, f'no read-back within {CONFIRM_TIMEOUT_S:.1f} s')

    def _settle(self, device: str, ok: bool, text: str) -> None:
        if device in self.results:
            return
        self.results[device] = (ok, text)
        self._check_done()

    def _check_done(self) -> None:
        if not self._building and all(device in self.results for device in self._pending):
            self.done.set()

    # -- report ----------------------------------------------------------------------------

    @property
    def success(self) -> bool:
        """Whether every device confirmed (False while any is pending)."""
        return self.done.is_set() and all(ok for ok, _text in self.results.values())

    def text(self) -> str:
        """E.g. ``vacuum_regulator 0 Pa confirmed (read back 0.0 Pa); valves ... NOT ...``."""
        parts = []
        for device, what in self._pending.items():
            result = self.results.get(device)
            if result is None:
                parts.append(f'{what}: waiting for the read-back')
            else:
                ok, text = result
                parts.append(f'{what} {"confirmed" if ok else "NOT confirmed"} ({text})')
        return '; '.join(parts)

    def unconfirmed(self) -> list[str]:
        """The devices that did not confirm (or are still pending)."""
        return [d for d in self._pending if not self.results.get(d, (False, ''))[0]]
