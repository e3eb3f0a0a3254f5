"""``jamming up``: the bring-up of ``rig.launch.py`` without ``ros2 launch``.

From the same rig description, the same generated parameters and the same process plan as the
launch file (:mod:`jamming_control.bringup.launch_plan`): say which DDS discovery the nodes will
use and on which interfaces, start the simulated rig (``--sim``) and wait for its device paths,
start every driver node as its own process exactly as ``ros2 run`` would, drive each through
configure and activate with the standard lifecycle services, start the mode manager (and the
recorder), show which nodes are up, then wait. ``--calibration FILE`` (checked against the rig
description first) is handed to the mode manager as its read-only ``calibration`` parameter.
``--part rig`` starts only the simulator and the drivers (the rig computer), ``--part
supervisor`` only the mode manager, the recorder and the view (the workstation). Ctrl-C (or
``--exit-after``) stops everything in reverse order with SIGINT so every driver puts its device
into the safe state. A node that does not come up ends the bring-up with its name and the last
lines of its log.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import yaml
from jamming_sim.errors import RigConfigError
from jamming_sim.rig_description import RigDescription, load_rig_description, parse_rig_description

from jamming_control.bringup import discovery, launch_plan, processes
from jamming_control.bringup.params import node_parameters
from jamming_control.errors import ConfigError, JammingControlError

EXIT_OK, EXIT_FAILED = 0, 1


class BringUpError(JammingControlError):
    """A node did not come up; the message names it and quotes its log."""


def _default_config(sim: bool) -> str:
    name = 'rig_sim.yaml' if sim else 'rig_real.yaml'
    local = Path('config') / name
    if local.is_file():
        return str(local)
    share = processes.package_prefix('jamming_control') / 'share/jamming_control/config' / name
    return str(share)


def prepare(args: argparse.Namespace, work: Path) -> tuple[RigDescription, str, Path]:
    """Load the rig description (with a run_dir override) and write the parameter file."""
    config = str(args.config or _default_config(args.sim))  # --config is a Path
    rig_path = config
    if args.sim and args.run_dir:
        with open(config) as stream:
            data = yaml.safe_load(stream)
        data['run_dir'] = os.path.abspath(args.run_dir)
        rig_path = str(work / Path(config).name)
        with open(rig_path, 'w') as stream:
            yaml.safe_dump(data, stream, sort_keys=False)
        description = parse_rig_description(data, rig_path)
    else:
        description = load_rig_description(config)
    if args.sim and description.sim is None:
        raise ConfigError(f'{config}: --sim needs a rig description with a sim section')
    parameters = launch_plan.with_calibration_parameter(
        launch_plan.for_part(node_parameters(description, rig_path),
                             getattr(args, 'part', 'all') or 'all'),
        description, getattr(args, 'calibration', None) or '')
    params_path = work / 'params.yaml'
    with open(params_path, 'w') as stream:
        yaml.safe_dump(parameters, stream, sort_keys=False)
    return description, rig_path, params_path


class BringUp:
    """The processes of one bring-up; :meth:`stop` is idempotent."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.started: list[processes.ManagedProcess] = []

    def start(self, package: str, executable: str, name: str, params: Path,
              extra: list[str] | None = None) -> processes.ManagedProcess:
        args = ['--ros-args', '-r', f'__node:={name}', '--params-file', str(params),
                *(extra or [])]
        process = processes.start(package, executable, args, self.log_dir, name=name)
        self.started.append(process)
        print(f'  started {name:<20} pid {process.pid:<7} log {process.log_path}', flush=True)
        return process

    def check_alive(self) -> None:
        for process in self.started:
            if not process.alive():
                raise BringUpError(f'node {process.name} exited with code '
                                   f'{process.process.returncode}; last log lines:\n'
                                   f'{process.tail()}')

    def stop(self) -> None:
        """Stop every node in reverse start order, uninterruptible.

        Neither a second Ctrl-C nor a SIGTERM (a supervisor's, ``timeout``'s) interrupts this
        and leaves nodes running.
        """
        previous = {sig: signal.signal(sig, signal.SIG_IGN)
                    for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._stop_all()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _stop_all(self) -> None:
        for process in reversed(self.started):
            if process.alive():
                code = process.stop()
                # A closed stdout (`jamming up | head`) must not leave the rest running.
                with contextlib.suppress(BrokenPipeError, ValueError):
                    print(f'  stopped {process.name:<20} exit code {code}', flush=True)
        self.started.clear()


def _wait_for_paths(bring: BringUp, paths: list[str], process: processes.ManagedProcess,
                    timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not all(os.path.exists(p) for p in paths):
        bring.check_alive()
        if time.monotonic() > deadline:
            missing = [p for p in paths if not os.path.exists(p)]
            raise BringUpError(f'node {process.name} did not create {", ".join(missing)} within '
                               f'{timeout:.0f} s; last log lines:\n{process.tail()}')
        time.sleep(0.1)


def _activate(ros: Any, bring: BringUp, process: processes.ManagedProcess,
              timeout: float) -> None:
    """Configure then activate a lifecycle node; idempotent against lost service replies.

    Before each transition the node's state is read (``get_state``): a transition whose reply
    was lost on a loaded machine is not sent twice.
    """
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    steps = ((Transition.TRANSITION_CONFIGURE, 'configure', State.PRIMARY_STATE_INACTIVE),
             (Transition.TRANSITION_ACTIVATE, 'activate', State.PRIMARY_STATE_ACTIVE))
    deadline = time.monotonic() + timeout
    for transition, label, target in steps:
        while True:
            bring.check_alive()
            if time.monotonic() > deadline:
                raise BringUpError(f'node {process.name} did not {label} within {timeout:.0f} s; '
                                   f'last log lines:\n{process.tail()}')
            try:
                state = ros.call(GetState, f'/{process.name}/get_state', GetState.Request(),
                                 timeout=5.0).current_state.id
                if state == target or (target == State.PRIMARY_STATE_INACTIVE
                                       and state == State.PRIMARY_STATE_ACTIVE):
                    break
                response = ros.call(ChangeState, f'/{process.name}/change_state',
                                    ChangeState.Request(transition=Transition(id=transition)),
                                    timeout=10.0)
            except JammingControlError:
                continue  # not up yet, or the reply was lost: read the state again
            if not response.success:
                raise BringUpError(f'node {process.name} refused to {label}; last log lines:\n'
                                   f'{process.tail()}')
    print(f'  active  {process.name}', flush=True)


def _wait_for_mode(ros: Any, bring: BringUp, timeout: float) -> str:
    """Wait until grasper_state leaves STARTING; return the mode name (one subscription)."""
    from jamming_control.nodes.driver_base import LATCHED_QOS
    from jamming_interfaces.msg import GrasperState

    latest: list[Any] = []
    arrived = threading.Event()

    def store(msg: Any) -> None:
        latest[:] = [msg]
        if msg.mode != GrasperState.MODE_STARTING:
            arrived.set()

    subscription = ros.node.create_subscription(GrasperState, 'grasper_state', store,
                                                LATCHED_QOS)
    try:
        deadline = time.monotonic() + timeout
        while not arrived.wait(0.2) and time.monotonic() < deadline:
            bring.check_alive()
    finally:
        ros.node.destroy_subscription(subscription)
    return str(latest[0].mode_name) if latest else 'no grasper_state'



class Session:
    """A brought-up stack as a context manager: ``with Session(args) as s: ...``.

    Entering starts and activates every node (raising BringUpError, ConfigError or
    RigConfigError with the failing node's name and log); leaving stops them all.
    """

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.log_dir = Path(args.log_dir) / time.strftime('%Y%m%d-%H%M%S')
        self.bring = BringUp(self.log_dir)
        self.description: RigDescription | None = None
        self.mode = ''
        self.seconds = 0.0

    def __enter__(self) -> Session:
        try:
            self._start()
        except BaseException:
            self.bring.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.bring.stop()

    def _start(self) -> None:
        from jamming_control.cli.ros_client import RosClient

        args, bring = self.args, self.bring
        part = getattr(args, 'part', 'all') or 'all'
        self.log_dir.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix='jamming_up_', dir=self.log_dir))
        description, rig_path, params = prepare(args, work)
        self.description = description
        plan = launch_plan.plan_processes(description, launch_plan.Arguments(
            sim=bool(args.sim), part=part, record=bool(args.record)))
        print(f"bringing up rig '{description.name}' from {rig_path}, part {part} (logs in "
              f'{self.log_dir})', flush=True)
        print(discovery.describe(os.environ, discovery.interfaces(), part).text(), flush=True)
        t0 = time.monotonic()
        drivers: list[processes.ManagedProcess] = []
        for spec in plan:
            if spec.role is launch_plan.Role.SIM:
                sim = bring.start(spec.package, spec.executable, spec.name, params)
                ports = [r.port for r in description.regulators.values()]
                ports += [description.valve_board.port]
                if description.can.interface == 'slcan':
                    ports.append(description.can.channel)
                _wait_for_paths(bring, ports, sim, 30.0)
            elif spec.role is launch_plan.Role.DRIVER:
                drivers.append(bring.start(spec.package, spec.executable, spec.name, params))
        supervisors = [s for s in plan if s.role is launch_plan.Role.SUPERVISOR]
        with RosClient('jamming_up') as ros:
            for process in drivers:
                _activate(ros, bring, process, 30.0)
            for spec in supervisors:
                extra = [] if spec.name != launch_plan.RECORDER_NODE else [
                    '-p', 'autostart:=true', '-p', 'all_topics:=true',
                    '-p', f'output_root:={os.path.abspath(args.bag_dir)}',
                    '-p', f'rig_description:={os.path.abspath(rig_path)}',
                    '-p', f'parameter_files:=[{params}]']
                bring.start(spec.package, spec.executable, spec.name, params, extra)
            if supervisors and getattr(args, 'view', False):  # Foxglove bridge, operator page
                from jamming_control.cli.view import start_with_bring_up
                start_with_bring_up(bring, params)
            if supervisors:
                self.mode = _wait_for_mode(ros, bring, 30.0)
        self.seconds = time.monotonic() - t0
        state = f'mode {self.mode}' if supervisors else 'drivers active'
        print(f'up in {self.seconds:.1f} s: {len(bring.started)} nodes, {state}.', flush=True)


def bring_up(args: argparse.Namespace) -> int:
    """Entry point of ``jamming up``: bring the stack up, wait, stop it; return the exit code."""
    def terminate(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt  # SIGTERM stops the bring-up as cleanly as Ctrl-C

    signal.signal(signal.SIGTERM, terminate)
    # Ctrl-C and `kill -INT` stop it even when it was started with SIGINT ignored (a script's
    # background job is: POSIX shells without job control ignore SIGINT for `cmd &`), as they
    # stop ros2 launch; otherwise that stack could only be stopped by SIGTERM.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with Session(args) as session:
            print('Ctrl-C stops everything.', flush=True)
            deadline = time.monotonic() + args.exit_after if args.exit_after > 0 else None
            while deadline is None or time.monotonic() < deadline:
                session.bring.check_alive()
                time.sleep(0.2)
        return EXIT_OK
    except KeyboardInterrupt:
        print('\nstopped (Ctrl-C)', flush=True)
        return EXIT_OK
    except (BringUpError, ConfigError, RigConfigError) as error:
        print(f'bring-up failed: {error}', file=sys.stderr, flush=True)
        return EXIT_FAILED
