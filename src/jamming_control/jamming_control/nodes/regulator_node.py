"""``regulator_node``: one Alicat-style pressure or vacuum regulator as a lifecycle node.

Interfaces (relative to the node, so ``/vacuum_regulator/pressure`` for a node of that name):

- ``~/pressure`` ``sensor_msgs/FluidPressure``: ABSOLUTE pressure, Pa (gauge reading + ambient);
- ``~/state`` ``jamming_interfaces/LineState``: setpoint and measured gauge Pa, status codes;
- ``~/connection`` ``jamming_interfaces/Connection`` (latched), ``/diagnostics``;
- ``~/set_pressure`` ``jamming_interfaces/SetLinePressure``: setpoint, gauge Pa; refused, and
  nothing sent, when its ``stamp`` is older than ``command_max_age_s`` (:mod:`.driver_base`);
- ``~/hold`` ``std_srvs/SetBool``: true holds the valve (``hold_mode``), false cancels the hold.

At open the node stops a streaming device (``@@ <id>``), reads its firmware (``VE``) and model
(``??M*``), logs them and puts them on ``/diagnostics``; ``setpoint_command`` ``auto`` sends
``LS`` setpoints to firmware that has them (9v00 and later), ``S`` otherwise.

Safe state: setpoint 0 Pa gauge (the configured range must contain 0).

Example: ``ros2 run jamming_control regulator_node --ros-args -r __node:=vacuum_regulator
-p port:=/dev/ttyUSB0 -p line_kind:=vacuum -p range_min_pa:=-90000.0 -p autostart:=true``
"""

from __future__ import annotations

import math

from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Header
from std_srvs.srv import SetBool

from jamming_control.devices.alicat_driver import AlicatRegulator, RegulatorReading
from jamming_control.devices.chunked_serial import ChunkedOpener
from jamming_control.devices.transport import ConnectionState, SerialSettings
from jamming_control.devices.units import STANDARD_ATMOSPHERE_PA
from jamming_control.errors import ConfigError
from jamming_control.nodes.driver_base import DriverNode, LinkReport, connection_code, run_node
from jamming_interfaces.msg import Connection, LineState
from jamming_interfaces.srv import SetLinePressure

_KINDS = {'vacuum': LineState.KIND_VACUUM, 'pressure': LineState.KIND_PRESSURE}


