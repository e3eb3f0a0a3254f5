"""Bad parameters of the driver nodes, each refused with a message naming the parameter.

A value ROS itself refuses (out of its descriptor's range, wrong type), and a value outside a
string parameter's choices, end the process at start-up with exit code 2 and one log line; a
combination that only the device layer can judge makes ``configure`` fail and the node stays
up, unconfigured. In every case not a byte reaches the device.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from jamming_sim.emulators.alicat import AlicatEmulator
from jamming_sim.emulators.pty_server import PtyServer

pytestmark = pytest.mark.ros

NODE = 'vacuum_regulator'


@pytest.fixture
def emulator() -> Iterator[tuple[AlicatEmulator, PtyServer]]:
    device = AlicatEmulator('A', unit_label='PSIG', range_low=-14.5, range_high=0.0)
    server = PtyServer(device, baud=None, name='alicat').start()
    yield device, server
    server.stop()


def regulator_args(server: PtyServer, *extra: str) -> list[str]:
    return ['--ros-args', '-r', f'__node:={NODE}', '-p', f'port:={server.path}',
            '-p', 'autostart:=true', *extra]


def exit_code(process: Any, timeout: float = 20.0) -> int:
    return int(process.process.wait(timeout))


def refused_at_start(process: Any) -> str:
    """The one FATAL line of a process that refused to start (its text after the prefix)."""
    assert exit_code(process) == 2, process.tail()
    log = process.log()
    assert 'Traceback' not in log, log
    lines = re.findall(r'\[FATAL\] \[[\d.]+\] \[jamming\]: refusing to start: (.*)', log)
    assert len(lines) == 1, log
    return lines[0]


def test_an_out_of_range_poll_rate_from_a_params_file_ends_the_process_with_code_2(
        emulator: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any],
        tmp_path: Path) -> None:
    device, server = emulator
    params = tmp_path / 'regulator.yaml'
    params.write_text(f'{NODE}:\n  ros__parameters:\n    poll_rate_hz: 5000.0\n')
    process = ros_run('jamming_control', 'regulator_node',
                      *regulator_args(server, '--params-file', str(params)), name=NODE)
    assert refused_at_start(process) == (
        'Invalid parameter value (5000.0) for parameter. Reason: Parameter poll_rate_hz out of '
        'range Min: 0.1, Max: 1000.0, value: 5000.0: poll_rate_hz')
    assert device.received == []


def test_a_poll_rate_of_the_wrong_type_ends_the_process_with_code_2(
        emulator: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any]) -> None:
    device, server = emulator
    process = ros_run('jamming_control', 'regulator_node',
                      *regulator_args(server, '-p', 'poll_rate_hz:=fast'), name=NODE)
    assert refused_at_start(process) == (
        "Trying to set parameter 'poll_rate_hz' to 'fast' of type 'STRING', expecting type "
        "'DOUBLE': poll_rate_hz")
    assert device.received == []


def test_an_unknown_line_kind_ends_the_process_with_code_2_naming_the_choices(
        emulator: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any]) -> None:
    # ROS has no enum descriptor: the choice is checked when the node declares it, at start-up,
    # and refused the same way as a value ROS itself refuses.
    device, server = emulator
    process = ros_run('jamming_control', 'regulator_node',
                      *regulator_args(server, '-p', 'line_kind:=argon'), name=NODE)
    assert refused_at_start(process) == (
        "parameter 'line_kind' is 'argon', expected one of: vacuum, pressure")
    assert device.received == []


@pytest.mark.parametrize(('low', 'high', 'message'), [
    ('0.0', '-1000.0',
     "parameter 'range_min_pa' (0.0 Pa) must be below 'range_max_pa' (-1000.0 Pa)"),
    ('-5000.0', '-5000.0',
     "parameter 'range_min_pa' (-5000.0 Pa) must be below 'range_max_pa' (-5000.0 Pa)"),
    ('-80000.0', '-10000.0',
     'parameters range_min_pa..range_max_pa must contain 0 Pa, the safe state'),
])
def test_a_setpoint_range_the_regulator_cannot_use_makes_configure_fail_and_nothing_is_sent(
        emulator: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any],
        ros_probe: Any, low: str, high: str, message: str) -> None:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    from jamming_interfaces.srv import SetLinePressure

    device, server = emulator
    process = ros_run('jamming_control', 'regulator_node', *regulator_args(
        server, '-p', f'range_min_pa:={low}', '-p', f'range_max_pa:={high}'), name=NODE)
    ros_probe.wait_for_node(NODE, process=process)
    assert ros_probe.wait_until(lambda: 'autostart: configure failed' in process.log(), 10.0)
    assert f'configure failed: {message}' in process.log()
    state = ros_probe.call(GetState, f'/{NODE}/get_state', GetState.Request())
    assert state.current_state.label == 'unconfigured'
    # Configuring again from outside fails the same way; the node stays up.
    again = ros_probe.call(ChangeState, f'/{NODE}/change_state', ChangeState.Request(
        transition=Transition(id=Transition.TRANSITION_CONFIGURE)))
    assert not again.success
    assert process.log().count(f'configure failed: {message}') == 2
    refused = ros_probe.call(SetLinePressure, f'/{NODE}/set_pressure',
                             SetLinePressure.Request(setpoint_pa=-1000.0))
    assert not refused.accepted
    assert refused.message.startswith(f'{NODE} is not active')
    assert process.alive()
    assert device.received == []


def test_parameters_cannot_be_changed_at_runtime_and_the_refusal_names_them(
        emulator: tuple[AlicatEmulator, PtyServer], ros_run: Callable[..., Any],
        ros_probe: Any) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    _, server = emulator
    process = ros_run('jamming_control', 'regulator_node', *regulator_args(server), name=NODE)
    ros_probe.wait_for_node(NODE, process=process)
    response = ros_probe.call(SetParameters, f'/{NODE}/set_parameters', SetParameters.Request(
        parameters=[Parameter(name='poll_rate_hz', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=5000.0))]))
    (result,) = response.results
    assert not result.successful
    assert result.reason == 'Trying to set a read-only parameter: poll_rate_hz.'
    assert process.alive()


def test_a_valve_line_without_channels_makes_configure_fail_naming_both_parameters(
        ros_run: Callable[..., Any], ros_probe: Any) -> None:
    from jamming_sim.emulators.numato import NumatoEmulator

    board = NumatoEmulator(relay_count=8)
    with PtyServer(board, name='numato') as server:
        process = ros_run('jamming_control', 'valve_node', '--ros-args', '-r', '__node:=valves',
                          '-p', f'port:={server.path}', '-p', 'autostart:=true',
                          '-p', 'line_names:=[finger_left]',
                          '-p', 'lines.finger_left.inlet_channel:=0', name='valves')
        ros_probe.wait_for_node('valves', process=process)
        assert ros_probe.wait_until(lambda: 'autostart: configure failed' in process.log(), 10.0)
        assert ("configure failed: parameters 'lines.finger_left.inlet_channel' and "
                "'lines.finger_left.exhaust_channel' must both be set") in process.log()
        assert process.alive()
        process.stop()


def test_a_valve_safe_state_outside_the_choices_ends_the_process_with_code_2(
        ros_run: Callable[..., Any]) -> None:
    process = ros_run('jamming_control', 'valve_node', '--ros-args', '-r', '__node:=valves',
                      '-p', 'line_names:=[finger_left]',
                      '-p', 'lines.finger_left.safe_state:=open', name='valves')
    assert refused_at_start(process) == (
        "parameter 'lines.finger_left.safe_state' is 'open', expected one of: pressurize, hold, "
        'vent')


def test_a_turnbuckle_finger_without_a_node_id_ends_the_process_with_code_2(
        ros_run: Callable[..., Any]) -> None:
    process = ros_run('jamming_control', 'turnbuckle_node', '--ros-args',
                      '-r', '__node:=turnbuckles', '-p', 'can_interface:=virtual',
                      '-p', 'finger_names:=[left]', name='turnbuckles')
    assert refused_at_start(process) == (
        "parameter 'fingers.left.node_id' must be set for finger 'left'")
