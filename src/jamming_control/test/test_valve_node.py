"""valve_node in its own process against the Numato relay-board emulator on a pseudo-terminal."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
from jamming_sim.emulators.numato import NumatoEmulator
from jamming_sim.emulators.pty_server import PtyServer

pytestmark = pytest.mark.ros

NODE = 'valves'
# Lines and channels as wired in the test: finger_left 0/1, actuator 2/3.
CHANNELS = {'finger_left': (0, 1), 'actuator': (2, 3)}


@pytest.fixture
def board() -> Iterator[tuple[NumatoEmulator, PtyServer]]:
    device = NumatoEmulator(relay_count=8)
    server = PtyServer(device, name='numato').start()
    yield device, server
    server.stop()


@pytest.fixture
def valves(board: tuple[NumatoEmulator, PtyServer], ros_run: Callable[..., Any],
           ros_probe: Any) -> Any:
    _, server = board
    process = ros_run(
        'jamming_control', 'valve_node', '--ros-args', '-r', f'__node:={NODE}',
        '-p', f'port:={server.path}', '-p', 'autostart:=true', '-p', 'poll_rate_hz:=10.0',
        '-p', 'line_names:=[finger_left, actuator]',
        '-p', 'lines.finger_left.inlet_channel:=0', '-p', 'lines.finger_left.exhaust_channel:=1',
        '-p', 'lines.finger_left.safe_state:=hold',
        '-p', 'lines.actuator.inlet_channel:=2', '-p', 'lines.actuator.exhaust_channel:=3',
        '-p', 'lines.actuator.safe_state:=vent', name=NODE)
    ros_probe.wait_for_node(NODE, process=process)
    return process


def set_state(probe: Any, line: str, state: int) -> Any:
    from jamming_interfaces.srv import SetValveState

    return probe.call(SetValveState, f'/{NODE}/set_state',
                      SetValveState.Request(line=line, state=state))


def set_states(probe: Any, lines: list[str], states: list[int]) -> Any:
    from jamming_interfaces.srv import SetValveStates

    return probe.call(SetValveStates, f'/{NODE}/set_states',
                      SetValveStates.Request(lines=lines, states=states))


def never_both_open(history: list[tuple[float, int]]) -> bool:
    for _, mask in history:
        for inlet, exhaust in CHANNELS.values():
            if mask >> inlet & 1 and mask >> exhaust & 1:
                return False
    return True


def test_activation_puts_every_line_in_its_configured_safe_state(
        board: tuple[NumatoEmulator, PtyServer], valves: Any, ros_probe: Any) -> None:
    device, _ = board
    # finger_left safe = HOLD (relays 0 and 1 off), actuator safe = VENT (relay 3 on only).
    assert ros_probe.wait_until(lambda: device.relay_mask == 0b1000, 10.0), bin(device.relay_mask)


def test_switching_a_line_through_every_state_never_opens_both_valves_and_reads_back(
        board: tuple[NumatoEmulator, PtyServer], valves: Any, ros_probe: Any) -> None:
    from jamming_interfaces.msg import LineState, ValveBankState

    device, _ = board
    states = ros_probe.collect(ValveBankState, f'/{NODE}/state')
    for state, mask in ((LineState.VALVE_PRESSURIZE, 0b1001), (LineState.VALVE_VENT, 0b1010),
                        (LineState.VALVE_PRESSURIZE, 0b1001), (LineState.VALVE_HOLD, 0b1000)):
        response = set_state(ros_probe, 'finger_left', state)
        assert response.accepted, response.message
        assert response.state == state
        assert device.relay_mask == mask
    assert never_both_open(device.history)

    def published_hold() -> bool:
        if not states:
            return False
        line = {v.line: v for v in states[-1].lines}['finger_left']
        return line.state == LineState.VALVE_HOLD and not line.inlet_open
    assert ros_probe.wait_until(published_hold, 5.0)


def test_a_board_that_switched_on_its_own_is_read_back_not_assumed(
        board: tuple[NumatoEmulator, PtyServer], valves: Any, ros_probe: Any) -> None:
    from jamming_interfaces.msg import LineState, ValveBankState

    device, _ = board
    states = ros_probe.collect(ValveBankState, f'/{NODE}/state')
    # Once the node publishes, its start-up writes are done: a relay forced before then could be
    # overwritten by them (seen once in a full run on a loaded machine).
    assert ros_probe.wait_until(lambda: bool(states), 10.0)
    device.force_relays(0b0100)  # actuator inlet on, as if someone drove the board by hand

    def shows_pressurize() -> bool:
        return bool(states) and {v.line: v.state for v in states[-1].lines}.get(
            'actuator') == LineState.VALVE_PRESSURIZE
    assert ros_probe.wait_until(shows_pressurize, 5.0)


def test_unknown_lines_and_states_are_refused_with_the_reason(
        board: tuple[NumatoEmulator, PtyServer], valves: Any, ros_probe: Any) -> None:
    device, _ = board
    mask = device.relay_mask
    unknown = set_state(ros_probe, 'finger_right', 1)
    assert not unknown.accepted
    assert unknown.message == "unknown line 'finger_right': known lines are finger_left, actuator"
    bad_state = set_state(ros_probe, 'actuator', 7)
    assert not bad_state.accepted
    assert bad_state.message == ('unknown valve state 7 for actuator: use 1 (PRESSURIZE), '
                                 '2 (HOLD) or 3 (VENT)')
    assert device.relay_mask == mask


def test_several_lines_are_set_in_one_call_and_read_back_in_request_order(
        board: tuple[NumatoEmulator, PtyServer], valves: Any, ros_probe: Any) -> None:
    from jamming_interfaces.msg import LineState

    device, _ = board
    assert ros_probe.wait_until(lambda: device.relay_mask == 0b1000, 10.0)
    response = set_states(ros_probe, ['actuator', 'finger_left'],
                          [LineState.VALVE_PRESSURIZE, LineState.VALVE_VENT])
    assert response.accepted, response.message
    assert list(response.states) == [LineState.VALVE_PRESSURIZE, LineState.VALVE_VENT]
    assert response.message == 'actuator: pressurize, finger_left: vent'
    assert device.relay_mask == 0b0110  # actuator inlet 2, finger_left exhaust 1
    response = set_states(ros_probe, ['finger_left', 'actuator'],
                          [LineState.VALVE_HOLD, LineState.VALVE_HOLD])
    assert response.accepted, response.message
    assert device.relay_mask == 0
    assert never_both_open(device.history)


@pytest.mark.parametrize(('lines', 'states', 'message'), [
    (['finger_left', 'thumb'], [1, 1],
     "unknown line 'thumb': known lines are finger_left, actuator"),
    (['finger_left', 'actuator'], [1, 9],
     'unknown valve state 9 for actuator: use 1 (PRESSURIZE), 2 (HOLD) or 3 (VENT)'),
    (['finger_left', 'actuator'], [1], '2 line(s) but 1 state(s): give one state per line'),
    (['actuator', 'actuator'], [1, 3], 'line(s) actuator named more than once'),
    ([], [], 'no line given'),
])
def test_a_batch_with_a_bad_entry_is_refused_whole_and_changes_nothing(
        board: tuple[NumatoEmulator, PtyServer], valves: Any, ros_probe: Any,
        lines: list[str], states: list[int], message: str) -> None:
    device, _ = board
    assert ros_probe.wait_until(lambda: device.relay_mask == 0b1000, 10.0)
    sent = len(device.commands)
    response = set_states(ros_probe, lines, states)
    assert not response.accepted
    assert response.message == message
    assert device.relay_mask == 0b1000
    assert not [c for c in device.commands[sent:] if c.startswith(('relay on', 'relay off'))]


def test_the_watchdog_takes_the_lines_to_their_safe_states_when_commands_stop(
        board: tuple[NumatoEmulator, PtyServer], ros_run: Callable[..., Any],
        ros_probe: Any) -> None:
    from jamming_interfaces.msg import LineState

    device, server = board
    process = ros_run(
        'jamming_control', 'valve_node', '--ros-args', '-r', f'__node:={NODE}',
        '-p', f'port:={server.path}', '-p', 'autostart:=true', '-p', 'watchdog_timeout_s:=0.5',
        '-p', 'line_names:=[actuator]', '-p', 'lines.actuator.inlet_channel:=2',
        '-p', 'lines.actuator.exhaust_channel:=3', name=NODE)
    ros_probe.wait_for_node(NODE, process=process)
    response = set_state(ros_probe, 'actuator', LineState.VALVE_PRESSURIZE)
    assert response.accepted, response.message
    assert device.relay_mask & 0b1100 == 0b0100
    assert ros_probe.wait_until(lambda: device.relay_mask & 0b1100 == 0b1000, 5.0)
    # The log line is written after the valves moved (and reaches the file a moment later).
    assert ros_probe.wait_until(
        lambda: 'watchdog: no command or heartbeat for' in process.log(), 5.0), process.log()


def test_each_lines_chamber_sensor_is_published_in_pascal_and_a_broken_one_as_not_valid(
        ros_run: Callable[..., Any], ros_probe: Any) -> None:
    from jamming_interfaces.msg import ValveBankState

    # Sensor on analog input 4 of a 16-relay module (inputs 0-4): 0.5 * 1023 counts =
    # mid-range of [-100, 0] kPa, i.e. -50 kPa.
    counts = {4: 512}
    device = NumatoEmulator(board='numato_usb_relay_16',
                            adc_source=lambda channel, now: counts.get(channel, 0))
    with PtyServer(device, name='numato') as server:
        process = ros_run(
            'jamming_control', 'valve_node', '--ros-args', '-r', f'__node:={NODE}',
            '-p', f'port:={server.path}', '-p', 'autostart:=true', '-p', 'poll_rate_hz:=20.0',
            '-p', 'board_model:=numato_usb_relay_16',
            '-p', 'line_names:=[finger_left]', '-p', 'lines.finger_left.inlet_channel:=0',
            '-p', 'lines.finger_left.exhaust_channel:=1',
            '-p', 'lines.finger_left.sensor_adc_channel:=4',
            '-p', 'lines.finger_left.sensor_min_pa:=-100000.0',
            '-p', 'lines.finger_left.sensor_max_pa:=0.0', name=NODE)
        ros_probe.wait_for_node(NODE, process=process)
        states = ros_probe.collect(ValveBankState, f'/{NODE}/state')
        expected = -50_000.0 + 0.5 / 818.4 * 100_000.0  # half a count above mid-range
        assert ros_probe.wait_until(
            lambda: bool(states) and states[-1].lines[0].chamber_pressure_valid, 10.0)
        assert states[-1].lines[0].chamber_pressure_pa == pytest.approx(expected, abs=1e-6)
        counts[4] = 0  # an open wire: 0 V
        assert ros_probe.wait_until(
            lambda: not states[-1].lines[0].chamber_pressure_valid, 10.0)
        assert 'outside its 10-90 % output band: check the wiring' in process.log()


def test_a_chamber_sensor_on_the_8_relay_board_is_refused_at_configure_naming_the_board(
        board: tuple[NumatoEmulator, PtyServer], ros_run: Callable[..., Any],
        ros_probe: Any) -> None:
    _, server = board
    process = ros_run(
        'jamming_control', 'valve_node', '--ros-args', '-r', f'__node:={NODE}',
        '-p', f'port:={server.path}', '-p', 'autostart:=true',
        '-p', 'board_model:=numato_usb_relay_8',
        '-p', 'line_names:=[finger_left]', '-p', 'lines.finger_left.inlet_channel:=0',
        '-p', 'lines.finger_left.exhaust_channel:=1',
        '-p', 'lines.finger_left.sensor_adc_channel:=0', name=NODE)
    assert ros_probe.wait_until(
        lambda: "parameter 'lines.finger_left.sensor_adc_channel': the valve board "
                'numato_usb_relay_8 (8 Channel USB Relay Module: 8 relays, no analog inputs) has '
                "no analog input 0; set parameter 'board_model' to a board with analog inputs"
        in process.log(), 15.0), process.log()