class RegulatorNode(DriverNode):
    """Lifecycle node around :class:`AlicatRegulator` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('regulator')
        p = self.params
        self.port = p.string('port', 'loop://', 'serial port path or pyserial URL')
        self.baud = p.integer('baud', 19200, 'serial baud rate', 1200, 921600)
        self.unit_id = p.string('unit_id', 'A', 'Alicat unit ID',
                                choices=[chr(c) for c in range(ord('A'), ord('Z') + 1)])
        self.line_kind = p.string('line_kind', 'vacuum', 'what the regulator feeds',
                                  choices=list(_KINDS))
        self.device_units = p.string('device_units', 'PSIG',
                                     'unit label the device reports in (PSIG, kPa, ...)')
        self.range_min_pa = p.floating('range_min_pa', -90000.0,
                                       'lowest allowed setpoint, gauge Pa', -101325.0, 1.0e6)
        self.range_max_pa = p.floating('range_max_pa', 0.0,
                                       'highest allowed setpoint, gauge Pa', -101325.0, 1.0e6)
        self.ambient_pa = p.floating('ambient_pa', STANDARD_ATMOSPHERE_PA,
                                     'ambient absolute pressure, Pa', 50000.0, 110000.0)
        self.command_timeout_s = p.floating('command_timeout_s', 0.1,
                                            'reply timeout per command, s', 0.005, 5.0)
        self.hold_mode = p.string('hold_mode', 'closed', 'what ~/hold true does',
                                  choices=['closed', 'position'])
        self.query_columns = p.boolean('query_columns', False,
                                       'read the column layout (??D*) on open')
        self.setpoint_command = p.string(
            'setpoint_command', 'auto', 'setpoint form: LS (firmware 9v00+), S (legacy) or auto '
            '(from the firmware the device reports with VE)', choices=['auto', 'LS', 'S'])
        self.driver: AlicatRegulator | None = None
        self.last: RegulatorReading | None = None
        self.pressure_pub = self.create_lifecycle_publisher(FluidPressure, '~/pressure', 10)
        self.state_pub = self.create_lifecycle_publisher(LineState, '~/state', 10)
        self.create_service(SetLinePressure, '~/set_pressure', self._on_set_pressure)
        self.create_service(SetBool, '~/hold', self._on_hold)

    # ---------------------------------------------------------------- hooks
    def device_configure(self) -> None:
        if not self.range_min_pa < self.range_max_pa:
            raise ConfigError(f"parameter 'range_min_pa' ({self.range_min_pa} Pa) must be below "
                              f"'range_max_pa' ({self.range_max_pa} Pa)")
        if not self.range_min_pa <= 0.0 <= self.range_max_pa:
            raise ConfigError('parameters range_min_pa..range_max_pa must contain 0 Pa, '
                              'the safe state')
        if self.line_kind == 'vacuum' and self.range_min_pa < -self.ambient_pa:
            raise ConfigError(f"parameter 'range_min_pa' ({self.range_min_pa} Pa) asks for more "
                              f'vacuum than ambient pressure ({self.ambient_pa} Pa) allows')
        self.driver = AlicatRegulator(
            ChunkedOpener(SerialSettings(self.port, self.baud, self.command_timeout_s)),
            setpoint_range_pa=(self.range_min_pa, self.range_max_pa), unit_id=self.unit_id,
            device_unit=self.device_units, ambient_pa=self.ambient_pa,
            command_timeout_s=self.command_timeout_s, query_layout_on_open=self.query_columns,
            use_ls_setpoint={'auto': None, 'LS': True, 'S': False}[self.setpoint_command],
            name=self.device_name)

    def device_open(self) -> None:
        assert self.driver is not None
        self._publish(self.driver.open())
        self.get_logger().info(f'{self.device_name}: Alicat {self.driver.identity.describe()}')

    def device_close(self) -> None:
        if self.driver is not None:
            self.driver.close()

    def device_poll(self) -> None:
        assert self.driver is not None
        self._publish(self.driver.poll())

    def device_safe_state(self, reason: str) -> str:
        if self.driver is None:
            return 'no device'
        reading = self.driver.set_setpoint(0.0)
        if reading.held:
            reading = self.driver.cancel_hold()
        self._publish(reading)
        return 'setpoint 0 Pa gauge'

    def device_report(self) -> LinkReport:
        if self.driver is None:
            return LinkReport(Connection.STATE_DISCONNECTED, 'not configured')
        state = self.driver.connection_state
        counters = self.driver.counters
        detail = '' if state is ConnectionState.CONNECTED else (self.driver.last_error or
                                                                state.value)
        return LinkReport(
            connection_code(state), detail,
            rx_errors=counters.garbage_replies + counters.rejected,
            reconnects=counters.reconnects,
            values={'port': self.port, 'unit_id': self.unit_id,
                    'commands': str(counters.commands), 'timeouts': str(counters.timeouts),
                    'garbage_replies': str(counters.garbage_replies),
                    'link_losses': str(counters.link_losses),
                    'model': self.driver.identity.model,
                    'firmware': self.driver.identity.firmware,
                    'measured_pa': f'{self.last.pressure_gauge_pa:.1f}' if self.last else '',
                    'status': ' '.join(self.last.status) if self.last else ''})

    # ---------------------------------------------------------------- services
    def _on_set_pressure(self, request: SetLinePressure.Request,
                         response: SetLinePressure.Response) -> SetLinePressure.Response:
        def apply() -> str:
            assert self.driver is not None
            reading = self.driver.set_setpoint(request.setpoint_pa)
            self._publish(reading)
            # What the device reports it was asked for (LS); a ramping controller's frame shows
            # the value on the way there.
            requested = reading.requested_gauge_pa
            response.setpoint_pa = requested if requested is not None else \
                reading.setpoint_gauge_pa
            return (f'setpoint {response.setpoint_pa:.1f} Pa gauge (now '
                    f'{reading.setpoint_gauge_pa:.1f} Pa)')

        if request.line and request.line not in (self.device_name, self.get_name()):
            response.accepted = False
            response.message = (f"unknown line '{request.line}': this node serves "
                                f"'{self.device_name}'")
            return response
        if not math.isfinite(request.setpoint_pa):
            # Checked here too so the reply names the field; the driver refuses it anyway.
            response.accepted = False
            response.message = f'setpoint_pa must be finite, got {request.setpoint_pa}'
            return response
        response.accepted, response.message = self.guarded(apply, 'set_pressure',
                                                           request.stamp)
        return response

    def _on_hold(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        def apply() -> str:
            assert self.driver is not None
            if not request.data:
                self._publish(self.driver.cancel_hold())
                return 'hold cancelled'
            if self.hold_mode == 'closed':
                self._publish(self.driver.hold_closed())
            else:
                self._publish(self.driver.hold_position())
            return f'valve held ({self.hold_mode})'

        response.success, response.message = self.guarded(apply)
        return response

    # ---------------------------------------------------------------- publishing
    def _publish(self, reading: RegulatorReading) -> None:
        self.last = reading
        header = Header(stamp=self.stamp(), frame_id=self.frame_id)
        self.pressure_pub.publish(FluidPressure(
            header=header, fluid_pressure=reading.pressure_absolute_pa, variance=0.0))
        report = self.device_report()
        self.state_pub.publish(LineState(
            header=header, name=self.device_name, kind=_KINDS[self.line_kind],
            setpoint_pa=reading.setpoint_gauge_pa, measured_pa=reading.pressure_gauge_pa,
            valid=True, valve_state=LineState.VALVE_UNKNOWN, status_codes=list(reading.status),
            hold=reading.held,
            # ``since`` is when the connection state was entered, not this reading's stamp.
            connection=self.connection_message(report)))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control regulator_node``."""
    return run_node(RegulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
