"""``valve_node``: the Numato relay board driving two normally closed valves per line.

Interfaces:

- ``~/state`` ``jamming_interfaces/ValveBankState``: every line as READ BACK from the board;
- ``~/set_state`` ``jamming_interfaces/SetValveState``: PRESSURIZE / HOLD / VENT one line
  (``LineState.VALVE_*``); the driver closes before it opens, so a line never has both valves
  open, not even during the transition;
- ``~/set_states`` ``jamming_interfaces/SetValveStates``: several lines in one transaction (all
  closings, one read-back, all openings, one read-back); what the mode manager's safe state uses;
- ``~/connection`` (latched), ``/diagnostics``.

Both services refuse a request whose ``stamp`` is older than ``command_max_age_s``, and send
nothing (:mod:`.driver_base`).

Parameters: ``port``, ``board_model`` (a board of :mod:`~jamming_control.devices.capabilities`;
it sets the relays and analog inputs; empty: the board with ``relay_count`` relays),
``relay_count``, ``line_names`` and per line ``lines.<name>.inlet_channel``,
``lines.<name>.exhaust_channel``, ``lines.<name>.safe_state`` (``vent`` for a pressure line;
``hold`` or ``vent`` for a jamming line: holding keeps a grasp jammed when the supervisor dies),
and optionally the line's chamber pressure sensor on an analog input of the board:
``lines.<name>.sensor_adc_channel`` (-1: none), ``lines.<name>.sensor_min_pa`` and
``lines.<name>.sensor_max_pa`` (gauge range of the ratiometric sensor). The chamber pressure is
published with each line's valve state; a failed reading is published as not valid, never as a
number.
"""

from __future__ import annotations

from std_msgs.msg import Header

from jamming_control.devices import numato_driver as numato
from jamming_control.devices.capabilities import (
    NUMATO_BOARDS,
    numato_board,
    numato_board_for_relays,
)
from jamming_control.devices.chunked_serial import ChunkedOpener
from jamming_control.devices.pressure_sensor import RatiometricSensor
from jamming_control.devices.transport import ConnectionState, SerialSettings
from jamming_control.errors import ConfigError, JammingControlError
from jamming_control.nodes.driver_base import DriverNode, LinkReport, connection_code, run_node
from jamming_interfaces.msg import Connection, LineState, ValveBankState, ValveState
from jamming_interfaces.srv import SetValveState, SetValveStates

TO_MSG = {numato.LineState.PRESSURIZE: LineState.VALVE_PRESSURIZE,
          numato.LineState.HOLD: LineState.VALVE_HOLD,
          numato.LineState.VENT: LineState.VALVE_VENT}
FROM_MSG = {value: key for key, value in TO_MSG.items()}
_STATE_NAMES = {'pressurize': numato.LineState.PRESSURIZE, 'hold': numato.LineState.HOLD,
                'vent': numato.LineState.VENT}


