"""``valve_node``: the Numato relay board driving two normally closed valves per line.

Interfaces:

- ``~/state`` ``jamming_interfaces/ValveBankState``: every line as READ BACK from the board;
- ``~/set_state`` ``jamming_interfaces/SetValveState``: PRESSURIZE / HOLD / VENT one line
  (``LineState.VALVE_*``); the driver closes before it opens, so a line never has both valves
  open, not even during the transition;
- ``~/connection`` (latched), ``/diagnostics``.

Parameters: ``port``, ``relay_count``, ``line_names`` and per line ``lines.<name>.inlet_channel``,
``lines.<name>.exhaust_channel``, ``lines.<name>.safe_state`` (``vent`` for a pressure line;
``hold`` or ``vent`` for a jamming line: holding keeps a grasp jammed when the supervisor dies).
"""

from __future__ import annotations

from std_msgs.msg import Header

from jamming_control.devices import numato_driver as numato
from jamming_control.devices.transport import ConnectionState, SerialOpener, SerialSettings
from jamming_control.errors import ConfigError, JammingControlError
from jamming_control.nodes.driver_base import DriverNode, LinkReport, connection_code, run_node
from jamming_interfaces.msg import Connection, LineState, ValveBankState, ValveState
from jamming_interfaces.srv import SetValveState

TO_MSG = {numato.LineState.PRESSURIZE: LineState.VALVE_PRESSURIZE,
          numato.LineState.HOLD: LineState.VALVE_HOLD,
          numato.LineState.VENT: LineState.VALVE_VENT}
FROM_MSG = {value: key for key, value in TO_MSG.items()}
_STATE_NAMES = {'pressurize': numato.LineState.PRESSURIZE, 'hold': numato.LineState.HOLD,
                'vent': numato.LineState.VENT}


