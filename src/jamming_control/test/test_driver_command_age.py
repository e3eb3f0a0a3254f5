"""The drivers refuse stale commands by their stamps, over real ROS (issue 19).

Each driver runs in its own process against its device emulator (the byte boundary); the test
process plays the supervisor: it publishes the heartbeat stamped by a clock that is off by a
known skew, and stamps its commands with that clock, ``age`` seconds back for a command that
waited in the network. What reached the device is read from the emulator.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from jamming_sim.emulators.alicat import AlicatEmulator
from jamming_sim.emulators.numato import NumatoEmulator
from jamming_sim.emulators.odrive import ODriveEmulator
from jamming_sim.emulators.pty_server import PtyServer
from jamming_sim.emulators.slcan import SlcanAdapter
from turnbuckle_helpers import start_turnbuckles

pytestmark = pytest.mark.ros

PSI = 6894.757293168  # Pa per psi
NS = 1_000_000_000
REFUSAL = (r'stale command refused: {what} stamped (?P<age>\d+\.\d\d) s before it arrived, older '
           r'than command_max_age_s {limit} s \({offset}\); it waited in the network \(DDS '
           r'resends what was sent during an outage\) and nothing was sent to the device; send '
           r'it again if it is still wanted')
SKEWED = (r'clock offset (?P<offset>[+-]\d+\.\d{3}) s \(this host minus the supervisor, the '
          r'least of \d+ heartbeat\(s\)\)')


class SkewedSupervisor:
    """The probe as a supervisor whose clock is ``behind_s`` behind this host's (negative: ahead).

    Publishes ``/jamming/heartbeat`` at 10 Hz stamped by that clock while the probe spins.
    """

    def __init__(self, probe: Any, behind_s: float) -> None:
        from std_msgs.msg import Header

        self.probe = probe
        self.behind_ns = round(behind_s * NS)
        self.publisher = probe.node.create_publisher(Header, '/jamming/heartbeat', 10)
        probe.node.create_timer(0.1, lambda: self.publisher.publish(Header(stamp=self.stamp())))

    def stamp(self, age_s: float = 0.0) -> Any:
        """Its clock now, less ``age_s``, as a builtin_interfaces/Time."""
        from builtin_interfaces.msg import Time

        ns = self.probe.node.get_clock().now().nanoseconds - self.behind_ns - round(age_s * NS)
        return Time(sec=ns // NS, nanosec=ns % NS)


def now_stamp(probe: Any, age_s: float = 0.0) -> Any:
    """This host's clock less ``age_s`` (a supervisor on this host, no heartbeat)."""
    from builtin_interfaces.msg import Time

    ns = probe.node.get_clock().now().nanoseconds - round(age_s * NS)
    return Time(sec=ns // NS, nanosec=ns % NS)


def driver_status(diagnostics: list[Any], node: str, test: Callable[[Any, dict[str, str]], bool]
                  ) -> tuple[Any, dict[str, str]] | None:
    """The newest /diagnostics status of ``node`` for which ``test(status, values)`` holds."""
    for array in reversed(list(diagnostics)):
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name.startswith(f'{node}:') and test(status, values):
                return status, values
    return None


def wait_for_offset(probe: Any, diagnostics: list[Any], node: str) -> dict[str, str]:
    """Wait until ``node``'s /diagnostics show a clock offset from 3 beats or more; its values."""
    found: list[dict[str, str]] = []

    def estimated() -> bool:
        hit = driver_status(diagnostics, node,
                            lambda _s, v: int(v.get('clock_offset_beats', '0')) >= 3)
        if hit is not None:
            found.append(hit[1])
        return hit is not None

    assert probe.wait_until(estimated, 15.0), f'{node}: no clock offset on /diagnostics'
    return found[-1]


WARN = 1  # diagnostic_msgs/DiagnosticStatus.WARN (a byte constant in rclpy)


def level(status: Any) -> int:
    raw = status.level
    return int.from_bytes(raw, 'little') if isinstance(raw, bytes) else int(raw)


# ------------------------------------------------------------------------------ regulator
REGULATOR = 'vacuum_regulator'


@pytest.fixture
def alicat() -> Iterator[tuple[AlicatEmulator, PtyServer]]:
    device = AlicatEmulator('A', unit_label='PSIG', range_low=-14.5, range_high=0.0,
                            time_constant_s=0.05)
    server = PtyServer(device, baud=None, name='alicat').start()
    yield device, server
    server.stop()


def start_regulator(server: PtyServer, ros_run: Callable[..., Any], probe: Any,
                    *extra: str) -> Any:
    process = ros_run('jamming_control', 'regulator_node', '--ros-args', '-r',
                      f'__node:={REGULATOR}', '-p', f'port:={server.path}', '-p', 'unit_id:=A',
                      '-p', 'autostart:=true', '-p', 'range_min_pa:=-80000.0',
                      '-p', 'range_max_pa:=0.0', '-p', 'device_units:=PSIG',
                      '-p', 'diagnostics_period_s:=0.2', *extra, name=REGULATOR)
    probe.wait_for_node(REGULATOR, process=process)
    return process


def set_pressure(probe: Any, value: float, stamp: Any = None) -> Any:
    from jamming_interfaces.srv import SetLinePressure

    request = SetLinePressure.Request(setpoint_pa=value)
    if stamp is not None:
        request.stamp = stamp
    return probe.call(SetLinePressure, f'/{REGULATOR}/set_pressure', request)


def setpoint_commands(device: AlicatEmulator) -> list[str]:
    """Setpoint commands as the device received them ("AS<value>", "ALS <value>")."""
    return [line for line in device.received
            if line.upper().startswith(('AS', 'ALS ')) and line.upper() != 'ALS']


def device_setpoint_for(pa: float) -> float:
    """What the device holds for a gauge setpoint ``pa``: psi with two decimals, in Pa."""
    return round(pa / PSI, 2) * PSI


def test_a_set_pressure_from_a_clock_40_s_behind_is_applied_fresh_and_refused_once_older_than_the_watchdog_time(  # noqa: E501
        alicat: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any],
        ros_probe: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    device, server = alicat
    diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
    supervisor = SkewedSupervisor(ros_probe, 40.0)
    process = start_regulator(server, ros_run, ros_probe, '-p', 'watchdog_timeout_s:=3.0')
    values = wait_for_offset(ros_probe, diagnostics, REGULATOR)
    # The estimate is the skew plus the fastest heartbeat's delivery (well under 0.5 s here).
    assert 40.0 <= float(values['clock_offset_s']) < 40.5, values
    assert values['command_max_age_s'] == '3.000'  # not set: the watchdog time

    fresh = set_pressure(ros_probe, -20000.0, supervisor.stamp())
    assert fresh.accepted, fresh.message  # 40 s by this host's clock, fresh by the supervisor's
    assert device.state().setpoint_gauge_pa == pytest.approx(device_setpoint_for(-20000.0),
                                                             abs=1.0)
    waited = set_pressure(ros_probe, -30000.0, supervisor.stamp(age_s=1.5))
    assert waited.accepted, waited.message  # 1.5 s old: within the watchdog's 3 s
    assert device.state().setpoint_gauge_pa == pytest.approx(device_setpoint_for(-30000.0),
                                                             abs=1.0)
    before = setpoint_commands(device)

    stale = set_pressure(ros_probe, -50000.0, supervisor.stamp(age_s=5.0))
    assert not stale.accepted
    match = re.fullmatch(REFUSAL.format(what='set_pressure', limit=r'3\.00', offset=SKEWED),
                         stale.message)
    assert match, stale.message
    assert 5.0 <= float(match['age']) < 5.5
    assert 40.0 <= float(match['offset']) < 40.5
    ros_probe.spin(0.3)
    assert setpoint_commands(device) == before  # nothing of it reached the device
    assert device.state().setpoint_gauge_pa == pytest.approx(device_setpoint_for(-30000.0),
                                                             abs=1.0)
    assert f'refused: {stale.message}' in process.log()
    assert ros_probe.wait_until(lambda: driver_status(
        diagnostics, REGULATOR, lambda s, v: level(s) == WARN
        and s.message == stale.message and v['commands_refused_stale'] == '1') is not None,
        5.0), 'the refusal is not on /diagnostics'


def test_an_unstamped_set_pressure_is_refused_only_by_a_regulator_that_requires_stamps(
        alicat: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any],
        ros_probe: Any) -> None:
    device, server = alicat
    start_regulator(server, ros_run, ros_probe, '-p', 'accept_unstamped:=false')
    from sensor_msgs.msg import FluidPressure

    pressures = ros_probe.collect(FluidPressure, f'/{REGULATOR}/pressure')
    assert ros_probe.wait_until(lambda: bool(pressures), 10.0)  # past its start-up setpoint
    before = setpoint_commands(device)
    unstamped = set_pressure(ros_probe, -10000.0)
    assert not unstamped.accepted
    assert unstamped.message == (
        'unstamped command refused: set_pressure has a zero stamp and this driver requires '
        'stamps (accept_unstamped is false); nothing was sent to the device; set the '
        "command's stamp to the sender's current time")
    assert setpoint_commands(device) == before
    # No heartbeat: this host's clock is taken as the sender's; the limit is the default 1 s.
    late = set_pressure(ros_probe, -10000.0, now_stamp(ros_probe, age_s=2.0))
    assert not late.accepted
    assert re.fullmatch(REFUSAL.format(
        what='set_pressure', limit=r'1\.00',
        offset='no stamped heartbeat yet: the clocks are assumed to agree'), late.message), (
        late.message)
    assert setpoint_commands(device) == before
    stamped = set_pressure(ros_probe, -10000.0, now_stamp(ros_probe))
    assert stamped.accepted, stamped.message
    assert device.state().setpoint_gauge_pa == pytest.approx(device_setpoint_for(-10000.0),
                                                             abs=1.0)