class ValveNode(DriverNode):
    """Lifecycle node around :class:`ValveManifold` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('valves')
        p = self.params
        self.port = p.string('port', 'loop://', 'serial port path or pyserial URL')
        self.baud = p.integer('baud', 115200, 'nominal baud rate (USB CDC)', 1200, 921600)
        self.relay_count = p.integer('relay_count', 8, 'relays on the board', 1, 32)
        self.board_model = p.string('board_model', '', 'Numato board model, e.g. '
                                    'numato_usb_relay_16 (empty: the board with relay_count '
                                    'relays)', choices=['', *NUMATO_BOARDS])
        self.command_timeout_s = p.floating('command_timeout_s', 0.2,
                                            'reply timeout per command, s', 0.005, 5.0)
        self.line_names = p.strings('line_names', [], 'names of the valve lines')
        self.line_channels: dict[str, tuple[int, int]] = {}
        self.sensors: dict[str, tuple[int, RatiometricSensor]] = {}
        self.chamber_pa: dict[str, float] = {}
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
            adc = p.integer(f'lines.{line}.sensor_adc_channel', -1,
                            f'analog input of the chamber sensor of {line} (-1: none)', -1, 31)
            low = p.floating(f'lines.{line}.sensor_min_pa', -100000.0,
                             f'gauge pressure at 10 % sensor output of {line}, Pa', -110000.0,
                             1.0e7)
            high = p.floating(f'lines.{line}.sensor_max_pa', 0.0,
                              f'gauge pressure at 90 % sensor output of {line}, Pa', -110000.0,
                              1.0e7)
            if adc >= 0:
                self.sensors[line] = (adc, RatiometricSensor(low, high))
        self.driver: numato.ValveManifold | None = None
        self.readback: dict[str, numato.LineReadback] = {}
        self.state_pub = self.create_lifecycle_publisher(ValveBankState, '~/state', 10)
        self.create_service(SetValveState, '~/set_state', self._on_set_state)
        self.create_service(SetValveStates, '~/set_states', self._on_set_states)

    # ---------------------------------------------------------------- hooks
    def device_configure(self) -> None:
        if not self.line_names:
            raise ConfigError("parameter 'line_names' is empty: configure at least one line")
        for line, (inlet, exhaust) in self.line_channels.items():
            if inlet < 0 or exhaust < 0:
                raise ConfigError(f"parameters 'lines.{line}.inlet_channel' and "
                                  f"'lines.{line}.exhaust_channel' must both be set")
        board = (numato_board(self.board_model) if self.board_model else
                 numato_board_for_relays(self.relay_count))
        for line, (channel, _sensor) in self.sensors.items():
            board.check_adc_channel(channel, f"parameter 'lines.{line}.sensor_adc_channel'",
                                    "parameter 'board_model'")
        self.driver = numato.ValveManifold(
            ChunkedOpener(SerialSettings(self.port, self.baud, self.command_timeout_s)),
            self.line_channels, board=board,
            command_timeout_s=self.command_timeout_s, name=self.device_name)

    def device_open(self) -> None:
        assert self.driver is not None
        self._publish(self.driver.open())

    def device_close(self) -> None:
        if self.driver is not None:
            self.driver.close()

    def device_poll(self) -> None:
        assert self.driver is not None
        readback = self.driver.poll()
        failures = self._read_sensors()
        self._publish(readback)
        if failures:
            raise JammingControlError(failures)

    def _read_sensors(self) -> str:
        """Read every chamber sensor; a failed one is not valid. Returns the failures' text."""
        assert self.driver is not None
        failures = []
        for line, (channel, sensor) in self.sensors.items():
            try:
                self.chamber_pa[line] = sensor.counts_to_pa(self.driver.read_adc(channel))
            except JammingControlError as error:
                self.chamber_pa.pop(line, None)
                failures.append(f'{line} sensor: {error}')
        return '; '.join(failures)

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
            (state,) = self._apply({request.line: request.state})
            response.state = state
            return f'{request.line}: {_state_text(state)}'

        response.accepted, response.message = self.guarded(apply, 'set_state', request.stamp)
        return response

    def _on_set_states(self, request: SetValveStates.Request,
                       response: SetValveStates.Response) -> SetValveStates.Response:
        def apply() -> str:
            lines, states = list(request.lines), list(request.states)
            if len(lines) != len(states):
                raise ConfigError(f'{len(lines)} line(s) but {len(states)} state(s): give one '
                                  'state per line')
            repeated = sorted({line for line in lines if lines.count(line) > 1})
            if repeated:
                raise ConfigError(f"line(s) {', '.join(repeated)} named more than once")
            response.states = self._apply(dict(zip(lines, states, strict=True)))
            return ', '.join(f'{line}: {_state_text(state)}'
                             for line, state in zip(lines, response.states, strict=True))

        response.accepted, response.message = self.guarded(apply, 'set_states', request.stamp)
        return response

    def _apply(self, requested: dict[str, int]) -> list[int]:
        """Check every line and state, then set them in one driver transaction; publish.

        Returns the read-back states (``LineState.VALVE_*``) in request order.

        :raises ConfigError: no line, an unknown line or state (nothing sent).
        :raises JammingControlError: from :meth:`ValveManifold.set_states`.
        """
        assert self.driver is not None
        if not requested:
            raise ConfigError('no line given')
        for line, state in requested.items():
            if line not in self.line_channels:
                raise ConfigError(f"unknown line '{line}': known lines are "
                                  f"{', '.join(self.line_names)}")
            if state not in FROM_MSG:
                raise ConfigError(f'unknown valve state {state} for {line}: use 1 '
                                  '(PRESSURIZE), 2 (HOLD) or 3 (VENT)')
        readback = self.driver.set_states(
            {line: FROM_MSG[state] for line, state in requested.items()})
        self._publish(readback)
        return [TO_MSG[readback[line].state] for line in requested]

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
            chamber = self.chamber_pa.get(name)
            lines.append(ValveState(header=header, line=name, state=state,
                                    inlet_open=rb.inlet_open, exhaust_open=rb.exhaust_open,
                                    inlet_channel=inlet, exhaust_channel=exhaust,
                                    chamber_pressure_pa=chamber if chamber is not None else 0.0,
                                    chamber_pressure_valid=chamber is not None))
        self.state_pub.publish(ValveBankState(
            header=header, lines=lines,
            # ``since`` is when the connection state was entered, not this readback's stamp.
            connection=self.connection_message(report)))


def _state_text(state: int) -> str:
    return FROM_MSG[state].value


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control valve_node``."""
    return run_node(ValveNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
