"""rig.launch.py starts the drivers when sim_rig says its devices exist: both sides agree."""

from __future__ import annotations

import ast
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.ros


def launch_constant(name: str) -> str:
    tree = ast.parse((ROOT / 'src/jamming_control/launch/rig.launch.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == name for t in node.targets):
            assert isinstance(node.value, ast.Constant)
            return str(node.value.value)
    raise AssertionError(f'{name} is not defined in rig.launch.py')


def test_sim_rig_prints_the_line_the_launch_file_waits_for_once_its_devices_exist(
        tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    ready = launch_constant('SIM_READY')
    run_dir = tmp_path / 'run'
    process = ros_run('jamming_sim', 'sim_rig', '--ros-args', '-p',
                      f'rig_description:={ROOT / "config/rig_sim.yaml"}',
                      '-p', f'run_dir:={run_dir}', name='sim_rig')
    assert ros_probe.wait_until(lambda: ready in process.log() or not process.alive(), 30.0)
    assert ready in process.log(), process.tail()
    # When the line is printed the devices are there to be opened.
    assert sorted(p.name for p in run_dir.iterdir()) == [
        'can_slcan', 'pressure_regulator', 'vacuum_regulator', 'valve_board']


# --------------------------------------------------------------------------------------------
# The launch plan (bringup/launch_plan.py): the logic rig.launch.py maps onto launch actions.


def rig(name: str = 'rig_sim.yaml') -> Any:
    from jamming_sim.rig_description import load_rig_description

    return load_rig_description(ROOT / 'config' / name)


def test_launch_arguments_default_to_the_whole_simulated_stack() -> None:
    from jamming_control.bringup.launch_plan import Arguments, parse_arguments

    assert parse_arguments({}) == Arguments(sim=True, part='all', config='', record=False,
                                            bag_dir='', namespace='', use_sim_time=False)
    assert parse_arguments({'sim': 'False', 'part': 'RIG', 'record': '1'}) == Arguments(
        sim=False, part='rig', record=True)


@pytest.mark.parametrize(('values', 'message'), [
    ({'part': 'drivers'},
     "launch argument 'part' must be one of all, rig, supervisor, got 'drivers'"),
    ({'sim': 'maybe'}, "launch argument 'sim' must be true or false, got 'maybe'"),
    ({'record': 'yes please'},
     "launch argument 'record' must be true or false, got 'yes please'"),
    ({'simulate': 'true'},
     'unknown launch argument(s) simulate; expected bag_dir, calibration, config, namespace, '
     'part, record, sim, use_sim_time'),
])
def test_a_bad_launch_argument_is_refused_with_its_name(values: dict[str, str],
                                                        message: str) -> None:
    from jamming_control.bringup.launch_plan import parse_arguments
    from jamming_control.errors import ConfigError

    with pytest.raises(ConfigError) as raised:
        parse_arguments(values)
    assert str(raised.value) == message


def test_the_launch_file_declares_exactly_the_arguments_the_plan_parses() -> None:
    tree = ast.parse((ROOT / 'src/jamming_control/launch/rig.launch.py').read_text())
    (arguments,) = [n.value for n in tree.body if isinstance(n, ast.Assign)
                    and any(isinstance(t, ast.Name) and t.id == 'ARGUMENTS' for t in n.targets)]
    assert isinstance(arguments, ast.Dict)
    declared = {k.value for k in arguments.keys if isinstance(k, ast.Constant)}
    assert declared == {'sim', 'part', 'config', 'record', 'bag_dir', 'namespace',
                        'use_sim_time', 'calibration'}


def _calibration_file(tmp_path: Path, rig_name: str) -> Path:
    import yaml

    entry = {'kind': 'vacuum', 'fill_time_constant_s': 0.4, 'fill_time_constant_sigma_s': 0.01,
             'exhaust_time_constant_s': 0.3, 'exhaust_time_constant_sigma_s': 0.01,
             'dead_time_s': 0.05, 'regulator_offset_pa': 0.0, 'leak_test_pressure_pa': -85e3,
             'leak_rate_pa_s': 4.0, 'leak_resolved': True, 'leak_time_constant_s': 21250.0,
             'leak_to_inlet_conductance': 0.0}
    path = tmp_path / 'calibration.yaml'
    path.write_text(yaml.safe_dump({'calibration_version': 1, 'rig': rig_name,
                                    'created_utc': '2026-12-22T00:00:00+00:00',
                                    'lines': {'finger_left': entry}, 'fingers': {}}))
    return path


def test_a_calibration_argument_reaches_the_mode_manager_as_an_absolute_path(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from jamming_control.bringup.launch_plan import (
        Arguments,
        launch_parameters,
        parse_arguments,
        with_calibration_parameter,
    )
    from jamming_control.bringup.params import node_parameters

    description = rig()
    path = _calibration_file(tmp_path, description.name)
    monkeypatch.chdir(tmp_path)
    assert parse_arguments({'calibration': ' calibration.yaml '}) == Arguments(
        calibration='calibration.yaml')
    params = with_calibration_parameter(node_parameters(description, 'rig.yaml'), description,
                                        'calibration.yaml')
    out = launch_parameters(params, Arguments(calibration='calibration.yaml'), 'rig.yaml',
                            'p.yaml')
    assert out['mode_manager']['ros__parameters']['calibration'] == str(path)
    assert all('calibration' not in section['ros__parameters']
               for node, section in out.items() if node != 'mode_manager')
    plain = with_calibration_parameter(node_parameters(description, 'rig.yaml'), description, '')
    assert 'calibration' not in plain['mode_manager']['ros__parameters']


def test_a_calibration_of_another_rig_stops_the_bring_up_naming_both_rigs(
        tmp_path: Path) -> None:
    from jamming_control.bringup.launch_plan import with_calibration_parameter
    from jamming_control.bringup.params import node_parameters
    from jamming_control.errors import ConfigError

    description = rig()
    path = _calibration_file(tmp_path, 'another_rig')
    with pytest.raises(ConfigError) as raised:
        with_calibration_parameter(node_parameters(description, 'rig.yaml'), description,
                                   str(path))
    assert str(raised.value) == (
        f"calibration: {path}: rig: this calibration was measured on 'another_rig', not on "
        f"'{description.name}' ({description.source}); run `jamming characterize` on this rig")


def names(specs: list[Any]) -> list[str]:
    return [s.name for s in specs]


def test_the_plan_starts_the_sim_then_every_driver_then_the_supervisor() -> None:
    from jamming_control.bringup.launch_plan import Arguments, Role, plan_processes

    specs = plan_processes(rig(), Arguments(record=True))
    # Names from config/rig_sim.yaml: its two regulators, then the fixed driver nodes.
    assert names(specs) == ['sim_rig', 'vacuum_regulator', 'pressure_regulator', 'valves',
                            'turnbuckles', 'mode_manager', 'recorder']
    assert [s.role for s in specs] == [Role.SIM, *[Role.DRIVER] * 4, *[Role.SUPERVISOR] * 2]
    assert [s.lifecycle for s in specs] == [False, True, True, True, True, False, False]
    assert [s.executable for s in specs] == ['sim_rig', 'regulator_node', 'regulator_node',
                                             'valve_node', 'turnbuckle_node', 'mode_manager',
                                             'recorder']


def test_the_rig_part_is_sim_and_drivers_and_the_supervisor_part_the_rest() -> None:
    from jamming_control.bringup.launch_plan import Arguments, plan_processes

    assert names(plan_processes(rig(), Arguments(part='rig', record=True))) == [
        'sim_rig', 'vacuum_regulator', 'pressure_regulator', 'valves', 'turnbuckles']
    assert names(plan_processes(rig(), Arguments(part='supervisor', record=True))) == [
        'mode_manager', 'recorder']
    assert names(plan_processes(rig('rig_real.yaml'), Arguments(sim=False))) == [
        'vacuum_regulator', 'pressure_regulator', 'valves', 'turnbuckles', 'mode_manager']


def test_the_rig_part_alone_publishes_the_sims_truth_at_the_rate_a_1_mbit_link_carries(
) -> None:
    from jamming_control.bringup.launch_plan import for_part
    from jamming_control.bringup.params import node_parameters
    from jamming_control.errors import ConfigError

    params = node_parameters(rig(), 'rig_sim.yaml')
    split = for_part(params, 'rig')
    assert split['sim_rig']['ros__parameters']['publish_rate_hz'] == 2.0
    # The whole stack on one host keeps the sim's own default (20 Hz), and nothing else moves.
    assert 'publish_rate_hz' not in for_part(params, 'all')['sim_rig']['ros__parameters']
    assert 'publish_rate_hz' not in params['sim_rig']['ros__parameters']  # a copy
    for node in params:
        if node != 'sim_rig':
            assert split[node] == params[node], node
    with pytest.raises(ConfigError, match="part must be one of all, rig, supervisor, got 'both'"):
        for_part(params, 'both')


def test_sim_with_a_description_without_a_sim_section_is_refused() -> None:
    from jamming_control.bringup.launch_plan import Arguments, plan_processes
    from jamming_control.errors import ConfigError

    description = rig('rig_real.yaml')
    with pytest.raises(ConfigError) as raised:
        plan_processes(description, Arguments(sim=True))
    assert str(raised.value) == (f'{description.source}: sim:=true needs a rig description '
                                 'with a sim section')


def test_launch_escalates_to_sigterm_only_after_each_layer_had_its_turn() -> None:
    from jamming_control.bringup.launch_plan import (
        SHUTDOWN_ORDER,
        SIM_SHUTDOWN_WAIT_S,
        Arguments,
        Role,
        plan_processes,
    )
    from jamming_control.nodes.driver_base import SUPERVISOR_EXIT_WAIT_S

    timeouts = {s.role: s.sigterm_timeout_s for s in plan_processes(rig(), Arguments())}
    assert SHUTDOWN_ORDER == (Role.SUPERVISOR, Role.DRIVER, Role.SIM)
    # A driver waits for the supervisor, then needs about a second for its safe state.
    assert timeouts[Role.DRIVER] >= SUPERVISOR_EXIT_WAIT_S + 3.0
    # The sim waits for every driver to close its port.
    assert timeouts[Role.SIM] > SIM_SHUTDOWN_WAIT_S >= timeouts[Role.DRIVER]


def test_the_parameter_file_goes_to_the_launch_log_directory_and_carries_every_parameter(
        tmp_path: Path) -> None:
    import yaml
    from jamming_control.bringup.launch_plan import (
        Arguments,
        launch_parameters,
        parameter_file,
        write_parameter_file,
    )
    from jamming_control.bringup.params import node_parameters

    config = str(ROOT / 'config/rig_sim.yaml')
    path = parameter_file(tmp_path)
    assert path == tmp_path / 'jamming_params.yaml'
    args = Arguments(record=True, use_sim_time=True, bag_dir=str(tmp_path / 'bags'))
    write_parameter_file(launch_parameters(node_parameters(rig(), config), args, config,
                                           str(path)), path)
    written = yaml.safe_load(path.read_text())
    assert set(written) == {'vacuum_regulator', 'pressure_regulator', 'valves', 'turnbuckles',
                            'mode_manager', 'sim_rig', 'recorder'}
    assert all(section['ros__parameters']['use_sim_time'] is True
               for section in written.values())
    assert written['recorder']['ros__parameters'] == {
        'autostart': True, 'all_topics': True, 'use_sim_time': True,
        'rig_description': config, 'parameter_files': [str(path)],
        'output_root': str(tmp_path / 'bags')}
    # Ports resolve against the description's run_dir (config/rig_sim.yaml: /tmp/jamming_sim).
    assert written['vacuum_regulator']['ros__parameters']['port'] == (
        '/tmp/jamming_sim/vacuum_regulator')


def test_the_launch_file_passes_no_dict_parameters_and_writes_no_temp_file() -> None:
    # launch_ros writes a dict parameter to a launch_params_* temp file it never removes.
    source = (ROOT / 'src/jamming_control/launch/rig.launch.py').read_text()
    tree = ast.parse(source)
    assert 'tempfile' not in source
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'parameters':
            assert isinstance(node.value, ast.List)
            assert not any(isinstance(e, ast.Dict) for e in node.value.elts)


# Launch_ros's StateTransition events carry the labels of lifecycle_msgs/TransitionEvent's
# start_state and goal_state; these are the real labels of the ROS lifecycle state machine.
CONFIGURE_OK = [('unconfigured', 'configuring'), ('configuring', 'inactive')]
CONFIGURE_FAILED = [('unconfigured', 'configuring'), ('configuring', 'unconfigured')]
ACTIVATE = [('inactive', 'activating'), ('activating', 'active')]
DEACTIVATE = [('active', 'deactivating'), ('deactivating', 'inactive')]
CLEANUP = [('inactive', 'cleaningup'), ('cleaningup', 'unconfigured')]


def feed(plan: Any, events: list[tuple[str, str]]) -> list[bool]:
    return [plan.on_transition(start, goal) for start, goal in events]


def test_start_once_configures_and_activates_once_then_leaves_the_lifecycle_to_the_user(
        ) -> None:
    from jamming_control.bringup.launch_plan import StartOnce

    plan = StartOnce()
    assert feed(plan, CONFIGURE_OK) == [False, False]  # nothing before the process started
    plan = StartOnce()
    assert plan.on_process_start() is True
    assert plan.on_process_start() is False
    assert feed(plan, CONFIGURE_OK) == [False, True]
    assert plan.settled
    # The user: deactivate, cleanup, configure again, activate: nothing is undone.
    assert feed(plan, ACTIVATE + DEACTIVATE + CLEANUP + CONFIGURE_OK) == [False] * 8


def test_start_once_does_not_activate_after_a_failed_first_configure_and_a_manual_one(
        ) -> None:
    from jamming_control.bringup.launch_plan import StartOnce

    plan = StartOnce()
    assert plan.on_process_start()
    assert feed(plan, CONFIGURE_FAILED + CONFIGURE_OK) == [False] * 4


def test_start_once_fed_a_real_nodes_transition_events_activates_once_and_never_again(
        tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    """The plan against the labels a real lifecycle node publishes, the way launch_ros reads
    them (``msg.start_state.label``, ``msg.goal_state.label``)."""
    from jamming_control.bringup.launch_plan import StartOnce
    from jamming_sim.emulators.alicat import AlicatEmulator
    from jamming_sim.emulators.pty_server import PtyServer
    from lifecycle_msgs.msg import Transition, TransitionEvent
    from lifecycle_msgs.srv import ChangeState, GetState

    plan = StartOnce()
    asked: list[str] = []
    node = 'vacuum_regulator'

    def change(transition: int) -> None:
        response = ros_probe.call(ChangeState, f'/{node}/change_state',
                                  ChangeState.Request(transition=Transition(id=transition)))
        assert response.success

    def on_event(msg: Any) -> None:
        if plan.on_transition(msg.start_state.label, msg.goal_state.label):
            asked.append('activate')

    ros_probe.node.create_subscription(TransitionEvent, f'/{node}/transition_event', on_event,
                                       10)
    device = AlicatEmulator('A', unit_label='PSIG', range_low=-14.5, range_high=0.0)
    with PtyServer(device, baud=None, name='alicat') as server:
        process = ros_run('jamming_control', 'regulator_node', '--ros-args', '-r',
                          f'__node:={node}', '-p', f'port:={server.path}',
                          '-p', 'range_min_pa:=-80000.0', '-p', 'range_max_pa:=0.0', name=node)
        ros_probe.wait_for_node(node, process=process)
        assert ros_probe.wait_until(
            lambda: ros_probe.node.count_publishers(f'/{node}/transition_event') > 0, 10.0)
        assert plan.on_process_start()
        change(Transition.TRANSITION_CONFIGURE)
        assert ros_probe.wait_until(lambda: asked == ['activate'], 5.0)
        change(Transition.TRANSITION_ACTIVATE)
        for transition in (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP,
                           Transition.TRANSITION_CONFIGURE):
            change(transition)
        ros_probe.spin(0.5)
        assert asked == ['activate']
        state = ros_probe.call(GetState, f'/{node}/get_state', GetState.Request())
        assert state.current_state.label == 'inactive'  # the user's configure stands
        process.stop()


def test_jamming_up_stopped_by_two_sigterms_still_stops_every_node_in_order(
        tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    """A second SIGTERM (a supervisor's, ``timeout``'s) during the stop must not orphan nodes
    (the leak check of every test also looks for them)."""
    import signal

    process = ros_run('jamming_control', 'jamming', 'up', '--sim', '--config',
                      str(ROOT / 'config/rig_sim.yaml'), '--run-dir', str(tmp_path / 'run'),
                      '--log-dir', str(tmp_path / 'logs'), name='jamming_up')
    assert ros_probe.wait_until(lambda: 'up in ' in process.log() or not process.alive(),
                                90.0), process.tail(30)
    process.signal(signal.SIGTERM)
    ros_probe.spin(0.3)
    process.signal(signal.SIGTERM)
    assert ros_probe.wait_until(lambda: not process.alive(), 60.0), process.tail(30)
    assert process.process.returncode == 0
    stopped = re.findall(r'stopped (\w+) +exit code (\S+)', process.log())
    assert stopped == [('mode_manager', '0'), ('turnbuckles', '0'), ('valves', '0'),
                       ('pressure_regulator', '0'), ('vacuum_regulator', '0'), ('sim_rig', '0')]


def test_jamming_up_started_with_sigint_ignored_still_stops_on_sigint(
        tmp_path: Path, ros_probe: Any) -> None:
    """A script's background job starts with SIGINT ignored (POSIX shells do that without job
    control); ``kill -INT`` must still stop the bring-up and every node, as it does ros2 launch."""
    import os
    import signal

    import harness

    process = harness.start_executable(
        'jamming_control', 'jamming',
        ['up', '--sim', '--part', 'rig', '--config', str(ROOT / 'config/rig_sim.yaml'),
         '--run-dir', str(tmp_path / 'run'), '--log-dir', str(tmp_path / 'logs')],
        tmp_path / 'up_logs', name='jamming_up',
        prefix=['bash', '-c', 'trap "" INT; exec "$@"', 'ignore-sigint'])
    try:
        assert ros_probe.wait_until(lambda: 'up in ' in process.log() or not process.alive(),
                                    90.0), process.tail(30)
        os.kill(process.pid, signal.SIGINT)  # the bring-up only, as `kill -INT <pid>` does
        assert ros_probe.wait_until(lambda: not process.alive(), 60.0), process.tail(30)
    finally:
        process.stop()
    assert process.process.returncode == 0, process.tail(30)
    assert 'stopped (Ctrl-C)' in process.log()
    stopped = re.findall(r'stopped (\w+) +exit code (\S+)', process.log())
    assert stopped == [('turnbuckles', '0'), ('valves', '0'), ('pressure_regulator', '0'),
                       ('vacuum_regulator', '0'), ('sim_rig', '0')]