# ------------------------------------------------------------------------------ valves
VALVES = 'valves'


def test_stale_valve_calls_are_refused_and_no_relay_command_reaches_the_board(
        ros_run: Callable[..., Any], ros_probe: Any) -> None:
    from jamming_interfaces.msg import LineState
    from jamming_interfaces.srv import SetValveState, SetValveStates

    device = NumatoEmulator(relay_count=8)
    with PtyServer(device, name='numato') as server:
        process = ros_run(
            'jamming_control', 'valve_node', '--ros-args', '-r', f'__node:={VALVES}',
            '-p', f'port:={server.path}', '-p', 'autostart:=true', '-p', 'poll_rate_hz:=10.0',
            '-p', 'line_names:=[finger_left, actuator]',
            '-p', 'lines.finger_left.inlet_channel:=0',
            '-p', 'lines.finger_left.exhaust_channel:=1',
            '-p', 'lines.actuator.inlet_channel:=2', '-p', 'lines.actuator.exhaust_channel:=3',
            name=VALVES)
        ros_probe.wait_for_node(VALVES, process=process)
        # Both lines vent in the safe state: the exhaust relays 1 and 3.
        assert ros_probe.wait_until(lambda: device.relay_mask == 0b1010, 10.0)
        ros_probe.spin(0.3)
        relay_writes = [c for c in device.commands if 'read' not in c]
        one = ros_probe.call(SetValveState, f'/{VALVES}/set_state', SetValveState.Request(
            line='finger_left', state=LineState.VALVE_PRESSURIZE,
            stamp=now_stamp(ros_probe, age_s=3.0)))
        many = ros_probe.call(SetValveStates, f'/{VALVES}/set_states', SetValveStates.Request(
            lines=['finger_left', 'actuator'],
            states=[LineState.VALVE_PRESSURIZE, LineState.VALVE_PRESSURIZE],
            stamp=now_stamp(ros_probe, age_s=3.0)))
        ros_probe.spin(0.3)
        assert [c for c in device.commands if 'read' not in c] == relay_writes
        assert device.relay_mask == 0b1010
        offset = 'no stamped heartbeat yet: the clocks are assumed to agree'
        for response, what in ((one, 'set_state'), (many, 'set_states')):
            assert not response.accepted
            match = re.fullmatch(REFUSAL.format(what=what, limit=r'1\.00', offset=offset),
                                 response.message)
            assert match, response.message
            assert 3.0 <= float(match['age']) < 3.5
        fresh = ros_probe.call(SetValveState, f'/{VALVES}/set_state', SetValveState.Request(
            line='finger_left', state=LineState.VALVE_PRESSURIZE, stamp=now_stamp(ros_probe)))
        assert fresh.accepted, fresh.message
        assert device.relay_mask == 0b1001  # finger_left inlet 0 open, actuator still venting


