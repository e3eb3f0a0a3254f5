"""What ``rig.launch.py`` and ``jamming up`` start, in which order, and how they stop it.

The launch file stays a thin mapping of this plan onto ``launch_ros`` actions (``ros2 launch``
is not installable in CI; this module is tested instead):

- :func:`parse_arguments`: the launch arguments (``sim``, ``part``, ``config``, ``record``,
  ``bag_dir``, ``namespace``, ``use_sim_time``, ``calibration``) as typed values; a bad value
  is refused with the argument's name and what it accepts.
- :func:`with_calibration_parameter`: a ``calibration.yaml`` (``calibration:=FILE``, ``jamming
  up --calibration FILE``) checked against the rig description and handed to the mode manager
  as its read-only ``calibration`` parameter (absolute path).
- :func:`plan_processes`: the processes of one bring-up in start order (simulator, drivers,
  supervisor), filtered by ``part`` (``rig``: simulator and drivers; ``supervisor``: mode
  manager and recorder; ``all``).
- :func:`parameter_file`: the generated parameters written once into the launch's own log
  directory (``~/.ros/log/<launch>/jamming_params.yaml``), so nothing accumulates in the temp
  folder and the run's record says what parameters it used. Every parameter, ``use_sim_time``
  and the recorder's included, is in that file: launch_ros turns a ``dict`` parameter into a
  ``launch_params_*`` temp file it never removes, so the launch file passes none.
- :class:`StartOnce`: the lifecycle plan of one driver: configure once when its process has
  started, activate once when that first configure succeeded, and nothing afterwards, so a
  user's ``ros2 lifecycle set`` (deactivate, cleanup, configure again) stands.
- Shutdown order (:data:`SHUTDOWN_ORDER`): Ctrl-C of ``ros2 launch`` reaches every process at
  the same time (the terminal signals the process group; launch itself sends SIGINT with
  ``--noninteractive`` and SIGTERM after ``sigterm_timeout`` otherwise). The order comes from
  the nodes: a driver waits for the supervisor's heartbeat publishers to go (up to
  ``SUPERVISOR_EXIT_WAIT_S`` of ``nodes.driver_base``) before it takes its device to the safe
  state, and the simulator keeps its devices until no driver holds a port (``shutdown_wait_s``).
  :attr:`ProcessSpec.sigterm_timeout_s` gives each process enough time for that sequence before
  launch escalates.

Pure: no ROS or launch import.
"""

from __future__ import annotations

import enum
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from jamming_sim.rig_description import RigDescription

from jamming_control.bringup.params import (
    MODE_MANAGER_NODE,
    SIM_NODE,
    TURNBUCKLE_NODE,
    VALVE_NODE,
)
from jamming_control.errors import ConfigError

PARTS = ('all', 'rig', 'supervisor')
RECORDER_NODE = 'recorder'
PARAMETER_FILE = 'jamming_params.yaml'
#: The simulator waits this long for the drivers to close its ports after a stop signal, s.
SIM_SHUTDOWN_WAIT_S = 8.0

_TRUE = ('true', '1', 'yes', 'on')
_FALSE = ('false', '0', 'no', 'off', '')


class Role(enum.Enum):
    """Which layer a process is; also its place in the shutdown order."""

    SUPERVISOR = 'supervisor'
    DRIVER = 'driver'
    SIM = 'sim'


#: Who stops first when everything is signalled at once (each waits for the one before it).
SHUTDOWN_ORDER = (Role.SUPERVISOR, Role.DRIVER, Role.SIM)


@dataclass(frozen=True)
class Arguments:
    """The launch arguments, typed (see :func:`parse_arguments`)."""

    sim: bool = True
    part: str = 'all'
    config: str = ''
    record: bool = False
    bag_dir: str = ''
    namespace: str = ''
    use_sim_time: bool = False
    calibration: str = ''


@dataclass(frozen=True)
class ProcessSpec:
    """One process of the bring-up: what ``launch_ros`` ``Node``/``LifecycleNode`` gets."""

    package: str
    executable: str
    name: str
    role: Role
    lifecycle: bool
    #: Seconds launch waits after SIGINT before it sends SIGTERM (its ``sigterm_timeout``).
    sigterm_timeout_s: float


