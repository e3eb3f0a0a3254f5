"""Fault injection into the simulated rig (the ``sim/inject_fault`` service's back end).

Faults (names match ``jamming_interfaces/srv/InjectFault``), by target:

=============  =====================================================  ==========================
fault          targets                                                value
=============  =====================================================  ==========================
unplug         a regulator, ``valve_board``, ``can`` (pty removed);   -
               a finger (its CAN node drops off the bus)
replug         the same                                               -
silent         a regulator, ``valve_board``, ``can``                  duration, s (0 = until
                                                                      clear)
garbage        a regulator, ``valve_board``, ``can``                  replies to garble (>= 1)
leak           a line                                                 leak conductance, m^3/s
stuck_valve    a line (both valves freeze in their present state)     -
motor_error    a finger (the axis disarms with these error bits)      error bits (0 = 0x1)
stall          a finger (the drive train binds up to this torque)     stall torque, N m
noise          a regulator (Pa on its reading) or a finger (N m on    standard deviation
               its load torque)
clear          any target: removes every fault on it                  -
=============  =====================================================  ==========================

Garbage bytes come from the rig's seeded generator. Device faults need a
:class:`~jamming_sim.rig.devices.DeviceBridge`; line and noise faults work on a bare
:class:`~jamming_sim.rig.rig.Rig`. :meth:`FaultInjector.apply` raises
:class:`~jamming_sim.errors.EmulatorError` with the reason for an unknown target or fault, a bad
value, or a device fault without devices, and changes nothing then. Not thread-safe: hold
:attr:`Rig.lock`.
"""

from __future__ import annotations

import math

from jamming_sim.emulators.pty_server import PtyServer
from jamming_sim.errors import EmulatorError
from jamming_sim.rig.devices import AxisFaults, DeviceBridge
from jamming_sim.rig.rig import Rig

FAULTS = ('unplug', 'replug', 'silent', 'garbage', 'leak', 'stuck_valve', 'motor_error',
          'stall', 'noise', 'clear')
SERIAL_TARGETS_EXTRA = ('valve_board', 'can')


