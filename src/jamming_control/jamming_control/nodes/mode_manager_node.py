"""``mode_manager``: sequences the grasper's behaviours through the driver nodes' interfaces.

The logic is pure and lives in :mod:`jamming_control.modes` (the table-driven
:class:`~jamming_control.modes.machine.ModeMachine`, the step-wise behaviour sequencers and the
fault monitor). This node only turns ROS into events and observations, and commands into ROS:

- actions ``jam`` (Jam), ``shape_lock`` (ShapeLock), ``grasp`` (Grasp), ``release`` (Release),
  ``set_stiffness`` (SetStiffness): every goal is accepted and then either runs or is aborted at
  once with the reason in its result (so the client learns why); cancel stops motion and leaves
  HOLD; Release preempts anything;
- services ``reset`` and ``estop`` (std_srvs/Trigger), ``set_line_pressure`` (SetLinePressure by
  line name) and ``set_line_valve`` (SetValveState): direct commands through the machine's
  guards (refused while a behaviour runs, in ESTOP, and when they would drop a held line),
  answered with the device's read-back; ``estop`` answers device by device what was confirmed
  by read-back (:mod:`.mode_manager_safety`), ``reset`` after an e-stop clears the drives'
  e-stop latch (``<turnbuckles>/clear_errors``) before it asks the machine;
- STARTING means not ready: goals and commands sent before every driver was discovered wait
  (feedback "waiting for the drivers (seen: ...)") up to ``discovery_timeout_s``, then run or
  are refused with that text; the discovery time is logged and on ``/diagnostics``;
- ``grasper_state`` (GrasperState, latched, at ``state_rate_hz`` and on every change),
  ``/diagnostics``, and the supervisor heartbeat ``jamming/heartbeat`` the drivers' watchdogs
  watch. The heartbeat is sent from the control loop itself, so a stuck loop trips them.

Observations: :mod:`.mode_manager_topics`; commands out: :mod:`.mode_manager_commands`;
reports: :mod:`.mode_manager_state` (the model's view from :mod:`jamming_control.modes.
finger_view`); actions and services: :mod:`.mode_manager_goals`. Parameters are declared with
descriptors (ranges, read-only: none can change at run time), so ROS refuses bad values.

Threading: a SingleThreadedExecutor runs the connection subscriptions, actions and services
(the data topics are taken by the loop itself each tick: :mod:`.mode_manager_topics`); the control
loop (``control_rate_hz``) runs on a thread of its own and owns the machine and the sequencer;
action and service callbacks are coroutines that hand requests to it under a lock and
``await`` its answer (:mod:`.awaiting`), so a waiting goal or call holds no thread and the
executor takes every message in one thread (a MultiThreadedExecutor cost this node twice its
rclpy floor in wait-set rebuilds and worker hand-offs: ``docs/performance.md``). The loop is
not an executor timer, so a slow callback cannot delay a tick, and the heartbeat it sends
stops when the loop does.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from jamming_sim.errors import JammingSimError
from jamming_sim.rig_description import RigDescription, load_rig_description
from rclpy.action import ActionServer, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from jamming_control.errors import JammingControlError
from jamming_control.modes import behaviours as bh
from jamming_control.modes.behaviours._text import _describe
from jamming_control.modes.finger_view import FingerPredictor
from jamming_control.modes.machine import (
    Accepted,
    Action,
    Event,
    GuardContext,
    Mode,
    ModeMachine,
    Rejected,
    waiting_for_drivers,
)
from jamming_control.modes.observation import (
    Command,
    Link,
    Observation,
)
from jamming_control.modes.periodic import Periodic
from jamming_control.nodes.driver_base import LATCHED_QOS, run_node
from jamming_control.nodes.mode_manager_calibration import (
    leak_diagnostics,
    regulator_readings,
    setup_calibration,
)
from jamming_control.nodes.mode_manager_commands import CommandSender
from jamming_control.nodes.mode_manager_goals import GoalServers, Request
from jamming_control.nodes.mode_manager_safety import SafeReport
from jamming_control.nodes.mode_manager_state import grasper_state, mode_diagnostics, snapshot
from jamming_control.nodes.mode_manager_topics import DriverTopics
from jamming_control.nodes.params import Params
from jamming_interfaces.action import Grasp, Jam, Release, SetStiffness, ShapeLock
from jamming_interfaces.msg import GrasperState
from jamming_interfaces.srv import SetLinePressure, SetValveState


class ModeManagerNode(GoalServers, Node):
    """The supervisor node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('mode_manager')
        params = Params(self)
        path = params.string('rig_description', '', 'rig description YAML (config/rig_sim.yaml, '
                             '...); read at start only')
        if not path:
            raise JammingControlError("parameter 'rig_description' is empty: give the rig "
                                      'description YAML (config/rig_sim.yaml, ...)')
        try:
            self.rig: RigDescription = load_rig_description(path)
        except JammingSimError as error:
            raise JammingControlError(str(error)) from error
        # Read-only `calibration` (+ leak_* settings) parameters; a CalibratedRig when given.
        self.rig, leak_settings = setup_calibration(self, params, self.rig)
        self.heartbeat_period = 1.0 / params.floating(
            'heartbeat_rate_hz', 10.0, 'supervisor heartbeat the drivers watch, Hz', 1.0, 100.0)
        self.state_period = 1.0 / params.floating(
            'state_rate_hz', 10.0, 'grasper_state publication rate (plus every mode change), Hz',
            0.1, 100.0)
        control_period = 1.0 / params.floating(
            'control_rate_hz', 50.0, 'control loop rate: observations, sequencers, commands, Hz',
            1.0, 500.0)
        self.feedback_period = 1.0 / params.floating(
            'feedback_rate_hz', 5.0, 'action feedback rate (plus every phase change), Hz',
            0.1, 100.0)
        self.discovery_timeout_s = params.floating(
            'discovery_timeout_s', 30.0, 'how long a goal or command sent in STARTING waits for '
            'the drivers to be discovered before it is refused, s', 0.0, 600.0)
        valves = params.string('valve_node', 'valves', 'name of the valve driver node')
        turnbuckles = params.string('turnbuckle_node', 'turnbuckles',
                                    'name of the turnbuckle driver node')

        # Re-entrant: a service future that is already done runs its callback inside _pump.
        self.lock = threading.RLock()
        self.machine = ModeMachine(Mode.STARTING)
        self.monitor = bh.FaultMonitor(self.rig, leak_settings)
        self.predictor = FingerPredictor(self.rig)  # the model in the loop (not /sim/*)
        self.requests: deque[Request] = deque()
        self.goal_requests: dict[bytes, Request] = {}
        self.running: Request | None = None
        self.holds: dict[str, float] = {}
        self.phase = ''
        self.disconnected = False
        self.last_obs: Observation | None = None
        self.heartbeat_schedule = Periodic(self.heartbeat_period)
        self.state_schedule = Periodic(self.state_period)
        self.last_published_mode: Mode | None = None
        self._wake = threading.Event()
        self.sender = CommandSender(self, self.rig, self.lock, valves, turnbuckles, self._failed)
        services: dict[str, list[Any]] = {
            r: [self.sender.pressure_clients[r]] for r in self.rig.regulators}
        services[valves] = [self.sender.valve_client]
        services[turnbuckles] = [self.sender.estop_client, self.sender.clear_client]
        # The data topics are taken by the control loop from a node no executor spins (see
        # mode_manager_topics): they never wake the executor.
        self._taker = Node(f'{self.get_name()}_taker', namespace=self.get_namespace(),
                           context=self.context, use_global_arguments=False,
                           start_parameter_services=False, enable_rosout=False)
        self.topics = DriverTopics(self, self.rig, valves, turnbuckles, self._wake.set, services,
                                   taker=self._taker,
                                   commanded={turnbuckles: [self.sender.cable_pub]})
        self.valve_node, self.turnbuckle_node = valves, turnbuckles
        self.discovery_s: float | None = None
        self.reports: list[SafeReport] = []  # safe-state reports still collecting read-backs
        self.fault_report = ''  # the latched fault's safe-state report, kept until reset

        self.state_pub = self.create_publisher(GrasperState, 'grasper_state', LATCHED_QOS)
        self.heartbeat_pub = self.create_publisher(Header, 'jamming/heartbeat', 10)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

        goals = ReentrantCallbackGroup()  # coroutine callbacks: many goals and calls at once
        for action_type, name, handler in (
                (Jam, 'jam', self._execute_jam), (ShapeLock, 'shape_lock', self._execute_lock),
                (Grasp, 'grasp', self._execute_grasp), (Release, 'release', self._execute_release),
                (SetStiffness, 'set_stiffness', self._execute_stiffness)):
            ActionServer(self, action_type, name, execute_callback=handler,
                         goal_callback=lambda _goal: GoalResponse.ACCEPT,
                         cancel_callback=self._on_cancel,
                         callback_group=goals)
        self.create_service(Trigger, 'reset', self._on_reset, callback_group=goals)
        self.create_service(Trigger, 'estop', self._on_estop, callback_group=goals)
        self.create_service(SetLinePressure, 'set_line_pressure', self._on_set_pressure,
                            callback_group=goals)
        self.create_service(SetValveState, 'set_line_valve', self._on_set_valve,
                            callback_group=goals)
        self.get_logger().info(f"rig '{self.rig.name}' from {path}; mode STARTING: waiting for "
                               'the drivers')
        self._stop_loop = threading.Event()
        # self._wake is set to run a tick now instead of at the next period: a new goal or
        # request, or a driver's connection report (a lost device goes safe without waiting).
        self._loop = threading.Thread(target=self._control_loop, args=(control_period,),
                                      name='mode-manager-control', daemon=True)
        self._loop.start()

    def _control_loop(self, period: float) -> None:
        """Run :meth:`_tick` every ``period`` s (steady clock) until :meth:`destroy_node`.

        Its own thread (see the module docstring): not an executor timer, so no callback can
        delay a tick (with the MultiThreadedExecutor of before, a timer starved once as many
        goals waited as the executor had threads). An error in a tick ends the loop, logged
        with its traceback: the heartbeat stops and the drivers' watchdogs take the rig to its
        safe state.
        """
        due = time.monotonic()
        while not self._stop_loop.is_set():
            self._wake.clear()
            try:
                self._tick()
            except Exception:
                if not self.context.ok():
                    return  # shutting down: the publishers are gone
                self.get_logger().fatal(f'control loop stopped: {traceback.format_exc()}')
                raise
            now = time.monotonic()
            if now >= due:  # a scheduled tick (a woken one keeps the schedule)
                due += period
                if due < now - period:  # fell behind on a loaded machine: do not burst
                    due = now
            self._wake.wait(max(due - now, 0.0))

    def destroy_node(self) -> None:
        """Stop the control loop (waits up to 2 s for its tick), then destroy the node."""
        self._stop_loop.set()
        self._wake.set()
        if self._loop.is_alive() and self._loop is not threading.current_thread():
            self._loop.join(timeout=2.0)
        self._taker.destroy_node()
        super().destroy_node()

    # ================================================================ control loop
    def _tick(self) -> None:
        now = time.monotonic()
        obs = self.topics.observe(now)
        self.last_obs = obs
        with self.lock:
            self.sender.expire(now)
            self._check_discovery(obs, now)
            self._check_reports(now)
            self._check_links(obs)
            self._check_faults(obs)
            self._take_requests(obs)
            self._step(obs)
        if self.heartbeat_schedule.due(now):
            self.heartbeat_pub.publish(Header(stamp=self.get_clock().now().to_msg(),
                                              frame_id=self.get_name()))
        if self.state_schedule.due(now) or self.machine.mode is not self.last_published_mode:
            self._publish_state(obs)

    def _ctx(self, obs: Observation, fingers: tuple[str, ...] = (),
             command: Command | None = None) -> GuardContext:
        return GuardContext(self.rig, obs, fingers, command, dict(self.holds))

    def _check_discovery(self, obs: Observation, now: float) -> None:
        if self.discovery_s is not None or obs.undiscovered:
            return
        self.discovery_s = now - self.topics.started_at
        each = ', '.join(f'{d} {t - self.topics.started_at:.2f} s'
                         for d, t in self.topics.discovered_at.items())
        self.get_logger().info(f'drivers discovered after {self.discovery_s:.2f} s ({each})')

    def _check_reports(self, now: float) -> None:
        cables = self.topics.cable_state
        for report in list(self.reports):
            report.check(now, cables)
            if report.done.is_set():
                self.reports.remove(report)
                if report.success:
                    self.get_logger().info(f'{report.label}: {report.text()}')
                else:
                    self.get_logger().error(f'{report.label}: {report.text()}')
                if report.label == 'safe state' and self.machine.mode is Mode.FAULT:
                    self.fault_report = report.text()

    def _start_report(self, label: str, commands: tuple[Command, ...], obs: Observation,
                      estop: bool = False) -> SafeReport:
        client = self.sender.estop_client
        service = client.srv_name.lstrip('/') if estop else ''
        report = SafeReport(label, self.rig, commands, time.monotonic(), obs, service)
        self.reports.append(report)
        self._execute(commands, None, report.on_result)
        if estop:
            if not client.service_is_ready():
                report.on_trigger(service, False, f'{service} is not available')
            else:
                def answered(future: Any) -> None:
                    with self.lock:
                        answer = future.result() if future.exception() is None else None
                        if answer is None:
                            report.on_trigger(service, False, f'failed: {future.exception()}')
                        else:
                            report.on_trigger(service, bool(answer.success), answer.message)

                client.call_async(Trigger.Request()).add_done_callback(answered)
        return report

    def _waiting(self, request: Request, obs: Observation, now: float) -> bool:
        """Whether ``request`` keeps waiting for the drivers' discovery (issue: STARTING)."""
        if (self.machine.mode is not Mode.STARTING or not obs.undiscovered
                or request.event in (Event.ESTOP, Event.RESET, Event.CANCEL)):
            return False
        if request.cancel:
            request.rejected = (f'cancelled while {waiting_for_drivers(obs)}: nothing was sent '
                                'to the rig')
            request.done.set()
            return True
        if now - request.created >= self.discovery_timeout_s:
            request.rejected = (f'the mode manager is {waiting_for_drivers(obs)} after the '
                                f'{self.discovery_timeout_s:.1f} s discovery timeout: start the '
                                'missing driver nodes, then send it again')
            request.done.set()
            return True
        if request.feedback is not None and now - request.last_feedback >= self.feedback_period:
            request.last_feedback = now
            request.feedback('waiting', now - request.created, waiting_for_drivers(obs))
        return True

    def _check_links(self, obs: Observation) -> None:
        problems = [f'valve board {obs.valve_board.name}'] if (
            obs.valve_board is not Link.CONNECTED) else []
        for name, line in obs.lines.items():
            if line.link is not Link.CONNECTED:
                problems.append(f'{self.rig.lines[name].regulator} {line.link.name}'
                                + (f' ({line.detail})' if line.detail else ''))
        for name in self.rig.fingers:
            finger = obs.fingers.get(name)
            if finger is None or finger.link is not Link.CONNECTED:
                state = 'no reading' if finger is None else finger.link.name
                detail = f' ({finger.detail})' if finger is not None and finger.detail else ''
                problems.append(f'finger {name} drive {state}{detail}')
        problems = list(dict.fromkeys(problems))
        if problems and not self.disconnected:
            self.disconnected = True
            self._apply(Event.DRIVER_DISCONNECTED, obs,
                        detail='driver lost: ' + '; '.join(problems))
        elif not problems and self.disconnected:
            self.disconnected = False
            self._apply(Event.DRIVER_RECONNECTED, obs)
        elif not problems and self.machine.mode is Mode.STARTING:
            self._apply(Event.DRIVER_RECONNECTED, obs)

    def _check_faults(self, obs: Observation) -> None:
        fault = self.monitor.check(obs, self.holds,
                                   regulator_readings(self.topics.regulator_state, self.rig))
        if fault is None or self.machine.mode in (Mode.FAULT, Mode.ESTOP):
            return
        self.get_logger().error(f'fault: {fault.reason}')
        self._apply(Event.FAULT, obs, detail=fault.reason)

    def _take_requests(self, obs: Observation) -> None:
        now = obs.t_s
        waiting: list[Request] = []
        while self.requests:
            request = self.requests.popleft()
            if self._waiting(request, obs, now):
                if not request.done.is_set():
                    waiting.append(request)
                continue
            if request.build is None:  # a direct event (reset, estop, a direct command)
                result = self._apply(request.event, obs, incoming=request,
                                     command=request.command)
                if isinstance(result, Rejected):
                    request.rejected = result.reason
                    request.done.set()
                elif request.event is not Event.DIRECT_COMMAND:
                    request.done.set()  # a direct command is done at the driver's answer
                continue
            try:
                behaviour = request.build()
            except (JammingControlError, JammingSimError) as error:
                request.rejected = str(error)
                request.done.set()
                continue
            request.behaviour = behaviour
            previous = self.running
            result = self._apply(request.event, obs, incoming=request,
                                 fingers=request.fingers)
            if isinstance(result, Rejected):
                request.rejected = result.reason
                request.done.set()
            elif previous is not None and previous is not self.running:
                self.get_logger().info(f'{previous.behaviour.name} preempted by release')
        self.requests.extendleft(reversed(waiting))

    def _step(self, obs: Observation) -> None:
        running = self.running
        if running is None or running.behaviour is None:
            return
        if running.cancel:
            running.cancel = False
            self._apply(Event.CANCEL, obs)
            return
        step = running.behaviour.step(obs)
        self.phase = step.phase
        self.holds = dict(step.holds)
        self._execute(step.commands, running)
        now = obs.t_s
        if running.feedback is not None and (step.event is not None or (
                now - running.last_feedback >= self.feedback_period)):
            running.last_feedback = now  # at feedback_rate_hz, and at every phase change
            running.feedback(step.feedback.phase, step.feedback.elapsed_s, step.feedback.note)
        if step.event is not None:
            final = step.outcome.final_mode if step.outcome is not None else None
            # A failure's message is the fault cause when the failure latches a FAULT.
            detail = step.outcome.message if step.outcome is not None and (
                not step.outcome.success) else ''
            self._apply(step.event, obs, final_mode=final, detail=detail)

    def _apply(self, event: Event, obs: Observation, *, detail: str = '',
               final_mode: Mode | None = None, incoming: Request | None = None,
               fingers: tuple[str, ...] = (), command: Command | None = None
               ) -> Accepted | Rejected:
        """Apply an event to the machine and carry out the actions of the transition."""
        result = self.machine.apply(event, self._ctx(obs, fingers, command), detail=detail,
                                    final_mode=final_mode)
        if isinstance(result, Rejected):
            return result
        if result.previous is not result.mode:
            self.get_logger().info(f'{result.previous.name} -> {result.mode.name} on '
                                   f'{event.value}' + (f': {detail}' if detail else ''))
        running = self.running
        for action in result.actions:
            if action is Action.EXECUTE_COMMAND and incoming is not None and command:
                self._execute_direct(incoming, command)
            elif action is Action.CLEAR_FAULT:
                self.fault_report = ''
            elif action is Action.START_BEHAVIOUR and incoming is not None:
                self.running = incoming
                self.phase = 'start'
            elif action is Action.PREEMPT_BEHAVIOUR:
                if running is not None and running.behaviour is not None:
                    step = running.behaviour.abort('preempted by release', Mode.HOLD)
                    self._execute(step.commands, None)
                    self._finish(running, step.outcome)
                if incoming is not None:
                    self.running = incoming
                    self.phase = 'start'
            elif action is Action.FINISH_BEHAVIOUR and running is not None:
                self._finish(running, running.behaviour.outcome if running.behaviour else None)
            elif action is Action.STOP_AND_HOLD and running is not None:
                step = running.behaviour.cancel(obs)
                self._execute(step.commands, None)
                self._finish(running, step.outcome)
            elif action is Action.ABORT_BEHAVIOUR and running is not None:
                reason = detail or event.value.replace('_', ' ')
                step = running.behaviour.abort(reason, result.mode)
                self._execute(step.commands, None)
                self._finish(running, step.outcome)
            elif action is Action.SAFE_STATE:
                self.holds = {}
                self.fault_report = ''
                self._start_report('safe state', bh.safe_state_commands(self.rig), obs)
            elif action is Action.ESTOP_OUTPUTS:
                self.holds = {}
                report = self._start_report('ESTOP', bh.estop_commands(self.rig), obs,
                                            estop=True)
                if incoming is not None:
                    incoming.report = report
        return result

    def _finish(self, request: Request, outcome: bh.Outcome | None) -> None:
        if self.running is request:
            self.running = None
            self.phase = ''
        if outcome is not None:
            self.holds = dict(outcome.holds)
        request.outcome = outcome
        request.done.set()

    # ================================================================ commands
    def _execute(self, commands: tuple[Command, ...], owner: Request | None,
                 on_result: Any = None) -> None:
        self.sender.execute(commands, owner, on_result)

    def _execute_direct(self, request: Request, command: Command) -> None:
        def answered(_command: Command, accepted: bool, message: str, readback: Any) -> None:
            request.reply = (accepted, message, readback)
            request.done.set()

        self.get_logger().info(f'direct command: {_describe(command)}')
        self._execute((command,), None, answered)

    def _failed(self, command: Command, owner: Request | None, message: str) -> None:
        self.get_logger().warning(f'{_describe(command)} failed: {message}')
        if owner is not None and owner is self.running and owner.behaviour is not None:
            owner.behaviour.notify_command_failed(command, message)

    # ================================================================ state
    def snapshot(self) -> Any:
        """The live measurements of the latest observation (RigSnapshot)."""
        return snapshot(self.last_obs)

    def _publish_state(self, obs: Observation) -> None:
        mode = self.machine.mode
        self.last_published_mode = mode
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.get_name())
        behaviour = self.machine.active_behaviour or ''
        fault = self.machine.fault
        if fault and self.fault_report:
            fault += f'; safe state: {self.fault_report}'
        self.state_pub.publish(grasper_state(
            self.rig, header, mode, behaviour, self.phase, fault, obs, self.topics,
            self.predictor))
        diagnostics = mode_diagnostics(self.get_name(), header, mode, behaviour, self.phase,
                                       fault, obs, self.discovery_s)
        diagnostics.status.extend(leak_diagnostics(self.get_name(), self.monitor, self.rig))
        self.diagnostics_pub.publish(diagnostics)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control mode_manager``."""
    return run_node(ModeManagerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