class ValveNode(DriverNode):
    """Lifecycle node around :class:`ValveManifold` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('valves', device_name='valves')
        p = self.params
        self.device_name = p.string('device_name', self.get_name(),
                                    'device name used in messages and diagnostics')
        self.port = p.string('port', 'loop://', 'serial port path or pyserial URL')
        self.baud = p.integer('baud', 115200, 'nominal baud rate (USB CDC)', 1200, 921600)
        self.relay_count = p.integer('relay_count', 8, 'relays on the board', 1, 32)
        self.command_timeout_s = p.floating('command_timeout_s', 0.2,
                                            'reply timeout per command, s', 0.005, 5.0)
        self.line_names = p.strings('line_names', [], 'names of the valve lines')
        self.line_channels: dict[str, tuple[int, int]] = {}
        self.safe_states: dict[str, numato.LineState] = {}
        for line in self.line_names:
            inlet = p.integer(f'lines.{line}.inlet_channel', -1,
                              f'relay channel of the inlet valve of {line}', -1, 31)
            exhaust = p.integer(f'lines.{line}.exhaust_channel', -1,
                                f'relay channel of the exhaust valve of {line}', -1, 31)
            safe = p.string(f'lines.{line}.safe_state', 'vent',
                            f'state of {line} in the safe state', choices=list(_STATE_NAMES))
            self.line_channels[line] = (inlet, exhaust)
            self.safe_states[line] = _STATE_NAMES[safe]
        self.frame_id = p.string('frame_id', self.get_name(), 'frame_id of published headers')
        self.driver: numato.ValveManifold | None = None
        self.readback: dict[str, numato.LineReadback] = {}
        self.state_pub = self.create_lifecycle_publisher(ValveBankState, '~/state', 10)
        self.create_service(SetValveState, '~/set_state', self._on_set_state)

    # ---------------------------------------------------------------- hooks
    def device_configure(self) -> None:
        if not self.line_names:
            raise ConfigError("parameter 'line_names' is empty: configure at least one line")
        for line, (inlet, exhaust) in self.line_channels.items():
            if inlet < 0 or exhaust < 0:
                raise ConfigError(f"parameters 'lines.{line}.inlet_channel' and "
                                  f"'lines.{line}.exhaust_channel' must both be set")
        self.driver = numato.ValveManifold(
            SerialOpener(SerialSettings(self.port, self.baud, self.command_timeout_s)),
            self.line_channels, relay_count=self.relay_count,
            command_timeout_s=self.command_timeout_s, name=self.device_name)

    def device_open(self) -> None:
        assert self.driver is not None
        self._publish(self.driver.open())

    def device_close(self) -> None:
        if self.driver is not None:
            self.driver.close()

    def device_poll(self) -> None:
        assert self.driver is not None
        self._publish(self.driver.poll())

    def device_safe_state(self, reason: str) -> str:
        if self.driver is None:
            return 'no device'
        done = []
        failures = []
        for line, state in self.safe_states.items():
            try:
                self.readback[line] = self.driver.set_state(line, state)
                done.append(f'{line} {state.value}')
            except JammingControlError as error:
                failures.append(f'{line}: {error}')
        self._publish(dict(self.readback))
        if failures:
            raise JammingControlError('; '.join(failures))
        return ', '.join(done)

    def device_report(self) -> LinkReport:
        if self.driver is None:
            return LinkReport(Connection.STATE_DISCONNECTED, 'not configured')
        state = self.driver.connection_state
        counters = self.driver.counters
        detail = '' if state is ConnectionState.CONNECTED else (self.driver.last_error or
                                                                state.value)
        values = {'port': self.port, 'commands': str(counters.commands),
                  'timeouts': str(counters.timeouts),
                  'garbage_replies': str(counters.garbage_replies)}
        values.update({f'line {name}': self._state_name(rb) for name, rb in
                       self.readback.items()})
        return LinkReport(connection_code(state), detail,
                          rx_errors=counters.garbage_replies + counters.rejected,
                          reconnects=counters.reconnects, values=values)

    @staticmethod
    def _state_name(readback: numato.LineReadback) -> str:
        try:
            return readback.state.value
        except JammingControlError:
            return 'both open (fault)'

    # ---------------------------------------------------------------- service
    def _on_set_state(self, request: SetValveState.Request,
                      response: SetValveState.Response) -> SetValveState.Response:
        def apply() -> str:
            assert self.driver is not None
            if request.line not in self.line_channels:
                raise ConfigError(f"unknown line '{request.line}': known lines are "
                                  f"{', '.join(self.line_names)}")
            if request.state not in FROM_MSG:
                raise ConfigError(f'unknown valve state {request.state}: use 1 (PRESSURIZE), '
                                  '2 (HOLD) or 3 (VENT)')
            readback = self.driver.set_state(request.line, FROM_MSG[request.state])
            self.readback[request.line] = readback
            self._publish(dict(self.readback))
            response.state = TO_MSG[readback.state]
            return f'{request.line}: {readback.state.value}'

        response.accepted, response.message = self.guarded(apply)
        return response

    # ---------------------------------------------------------------- publishing
    def _publish(self, readback: dict[str, numato.LineReadback]) -> None:
        self.readback.update(readback)
        header = Header(stamp=self.stamp(), frame_id=self.frame_id)
        report = self.device_report()
        lines = []
        for name, rb in self.readback.items():
            try:
                state = TO_MSG[rb.state]
            except JammingControlError:
                state = LineState.VALVE_UNKNOWN
            inlet, exhaust = self.line_channels[name]
            lines.append(ValveState(header=header, line=name, state=state,
                                    inlet_open=rb.inlet_open, exhaust_open=rb.exhaust_open,
                                    inlet_channel=inlet, exhaust_channel=exhaust))
        self.state_pub.publish(ValveBankState(
            header=header, lines=lines,
            connection=Connection(device=self.device_name, state=report.state,
                                  detail=report.detail, reconnects=report.reconnects,
                                  rx_errors=report.rx_errors, since=header.stamp)))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control valve_node``."""
    return run_node(ValveNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