class FaultInjector:
    """Applies and clears faults; expires timed ones from :meth:`tick`."""

    def __init__(self, rig: Rig, devices: DeviceBridge | None = None) -> None:
        self.rig = rig
        self.devices = devices
        self._silent_until: dict[str, float] = {}
        self.active: dict[str, set[str]] = {}

    # ------------------------------------------------------------------ api
    def targets(self) -> list[str]:
        """Every name a fault can target."""
        names = list(self.rig.description.regulators) + list(SERIAL_TARGETS_EXTRA)
        return names + list(self.rig.finger_by_name) + list(self.rig.pneumatics.lines)

    def apply(self, target: str, fault: str, value: float = 0.0) -> str:
        """Inject ``fault`` on ``target``; returns what was done. :raises EmulatorError: bad."""
        if fault not in FAULTS:
            raise EmulatorError(f'unknown fault {fault!r}; faults: {", ".join(FAULTS)}')
        if not math.isfinite(value):
            raise EmulatorError(f'fault value must be finite, got {value!r}')
        if target not in self.targets():
            raise EmulatorError(f'unknown fault target {target!r}; targets: '
                                f'{", ".join(self.targets())}')
        if fault == 'clear':
            return self._clear(target)
        done = getattr(self, f'_{fault}')(target, value)
        self.active.setdefault(target, set()).add(fault)
        return str(done)

    def tick(self, now: float) -> None:
        """Expire timed faults (silent with a duration) at sim time ``now``."""
        for target, until in list(self._silent_until.items()):
            if now >= until:
                del self._silent_until[target]
                self._server(target).set_silent(False)
                self.active.get(target, set()).discard('silent')

    # ------------------------------------------------------------------ helpers
    def _bridge(self, fault: str) -> DeviceBridge:
        if self.devices is None:
            raise EmulatorError(f'fault {fault!r} needs the emulated devices; this rig has none')
        return self.devices

    def _server(self, target: str) -> PtyServer:
        bridge = self._bridge('device')
        if target not in bridge.servers:
            raise EmulatorError(f'{target!r} is not a serial device; serial devices: '
                                f'{", ".join(bridge.servers)}')
        return bridge.servers[target]

    def _is_finger(self, target: str) -> bool:
        return target in self.rig.finger_by_name

    def _line_only(self, target: str, fault: str) -> None:
        if target not in self.rig.pneumatics.lines:
            raise EmulatorError(f'fault {fault!r} targets a line; lines: '
                                f'{", ".join(self.rig.pneumatics.lines)}')

    def _finger_only(self, target: str, fault: str) -> None:
        if not self._is_finger(target):
            raise EmulatorError(f'fault {fault!r} targets a finger; fingers: '
                                f'{", ".join(self.rig.finger_by_name)}')

    # ------------------------------------------------------------------ faults
    def _unplug(self, target: str, value: float) -> str:
        bridge = self._bridge('unplug')
        if self._is_finger(target):
            assert bridge.odrive is not None
            bridge.odrive.drop_node(bridge.axis(target).node_id, True)
            return f'{target}: CAN node dropped off the bus'
        self._server(target).unplug()
        return f'{target}: unplugged (port removed)'

    def _replug(self, target: str, value: float) -> str:
        bridge = self._bridge('replug')
        if self._is_finger(target):
            assert bridge.odrive is not None
            bridge.odrive.drop_node(bridge.axis(target).node_id, False)
            self.active.get(target, set()).discard('unplug')
            return f'{target}: CAN node back on the bus'
        server = self._server(target)
        server.replug()
        self.active.get(target, set()).discard('unplug')
        return f'{target}: replugged at {server.path}'

    def _silent(self, target: str, value: float) -> str:
        if value < 0.0:
            raise EmulatorError(f'silent duration must be >= 0 s, got {value}')
        server = self._server(target)
        server.set_silent(True)
        if value > 0.0:
            self._silent_until[target] = self.rig.time_s + value
            return f'{target}: silent for {value:g} s'
        self._silent_until.pop(target, None)
        return f'{target}: silent until cleared'

    def _garbage(self, target: str, value: float) -> str:
        count = max(1, int(value))
        server = self._server(target)
        for _ in range(count):
            n = int(self.rig.rng.integers(3, 17))
            server.replace_next_reply(bytes(self.rig.rng.integers(0, 256, n, dtype=int).tolist()))
        return f'{target}: next {count} repl{"y" if count == 1 else "ies"} garbled'

    def _leak(self, target: str, value: float) -> str:
        self._line_only(target, 'leak')
        if value < 0.0:
            raise EmulatorError(f'leak conductance must be >= 0 m^3/s, got {value}')
        self.rig.pneumatics.lines[target].extra_leak_m3_s = value
        return f'{target}: leak of {value:g} m^3/s added'

    def _stuck_valve(self, target: str, value: float) -> str:
        self._line_only(target, 'stuck_valve')
        line = self.rig.pneumatics.lines[target]
        line.inlet.set_stuck(True, self.rig.time_s)
        line.exhaust.set_stuck(True, self.rig.time_s)
        return (f'{target}: valves stuck (inlet {"open" if line.inlet.is_open else "closed"}, '
                f'exhaust {"open" if line.exhaust.is_open else "closed"})')

    def _motor_error(self, target: str, value: float) -> str:
        self._finger_only(target, 'motor_error')
        bridge = self._bridge('motor_error')
        bits = int(value) if value >= 1.0 else 0x1
        assert bridge.odrive is not None
        bridge.odrive.raise_axis_error(bridge.axis(target).node_id, bits)
        return f'{target}: axis error 0x{bits:x}, axis disarmed'

    def _stall(self, target: str, value: float) -> str:
        self._finger_only(target, 'stall')
        if value <= 0.0:
            raise EmulatorError(f'stall torque must be > 0 N m, got {value}')
        self._bridge('stall').axis_faults[target].stall_torque_nm = value
        return f'{target}: drive train binds up to {value:g} N m'

    def _noise(self, target: str, value: float) -> str:
        if value < 0.0:
            raise EmulatorError(f'noise standard deviation must be >= 0, got {value}')
        if target in self.rig.pneumatics.regulators:
            self.rig.noise_pa[target] = value
            return f'{target}: reading noise {value:g} Pa (1 sigma)'
        if self._is_finger(target):
            self._bridge('noise').axis_faults[target].noise_std_nm = value
            return f'{target}: load torque noise {value:g} N m (1 sigma)'
        raise EmulatorError(f'fault noise targets a regulator or a finger, got {target!r}')

    def _clear(self, target: str) -> str:
        rig = self.rig
        if target in rig.pneumatics.lines:
            line = rig.pneumatics.lines[target]
            line.extra_leak_m3_s = 0.0
            line.inlet.set_stuck(False, rig.time_s)
            line.exhaust.set_stuck(False, rig.time_s)
        if target in rig.pneumatics.regulators:
            rig.noise_pa.pop(target, None)
        bridge = self.devices
        if bridge is not None:
            if self._is_finger(target):
                assert bridge.odrive is not None
                axis = bridge.axis(target)
                bridge.odrive.drop_node(axis.node_id, False)
                axis.error = 0
                axis.disarm_reason = 0
                bridge.axis_faults[target] = AxisFaults()
            elif target in bridge.servers:
                server = bridge.servers[target]
                server.set_silent(False)
                server.replug()
                self._silent_until.pop(target, None)
        self.active.pop(target, None)
        return f'{target}: faults cleared'