def parse_bool(name: str, text: str) -> bool:
    """``true``/``false`` (also 1/0, yes/no, on/off; any case). :raises ConfigError: other."""
    value = text.strip().lower()
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    raise ConfigError(f"launch argument '{name}' must be true or false, got '{text}'")


def parse_arguments(values: Mapping[str, str]) -> Arguments:
    """Typed launch arguments from their text values (missing ones take their defaults).

    :raises ConfigError: a boolean that is not one, an unknown ``part``, an unknown argument.
    """
    known = {'sim', 'part', 'config', 'record', 'bag_dir', 'namespace', 'use_sim_time',
             'calibration'}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown launch argument(s) {', '.join(unknown)}; expected "
                          f"{', '.join(sorted(known))}")
    part = values.get('part', 'all').strip().lower() or 'all'
    if part not in PARTS:
        raise ConfigError(f"launch argument 'part' must be one of {', '.join(PARTS)}, got "
                          f"'{values['part']}'")
    return Arguments(
        sim=parse_bool('sim', values.get('sim', 'true')), part=part,
        config=values.get('config', ''), record=parse_bool('record', values.get('record', '')),
        bag_dir=values.get('bag_dir', ''), namespace=values.get('namespace', ''),
        use_sim_time=parse_bool('use_sim_time', values.get('use_sim_time', '')),
        calibration=values.get('calibration', '').strip())


def default_config_name(sim: bool) -> str:
    """The packaged rig description ``config/<name>`` for ``sim``."""
    return 'rig_sim.yaml' if sim else 'rig_real.yaml'


def plan_processes(description: RigDescription, args: Arguments) -> list[ProcessSpec]:
    """The processes to start, in start order: simulator, drivers, mode manager, recorder.

    ``part`` keeps the rig side (the simulator with ``sim``, every driver) or the supervisor
    side (the mode manager, the recorder with ``record``) or both.
    :raises ConfigError: ``sim`` with a description that has no sim section.
    """
    if args.sim and description.sim is None and args.part != 'supervisor':
        raise ConfigError(f'{description.source}: sim:=true needs a rig description with a sim '
                          'section')
    rig = args.part in ('all', 'rig')
    supervisor = args.part in ('all', 'supervisor')
    specs: list[ProcessSpec] = []
    if rig and args.sim:
        specs.append(ProcessSpec('jamming_sim', 'sim_rig', SIM_NODE, Role.SIM, False,
                                 SIM_SHUTDOWN_WAIT_S + 5.0))
    if rig:
        specs += [ProcessSpec('jamming_control', 'regulator_node', name, Role.DRIVER, True, 8.0)
                  for name in description.regulators]
        specs.append(ProcessSpec('jamming_control', 'valve_node', VALVE_NODE, Role.DRIVER,
                                 True, 8.0))
        specs.append(ProcessSpec('jamming_control', 'turnbuckle_node', TURNBUCKLE_NODE,
                                 Role.DRIVER, True, 8.0))
    if supervisor:
        specs.append(ProcessSpec('jamming_control', 'mode_manager', MODE_MANAGER_NODE,
                                 Role.SUPERVISOR, False, 5.0))
        if args.record:
            specs.append(ProcessSpec('jamming_control', 'recorder', RECORDER_NODE,
                                     Role.SUPERVISOR, False, 5.0))
    return specs


def launch_parameters(node_params: Mapping[str, Any], args: Arguments,
                      rig_description_path: str,
                      parameter_file_path: str) -> dict[str, Any]:
    """``node_params`` (from :func:`~.params.node_parameters`) plus what the launch adds.

    Every node gets ``use_sim_time``; the recorder (with ``record``) records every topic from
    the start into ``bag_dir`` and stores the rig description and this parameter file with
    the bag. (The mode manager's ``calibration`` comes from :func:`with_calibration_parameter`
    on ``node_params``.)
    """
    out: dict[str, Any] = {}
    for node, section in node_params.items():
        params = dict(section['ros__parameters'])
        params['use_sim_time'] = args.use_sim_time
        out[node] = {'ros__parameters': params}
    if args.record:
        recorder: dict[str, Any] = {
            'autostart': True, 'all_topics': True, 'use_sim_time': args.use_sim_time,
            'rig_description': os.path.abspath(rig_description_path),
            'parameter_files': [parameter_file_path]}
        if args.bag_dir:
            recorder['output_root'] = os.path.abspath(args.bag_dir)
        out[RECORDER_NODE] = {'ros__parameters': recorder}
    return out


