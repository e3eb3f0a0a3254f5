"""Bring up the grasper stack (or its simulation) with ``ros2 launch``.

    ros2 launch jamming_control rig.launch.py sim:=true
    ros2 launch jamming_control rig.launch.py sim:=false config:=/etc/jamming/rig.yaml record:=true
    ros2 launch jamming_control rig.launch.py part:=rig        # on the rig computer
    ros2 launch jamming_control rig.launch.py part:=supervisor # on the workstation

Arguments: ``sim`` (true: start the simulated rig first), ``part`` (all, rig: simulator and
drivers, supervisor: mode manager and recorder), ``config`` (rig description; default
``share/jamming_control/config/rig_sim.yaml`` or ``rig_real.yaml``), ``record`` (record every
topic to an MCAP bag), ``namespace``, ``use_sim_time``, ``bag_dir``, ``view`` (also the
Foxglove bridge and the operator page, as ``jamming up --view``), ``calibration`` (a
``calibration.yaml`` of ``jamming characterize``, checked against the rig description and
handed to the mode manager, as ``jamming up --calibration``).

This file only maps :mod:`jamming_control.bringup.launch_plan` (tested there) onto launch
actions: which processes, in which order, their parameters (generated from the rig description
by the code ``jamming config params`` uses, written once into this launch's log directory), the
lifecycle plan (configure and activate each driver once; afterwards ``ros2 lifecycle set``
stands) and the shutdown timeouts (Ctrl-C stops the mode manager, then the drivers, which put
their devices into the safe state, then the simulator). With ``sim:=true`` the drivers start
when the simulator reports its devices.
"""

import os

from ament_index_python.packages import get_package_share_directory
from jamming_control.bringup import launch_plan
from jamming_control.bringup.params import node_parameters
from jamming_sim.rig_description import load_rig_description
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handler import EventHandler
from launch.event_handlers import OnProcessIO
from launch.events import matches_action
from launch.events.process import ProcessStarted
from launch.logging import launch_config
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.events.lifecycle import ChangeState, StateTransition
from lifecycle_msgs.msg import Transition

#: The line sim_rig logs once every emulated device path exists.
SIM_READY = 'devices ready'
ARGUMENTS = {
    'sim': ('true', 'start the simulated rig instead of using hardware'),
    'part': ('all', 'all, rig (simulator and drivers) or supervisor (mode manager, recorder)'),
    'config': ('', 'rig description YAML (default: the packaged one)'),
    'record': ('false', 'record every topic to an MCAP bag'),
    'bag_dir': ('', 'where recordings go (default: recorder parameter)'),
    'namespace': ('', 'namespace of every node'),
    'use_sim_time': ('false', 'follow /clock (from the simulator or a replay)'),
    'calibration': ('', 'calibration.yaml of jamming characterize for this rig (the mode '
                        'manager uses its time constants, leak baselines and mu)'),
}


def _change_state(node, transition_id):
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                       transition_id=transition_id))


def _lifecycle(node):
    """A lifecycle driver plus the handlers of its StartOnce plan (configure, activate once)."""
    plan = launch_plan.StartOnce()
    configure = RegisterEventHandler(EventHandler(
        matcher=lambda event: (isinstance(event, ProcessStarted) and event.action is node
                               and plan.on_process_start()),
        entities=[_change_state(node, Transition.TRANSITION_CONFIGURE)]))
    activate = RegisterEventHandler(EventHandler(
        matcher=lambda event: (isinstance(event, StateTransition) and event.action is node
                               and plan.on_transition(event.start_state, event.goal_state)),
        entities=[_change_state(node, Transition.TRANSITION_ACTIVATE)]))
    return [configure, activate, node]


def _bring_up(context, *args, **kwargs):
    args = launch_plan.parse_arguments(
        {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS})
    config = args.config or os.path.join(get_package_share_directory('jamming_control'),
                                         'config', launch_plan.default_config_name(args.sim))
    description = load_rig_description(config)
    params_file = str(launch_plan.parameter_file(launch_config.log_dir))
    node_params = launch_plan.with_calibration_parameter(
        launch_plan.for_part(node_parameters(description, config), args.part), description,
        args.calibration)
    launch_plan.write_parameter_file(launch_plan.launch_parameters(
        node_params, args, config, params_file), params_file)

    simulator, stack = None, []
    for spec in launch_plan.plan_processes(description, args):
        kind = LifecycleNode if spec.lifecycle else Node
        action = kind(package=spec.package, executable=spec.executable, name=spec.name,
                      namespace=args.namespace, parameters=[params_file], output='screen',
                      sigterm_timeout=str(spec.sigterm_timeout_s))
        if spec.role is launch_plan.Role.SIM:
            simulator = action
        else:
            stack += _lifecycle(action) if spec.lifecycle else [action]
    if LaunchConfiguration('view').perform(context).lower() in ('true', '1', 'yes'):
        stack += [Node(package='jamming_control', executable='foxglove_bridge',
                       name='foxglove_bridge', namespace=args.namespace, output='screen'),
                  Node(package='jamming_control', executable='jamming',
                       arguments=['view', '--no-bridge'], output='screen')]
    actions = [LogInfo(msg=f'part {args.part}: rig description {config}; parameters '
                           f'{params_file}')]
    if simulator is None:
        return actions + stack
    started = []

    def when_ready(event):
        if started or SIM_READY not in event.text.decode(errors='replace'):
            return None
        started.append(True)
        return stack

    ready = RegisterEventHandler(OnProcessIO(target_action=simulator, on_stdout=when_ready,
                                             on_stderr=when_ready))
    return [*actions, ready, simulator]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        DeclareLaunchArgument('view', default_value='false',
                              description='also start foxglove_bridge (ws://127.0.0.1:8765) '
                                          'and the operator page (http://127.0.0.1:8080/)'),
        OpaqueFunction(function=_bring_up),
    ])