# ------------------------------------------------------------------------------ turnbuckles
TURNBUCKLES = 'turnbuckles'


def test_a_stale_cable_target_and_a_stale_move_goal_send_no_frame_and_a_fresh_target_moves(
        ros_run: Callable[..., Any], ros_probe: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from jamming_control.cli.ros_client import RaceFreeActionClient

    from jamming_interfaces.action import MoveCable
    from jamming_interfaces.msg import CableTarget

    drives = ODriveEmulator([0, 1])
    with PtyServer(SlcanAdapter(drives), name='slcan') as server:
        diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
        supervisor = SkewedSupervisor(ros_probe, -25.0)  # 25 s ahead of this host
        process = start_turnbuckles(server.path, ros_run, ros_probe,
                                    ['-p', 'watchdog_timeout_s:=2.0'])
        values = wait_for_offset(ros_probe, diagnostics, TURNBUCKLES)
        assert -25.0 <= float(values['clock_offset_s']) < -24.5, values
        publisher = ros_probe.node.create_publisher(CableTarget, f'/{TURNBUCKLES}/cable_target',
                                                    10)
        assert ros_probe.wait_until(lambda: publisher.get_subscription_count() >= 1, 10.0)
        ros_probe.spin(0.5)
        commands_before = list(drives.log)
        publisher.publish(CableTarget(finger='left', mode=CableTarget.MODE_TRAVEL,
                                      target_travel_m=0.004, stamp=supervisor.stamp(age_s=4.0)))
        refusal = "refused: stale command refused: cable_target for 'left' stamped"
        assert ros_probe.wait_until(lambda: refusal in process.log(), 10.0), process.tail()

        client = RaceFreeActionClient(ros_probe.node, MoveCable, f'/{TURNBUCKLES}/move_cable')
        try:
            assert ros_probe.wait_until(client.server_is_ready, 10.0)
            sent = client.send_goal_async(MoveCable.Goal(
                finger='right', mode=MoveCable.Goal.MODE_TRAVEL, target_travel_m=0.004,
                stamp=supervisor.stamp(age_s=4.0)))
            assert ros_probe.wait_until(sent.done, 10.0)
            result_future = sent.result().get_result_async()
            assert ros_probe.wait_until(result_future.done, 10.0)
            result = result_future.result().result
        finally:
            client.destroy()
        assert not result.success
        match = re.fullmatch(REFUSAL.format(what="move_cable goal for 'right'", limit=r'2\.00',
                                            offset=SKEWED), result.message)
        assert match, result.message
        assert 4.0 <= float(match['age']) < 4.5
        assert -25.0 <= float(match['offset']) < -24.5
        ros_probe.spin(0.3)
        assert drives.log == commands_before  # no command frame reached either drive
        assert drives.axis(0).state == drives.axis(1).state == 1  # both still IDLE

        publisher.publish(CableTarget(finger='left', mode=CableTarget.MODE_TRAVEL,
                                      target_travel_m=0.004, stamp=supervisor.stamp()))
        # 4 mm of cable = 40 motor revolutions (1 mm lead, gear 10), ramped at 4 mm/s.
        assert ros_probe.wait_until(lambda: drives.axis(0).input_pos == pytest.approx(40.0),
                                    10.0), drives.axis(0).input_pos
        assert drives.axis(0).state == 8  # armed: closed loop


def test_stale_commands_do_not_feed_the_watchdog_so_the_device_still_goes_safe_on_time(
        alicat: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any],
        ros_probe: Any) -> None:
    device, server = alicat
    process = start_regulator(server, ros_run, ros_probe, '-p', 'watchdog_timeout_s:=1.0')
    armed = set_pressure(ros_probe, -20000.0, now_stamp(ros_probe))  # arms the watchdog
    assert armed.accepted, armed.message
    armed_at = time.monotonic()
    # Stale copies keep arriving (a writer's history resent after an outage), every 0.2 s.
    refusals = 0
    while time.monotonic() - armed_at < 2.0:
        stale = set_pressure(ros_probe, -40000.0, now_stamp(ros_probe, age_s=5.0))
        refusals += not stale.accepted
        ros_probe.spin(0.2)
    match = re.search(r'watchdog: no command or heartbeat for (\d+\.\d\d) s \(limit 1\.00 s\); '
                      r'safe state: setpoint 0 Pa gauge', process.log())
    assert match, process.tail(20)
    assert refusals >= 5
    # Silence counted from the one fresh command: the stale ones did not feed it.
    assert 1.0 <= float(match.group(1)) < 1.5
    assert device.state().setpoint_gauge_pa == 0.0
