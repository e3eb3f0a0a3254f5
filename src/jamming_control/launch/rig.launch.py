"""Bring up the grasper stack (or its simulation) with ``ros2 launch``.

    ros2 launch jamming_control rig.launch.py sim:=true
    ros2 launch jamming_control rig.launch.py sim:=false config:=/etc/jamming/rig.yaml record:=true

Arguments: ``sim`` (true: start the simulated rig first), ``config`` (rig description; default
``share/jamming_control/config/rig_sim.yaml`` or ``rig_real.yaml``), ``record`` (record every
topic to an MCAP bag), ``namespace``, ``use_sim_time``, ``bag_dir``.

Parameters of every node are generated from the rig description with the same code ``jamming
config params`` uses, so the launch and ``jamming up`` cannot disagree. The driver nodes are
lifecycle nodes: the launch configures each one once its process is up and activates it once
it is inactive. With ``sim:=true`` the drivers start when the simulator reports its devices.
"""

import os
import tempfile

import yaml
from ament_index_python.packages import get_package_share_directory
from jamming_control.bringup.params import (
    MODE_MANAGER_NODE,
    SIM_NODE,
    TURNBUCKLE_NODE,
    VALVE_NODE,
    node_parameters,
)
from jamming_sim.rig_description import load_rig_description
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessIO, OnProcessStart
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

#: The line sim_rig logs once every emulated device path exists.
SIM_READY = 'devices ready'


def _lifecycle(node):
    """A lifecycle driver plus the events that configure and then activate it."""
    configure = RegisterEventHandler(OnProcessStart(
        target_action=node,
        on_start=[EmitEvent(event=ChangeState(
            lifecycle_node_matcher=matches_action(node),
            transition_id=Transition.TRANSITION_CONFIGURE))]))
    activate = RegisterEventHandler(OnStateTransition(
        target_lifecycle_node=node, goal_state='inactive',
        entities=[EmitEvent(event=ChangeState(
            lifecycle_node_matcher=matches_action(node),
            transition_id=Transition.TRANSITION_ACTIVATE))]))
    return [configure, activate, node]


def _bring_up(context, *args, **kwargs):
    sim = LaunchConfiguration('sim').perform(context).lower() in ('true', '1', 'yes')
    config = LaunchConfiguration('config').perform(context)
    if not config:
        share = get_package_share_directory('jamming_control')
        config = os.path.join(share, 'config', 'rig_sim.yaml' if sim else 'rig_real.yaml')
    namespace = LaunchConfiguration('namespace').perform(context)
    use_sim_time = LaunchConfiguration('use_sim_time').perform(context).lower() == 'true'
    record = LaunchConfiguration('record').perform(context).lower() == 'true'
    bag_dir = LaunchConfiguration('bag_dir').perform(context)

    description = load_rig_description(config)
    parameters = node_parameters(description, config)
    handle, params_file = tempfile.mkstemp(prefix='jamming_params_', suffix='.yaml')
    with os.fdopen(handle, 'w') as stream:
        yaml.safe_dump(parameters, stream, sort_keys=False)
    common = [params_file, {'use_sim_time': use_sim_time}]

    drivers = []
    for name in description.regulators:
        drivers += _lifecycle(LifecycleNode(
            package='jamming_control', executable='regulator_node', name=name,
            namespace=namespace, parameters=common, output='screen'))
    drivers += _lifecycle(LifecycleNode(
        package='jamming_control', executable='valve_node', name=VALVE_NODE,
        namespace=namespace, parameters=common, output='screen'))
    drivers += _lifecycle(LifecycleNode(
        package='jamming_control', executable='turnbuckle_node', name=TURNBUCKLE_NODE,
        namespace=namespace, parameters=common, output='screen'))
    supervisor = Node(package='jamming_control', executable='mode_manager',
                      name=MODE_MANAGER_NODE, namespace=namespace, parameters=common,
                      output='screen')
    stack = [*drivers, supervisor]
    if record:
        recorder_params = {'autostart': True, 'all_topics': True}
        if bag_dir:
            recorder_params['output_root'] = bag_dir
        stack.append(Node(package='jamming_control', executable='recorder', name='recorder',
                          namespace=namespace, parameters=[recorder_params,
                                                           {'use_sim_time': use_sim_time}],
                          output='screen'))
    actions = [LogInfo(msg=f'rig description: {config}; parameters: {params_file}')]
    if not sim:
        return actions + stack
    simulator = Node(package='jamming_sim', executable='sim_rig', name=SIM_NODE,
                     namespace=namespace, parameters=common, output='screen')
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
        DeclareLaunchArgument('sim', default_value='true',
                              description='start the simulated rig instead of using hardware'),
        DeclareLaunchArgument('config', default_value='',
                              description='rig description YAML (default: the packaged one)'),
        DeclareLaunchArgument('record', default_value='false',
                              description='record every topic to an MCAP bag'),
        DeclareLaunchArgument('bag_dir', default_value='',
                              description='where recordings go (default: recorder parameter)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock (from the simulator or a replay)'),
        OpaqueFunction(function=_bring_up),
    ])