#: The simulator's ground truth and finger shapes per second when the rig part runs alone
#: (``part: rig``: the supervisor is on another computer). At its one-host 20 Hz the two
#: ``/sim/*`` topics are about 180 kB/s, 82 % of the rig's traffic, more than a 1 Mbit/s link
#: carries; at 2 Hz they are about 18 kB/s and the whole rig about 0.46 Mbit/s. The stack
#: never reads them (its model view is its own); the demo's paper checks take one per step.
SPLIT_SIM_PUBLISH_RATE_HZ = 2.0


def for_part(node_params: Mapping[str, Any], part: str) -> dict[str, Any]:
    """``node_params`` as the ``part`` being brought up needs them (a copy).

    ``rig`` (the supervisor runs elsewhere, over a network): the simulator publishes its
    ground truth at :data:`SPLIT_SIM_PUBLISH_RATE_HZ`. ``all`` and ``supervisor``: unchanged.
    :raises ConfigError: an unknown ``part``.
    """
    if part not in PARTS:
        raise ConfigError(f"part must be one of {', '.join(PARTS)}, got '{part}'")
    out = {node: {'ros__parameters': dict(section['ros__parameters'])}
           for node, section in node_params.items()}
    if part == 'rig' and SIM_NODE in out:
        out[SIM_NODE]['ros__parameters']['publish_rate_hz'] = SPLIT_SIM_PUBLISH_RATE_HZ
    return out


def with_calibration_parameter(node_params: Mapping[str, Any], description: RigDescription,
                               calibration: str) -> dict[str, Any]:
    """``node_params`` with the mode manager's ``calibration`` parameter (absolute path).

    An empty ``calibration`` leaves the parameters as they are (nominal values).
    :raises ConfigError: the file cannot be read or is not a valid calibration of
        ``description`` (another rig's, unknown names, values out of range), naming the key.
    """
    out = {node: {'ros__parameters': dict(section['ros__parameters'])}
           for node, section in node_params.items()}
    if not calibration:
        return out
    # Imported here: the calibration pulls in the model library, a bring-up without one not.
    from jamming_control.characterize.calibration import load_calibration  # noqa: PLC0415
    from jamming_control.characterize.errors import CalibrationError  # noqa: PLC0415

    try:
        load_calibration(calibration, description)
    except CalibrationError as error:
        raise ConfigError(f'calibration: {error}') from None  # CalibrationError is one too
    section = out.setdefault(MODE_MANAGER_NODE, {'ros__parameters': {}})
    section['ros__parameters']['calibration'] = os.path.abspath(calibration)
    return out


def parameter_file(directory: str | Path) -> Path:
    """Where one launch's parameter file goes: ``directory/jamming_params.yaml``."""
    return Path(directory) / PARAMETER_FILE


def write_parameter_file(parameters: Mapping[str, Any], path: Path) -> Path:
    """Write ``parameters`` as a ROS parameter file at ``path`` (its folder must exist)."""
    with open(path, 'w') as stream:
        yaml.safe_dump(dict(parameters), stream, sort_keys=False)
    return path


class StartOnce:
    """The launch's lifecycle plan for one driver: configure once, activate once, then hands off.

    :meth:`on_process_start` is true once (send configure). :meth:`on_transition` gets every
    transition event of the node (launch_ros ``StateTransition`` labels, e.g. ``'configuring'``
    -> ``'inactive'``); it is true once, for the end of the first configure when it succeeded
    (send activate). From the end of that first configure on, successful or not, it is false:
    a user's ``ros2 lifecycle set`` (deactivate, cleanup, configure again) is never undone.
    Not thread-safe (launch calls it from its event loop).
    """

    def __init__(self) -> None:
        self._configure_sent = False
        self._settled = False

    def on_process_start(self) -> bool:
        if self._configure_sent:
            return False
        self._configure_sent = True
        return True

    def on_transition(self, start_state: str, goal_state: str) -> bool:
        if self._settled or not self._configure_sent or start_state != 'configuring':
            return False
        self._settled = True
        return goal_state == 'inactive'

    @property
    def settled(self) -> bool:
        """Whether the launch has handed the node's lifecycle over to the user."""
        return self._settled
