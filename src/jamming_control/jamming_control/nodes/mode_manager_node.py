"""``mode_manager``: sequences the grasper's behaviours through the driver nodes' interfaces.

The logic is pure and lives in :mod:`jamming_control.modes` (the table-driven
:class:`~jamming_control.modes.machine.ModeMachine`, the step-wise behaviour sequencers and the
fault monitor). This node only turns ROS into events and observations, and commands into ROS:

- actions ``jam`` (Jam), ``shape_lock`` (ShapeLock), ``grasp`` (Grasp), ``release`` (Release),
  ``set_stiffness`` (SetStiffness): every goal is accepted and then either runs or is aborted at
  once with the reason in its result (so the client learns why); cancel stops motion and leaves
  HOLD; Release preempts anything;
- services ``reset`` and ``estop`` (std_srvs/Trigger), ``set_line_pressure`` (SetLinePressure by
  line name) and ``set_line_valve`` (SetValveState): direct commands, interlocked like the
  behaviours' and refused while a behaviour runs;
- ``grasper_state`` (GrasperState, latched, at ``state_rate_hz`` and on every change),
  ``/diagnostics``, and the supervisor heartbeat ``jamming/heartbeat`` the drivers' watchdogs
  watch. The heartbeat is sent from the control loop itself, so a stuck loop trips them.

Observations come from the drivers' topics: ``<regulator>/state``, ``valves/state`` (valve
states read back and each line's chamber pressure sensor) and ``turnbuckles/cable_states``. A
line's pressure is its chamber sensor when it has one, else the regulator's reading while the
line's inlet is open, else unknown. A driver silent for ``watchdog.observation_timeout_s`` is
SILENT. A driver's latched ``~/connection`` report newer than its last data message and not
CONNECTED (a port gone, a bus lost: the driver stops publishing data then) gives the link state
and its cause at once, without waiting for the silence timeout.

Threading: a MultiThreadedExecutor runs the subscriptions, actions and services; the control
loop (``control_rate_hz``) runs on a thread of its own and owns the machine and the sequencer;
action and service callbacks hand requests to it under a lock and wait for its answer. The loop
is not an executor timer: each running goal holds an executor thread until it ends, and with as
many goals and waiting calls as the executor has threads (one per core) a timer would never
run again.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from jamming_sim.errors import JammingSimError
from jamming_sim.rig_description import RigDescription, load_rig_description
from jamming_sim.rig_models import finger_model
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from jamming_control.errors import JammingControlError
from jamming_control.modes import behaviours as bh
from jamming_control.modes.machine import (
    Accepted,
    Action,
    Event,
    GuardContext,
    Mode,
    ModeMachine,
    Rejected,
)
from jamming_control.modes.observation import (
    CableMode,
    Command,
    FingerObservation,
    IdleCable,
    LineObservation,
    Link,
    MoveCable,
    Observation,
    SetPressure,
    SetValve,
    StopCable,
    ValveState,
    valve_batch,
)
from jamming_control.nodes.driver_base import LATCHED_QOS, run_node
from jamming_interfaces.action import Grasp, Jam, Release, SetStiffness, ShapeLock
from jamming_interfaces.msg import (
    CableState,
    CableTarget,
    Connection,
    FingerState,
    GrasperState,
    LineState,
    RigSnapshot,
    SimGroundTruth,
    ValveBankState,
)
from jamming_interfaces.srv import SetLinePressure, SetValveState, SetValveStates

#: A driver command without a reply after this long failed (the driver died mid-call), s.
COMMAND_REPLY_TIMEOUT_S = 3.0

_LINK = {Connection.STATE_DISCONNECTED: Link.DISCONNECTED,
         Connection.STATE_CONNECTING: Link.CONNECTING,
         Connection.STATE_CONNECTED: Link.CONNECTED,
         Connection.STATE_SILENT: Link.SILENT,
         Connection.STATE_FAULT: Link.FAULT}
_VALVE = {LineState.VALVE_UNKNOWN: ValveState.UNKNOWN,
          LineState.VALVE_PRESSURIZE: ValveState.PRESSURIZE,
          LineState.VALVE_HOLD: ValveState.HOLD, LineState.VALVE_VENT: ValveState.VENT}
_VALVE_MSG = {value: key for key, value in _VALVE.items()}
_REGIME = {0: FingerState.REGIME_PRE_SLIP, 1: FingerState.REGIME_TRANSITION,
           2: FingerState.REGIME_FULL_SLIP}


@dataclass
class Latest:
    """The newest message of one driver topic and when it arrived (steady clock, s)."""

    msg: Any = None
    at: float = -math.inf


@dataclass
class Request:
    """A goal or a direct command handed from a callback thread to the control loop."""

    event: Event
    build: Any                              # () -> Behaviour (may raise), or None
    fingers: tuple[str, ...] = ()
    done: threading.Event = field(default_factory=threading.Event)
    rejected: str = ''
    outcome: bh.Outcome | None = None
    behaviour: bh.Behaviour | None = None
    cancel: bool = False
    feedback: Any = None                    # (phase, elapsed) -> None, set by the action


class ModeManagerNode(Node):
    """The supervisor node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('mode_manager')
        self.declare_parameter('rig_description', '')
        self.declare_parameter('heartbeat_rate_hz', 10.0)
        self.declare_parameter('state_rate_hz', 10.0)
        self.declare_parameter('control_rate_hz', 50.0)
        self.declare_parameter('valve_node', 'valves')
        self.declare_parameter('turnbuckle_node', 'turnbuckles')
        path = str(self.get_parameter('rig_description').value)
        if not path:
            raise JammingControlError("parameter 'rig_description' is empty: give the rig "
                                      'description YAML (config/rig_sim.yaml, ...)')
        try:
            self.rig: RigDescription = load_rig_description(path)
        except JammingSimError as error:
            raise JammingControlError(str(error)) from error
        self.heartbeat_period = 1.0 / float(self.get_parameter('heartbeat_rate_hz').value)
        self.state_period = 1.0 / float(self.get_parameter('state_rate_hz').value)
        control_period = 1.0 / float(self.get_parameter('control_rate_hz').value)
        valves = str(self.get_parameter('valve_node').value)
        turnbuckles = str(self.get_parameter('turnbuckle_node').value)

        # Re-entrant: a service future that is already done runs its callback inside _pump.
        self.lock = threading.RLock()
        self.machine = ModeMachine(Mode.STARTING)
        self.monitor = bh.FaultMonitor(self.rig)
        self.requests: deque[Request] = deque()
        self.running: Request | None = None
        self.holds: dict[str, float] = {}
        self.phase = ''
        self.disconnected = False
        self.last_obs: Observation | None = None
        self.last_heartbeat = -math.inf
        self.last_state = -math.inf
        self.last_published_mode: Mode | None = None
        self.ground_truth: SimGroundTruth | None = None

        self.regulator_state: dict[str, Latest] = {r: Latest() for r in self.rig.regulators}
        self.valve_state = Latest()
        self.cable_state: dict[str, Latest] = {f: Latest() for f in self.rig.fingers}
        for regulator in self.rig.regulators:
            self.create_subscription(LineState, f'{regulator}/state',
                                     self._store(self.regulator_state[regulator]), 10)
        self.create_subscription(ValveBankState, f'{valves}/state', self._store(self.valve_state),
                                 10)
        self.create_subscription(CableState, f'{turnbuckles}/cable_states', self._on_cable, 20)
        self.create_subscription(SimGroundTruth, 'sim/ground_truth', self._on_truth, 10)
        self.connections: dict[str, Latest] = {
            node: Latest() for node in (*self.rig.regulators, valves, turnbuckles)}
        for node, slot in self.connections.items():
            self.create_subscription(Connection, f'{node}/connection',
                                     self._store(slot, wake=True), LATCHED_QOS)
        self.valve_node, self.turnbuckle_node = valves, turnbuckles

        self.pressure_clients = {r: self.create_client(SetLinePressure, f'{r}/set_pressure')
                                 for r in self.rig.regulators}
        self.valve_client = self.create_client(SetValveStates, f'{valves}/set_states')
        self.estop_client = self.create_client(Trigger, f'{turnbuckles}/estop')
        self.cable_pub = self.create_publisher(CableTarget, f'{turnbuckles}/cable_target', 20)
        self.queues: dict[str, deque[tuple[Command, Request | None]]] = {}
        # device key -> (future, client, [(command, owner)], sent at): one call in flight per
        # device; the valve commands queued behind it go out together in the next call
        self.in_flight: dict[str, tuple[Any, Any, list[tuple[Command, Request | None]],
                                        float]] = {}

        self.state_pub = self.create_publisher(GrasperState, 'grasper_state', LATCHED_QOS)
        self.heartbeat_pub = self.create_publisher(Header, 'jamming/heartbeat', 10)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

        goals = ReentrantCallbackGroup()
        for action_type, name, handler in (
                (Jam, 'jam', self._execute_jam), (ShapeLock, 'shape_lock', self._execute_lock),
                (Grasp, 'grasp', self._execute_grasp), (Release, 'release', self._execute_release),
                (SetStiffness, 'set_stiffness', self._execute_stiffness)):
            ActionServer(self, action_type, name, execute_callback=handler,
                         goal_callback=lambda _goal: GoalResponse.ACCEPT,
                         cancel_callback=lambda _handle: CancelResponse.ACCEPT,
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
        # Set to run a tick now instead of at the next period: a new goal or request, or a
        # driver's connection report (a lost device goes to the safe state without waiting).
        self._wake = threading.Event()
        self._loop = threading.Thread(target=self._control_loop, args=(control_period,),
                                      name='mode-manager-control', daemon=True)
        self._loop.start()

    def _control_loop(self, period: float) -> None:
        """Run :meth:`_tick` every ``period`` s (steady clock) until :meth:`destroy_node`.

        Its own thread (see the module docstring): a goal's execute callback holds an executor
        thread while the goal runs, so a timer starved as soon as a second goal, a release or a
        reset waited for the loop on a two-core machine, and the loop, its heartbeat and every
        goal stalled. An error in a tick ends the loop, logged with its traceback: the heartbeat
        stops and the drivers' watchdogs take the rig to its safe state.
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
        super().destroy_node()

    # ================================================================ observations
    def _store(self, slot: Latest, wake: bool = False) -> Any:
        def store(msg: Any) -> None:
            slot.msg, slot.at = msg, time.monotonic()
            if wake:
                self._wake.set()
        return store

    def _on_cable(self, msg: CableState) -> None:
        slot = self.cable_state.get(msg.finger)
        if slot is not None:
            slot.msg, slot.at = msg, time.monotonic()

    def _on_truth(self, msg: SimGroundTruth) -> None:
        self.ground_truth = msg

    def observe(self, now: float) -> Observation:
        """Assemble an Observation from the newest driver messages (see the module docstring)."""
        timeout = self.rig.watchdog.observation_timeout_s
        board = self.valve_state
        board_link, board_detail = self._link_of(board, 'valve board', now, timeout,
                                                 self.connections[self.valve_node])
        valves = {}
        if board.msg is not None:
            valves = {v.line: v for v in board.msg.lines}
        lines = {}
        for name, spec in self.rig.lines.items():
            regulator = self.regulator_state[spec.regulator]
            link, detail = self._link_of(regulator, spec.regulator, now, timeout,
                                         self.connections[spec.regulator])
            valve = valves.get(name)
            state = _VALVE.get(valve.state, ValveState.UNKNOWN) if valve else ValveState.UNKNOWN
            if spec.sensor is not None:
                fresh = board_link is Link.CONNECTED and valve is not None
                valid = fresh and bool(valve.chamber_pressure_valid)
                measured = valve.chamber_pressure_pa if valid else 0.0
            else:  # no chamber sensor: the regulator's sensor reads the chamber while fed
                reading = regulator.msg
                valid = (reading is not None and reading.valid and link is Link.CONNECTED
                         and state is ValveState.PRESSURIZE)
                measured = reading.measured_pa if valid else 0.0
            lines[name] = LineObservation(measured_pa=measured, valve=state, link=link,
                                          valid=valid, detail=detail)
        fingers = {}
        for name, slot in self.cable_state.items():
            link, detail = self._link_of(slot, f'finger {name} drive', now, timeout,
                                         self.connections[self.turnbuckle_node])
            msg = slot.msg
            if msg is None:
                continue
            fingers[name] = FingerObservation(
                travel_m=msg.cable_travel_m, tension_n=msg.cable_tension_n,
                torque_nm=msg.motor_torque_nm, contact=msg.contact, link=link, detail=detail)
        return Observation(t_s=now, lines=lines, fingers=fingers, valve_board=board_link,
                           valve_board_detail=board_detail)

    @staticmethod
    def _link_of(slot: Latest, device: str, now: float, timeout: float,
                 report: Latest) -> tuple[Link, str]:
        if slot.msg is None:
            return Link.DISCONNECTED, f'no message from {device} yet'
        if report.msg is not None and report.at >= slot.at and (
                report.msg.state != Connection.STATE_CONNECTED):
            return _LINK.get(report.msg.state, Link.DISCONNECTED), report.msg.detail
        if now - slot.at > timeout:
            return Link.SILENT, f'no message from {device} for {now - slot.at:.1f} s'
        connection = slot.msg.connection
        return _LINK.get(connection.state, Link.DISCONNECTED), connection.detail

    # ================================================================ control loop
    def _tick(self) -> None:
        now = time.monotonic()
        obs = self.observe(now)
        self.last_obs = obs
        with self.lock:
            self._expire_calls(now)
            self._check_links(obs)
            self._check_faults(obs)
            self._take_requests(obs)
            self._step(obs)
        if now - self.last_heartbeat >= self.heartbeat_period:
            self.last_heartbeat = now
            self.heartbeat_pub.publish(Header(stamp=self.get_clock().now().to_msg(),
                                              frame_id=self.get_name()))
        if now - self.last_state >= self.state_period or (
                self.machine.mode is not self.last_published_mode):
            self.last_state = now
            self._publish_state(obs)

    def _ctx(self, obs: Observation, fingers: tuple[str, ...] = ()) -> GuardContext:
        return GuardContext(self.rig, obs, fingers)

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
        fault = self.monitor.check(obs, self.holds)
        if fault is None or self.machine.mode in (Mode.FAULT, Mode.ESTOP):
            return
        self.get_logger().error(f'fault: {fault.reason}')
        self._apply(Event.FAULT, obs, detail=fault.reason)

    def _take_requests(self, obs: Observation) -> None:
        while self.requests:
            request = self.requests.popleft()
            if request.build is None:  # a direct event (reset, estop)
                result = self._apply(request.event, obs)
                if isinstance(result, Rejected):
                    request.rejected = result.reason
                request.done.set()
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
        if running.feedback is not None:
            running.feedback(step.feedback.phase, step.feedback.elapsed_s)
        if step.event is not None:
            final = step.outcome.final_mode if step.outcome is not None else None
            # A failure's message is the fault cause when the failure latches a FAULT.
            detail = step.outcome.message if step.outcome is not None and (
                not step.outcome.success) else ''
            self._apply(step.event, obs, final_mode=final, detail=detail)

    def _apply(self, event: Event, obs: Observation, *, detail: str = '',
               final_mode: Mode | None = None, incoming: Request | None = None,
               fingers: tuple[str, ...] = ()) -> Accepted | Rejected:
        """Apply an event to the machine and carry out the actions of the transition."""
        result = self.machine.apply(event, self._ctx(obs, fingers), detail=detail,
                                    final_mode=final_mode)
        if isinstance(result, Rejected):
            return result
        if result.previous is not result.mode:
            self.get_logger().info(f'{result.previous.name} -> {result.mode.name} on '
                                   f'{event.value}' + (f': {detail}' if detail else ''))
        running = self.running
        for action in result.actions:
            if action is Action.START_BEHAVIOUR and incoming is not None:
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
                self._execute(bh.safe_state_commands(self.rig), None)
            elif action is Action.ESTOP_OUTPUTS:
                self.holds = {}
                self._execute(bh.estop_commands(self.rig), None)
                if self.estop_client.service_is_ready():
                    self.estop_client.call_async(Trigger.Request())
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
    def _execute(self, commands: tuple[Command, ...], owner: Request | None) -> None:
        """Send commands; per device they go out in order, one call in flight at a time.

        Valve commands that queue up behind a call in flight (a safe state's lines, say) go out
        together in the next ``set_states`` call, one board transaction; a line named twice
        takes its last state.
        """
        keys: dict[str, None] = {}  # the devices given commands, in order
        for command in commands:
            if isinstance(command, MoveCable | StopCable | IdleCable):
                self._publish_cable(command)
                continue
            key = command.regulator if isinstance(command, SetPressure) else 'valves'
            self.queues.setdefault(key, deque()).append((command, owner))
            keys[key] = None
        for key in keys:
            self._pump(key)

    def _pump(self, key: str) -> None:
        if key in self.in_flight or not self.queues.get(key):
            return
        queue = self.queues[key]
        batch = [queue.popleft()]
        command = batch[0][0]
        if isinstance(command, SetPressure):
            client = self.pressure_clients[command.regulator]
            request: Any = SetLinePressure.Request(setpoint_pa=float(command.setpoint_pa))
        else:
            batch += queue
            queue.clear()
            states = valve_batch(c for c, _owner in batch if isinstance(c, SetValve))
            client = self.valve_client
            request = SetValveStates.Request(
                lines=list(states), states=[_VALVE_MSG[state] for state in states.values()])
        if not client.service_is_ready():
            self._failed_batch(batch, f'{client.srv_name} is not available')
            self._pump(key)
            return
        future = client.call_async(request)
        self.in_flight[key] = (future, client, batch, time.monotonic())

        def done(fut: Any) -> None:
            with self.lock:
                entry = self.in_flight.get(key)
                if entry is None or entry[0] is not fut:
                    return  # expired already (see _expire_calls)
                del self.in_flight[key]
                response = fut.result() if fut.exception() is None else None
                if response is None:
                    self._failed_batch(batch, f'{client.srv_name} failed: {fut.exception()}')
                elif not response.accepted:
                    self._failed_batch(batch, response.message)
                self._pump(key)

        future.add_done_callback(done)

    def _expire_calls(self, now: float) -> None:
        """Fail calls a driver never answered (it died mid-call) so its queue moves on."""
        for key, (future, client, batch, sent) in list(self.in_flight.items()):
            if now - sent < COMMAND_REPLY_TIMEOUT_S:
                continue
            del self.in_flight[key]
            client.remove_pending_request(future)
            future.cancel()
            self._failed_batch(batch, f'{client.srv_name} did not answer within '
                                      f'{COMMAND_REPLY_TIMEOUT_S:.1f} s')
            self._pump(key)

    def _failed_batch(self, batch: list[tuple[Command, Request | None]], message: str) -> None:
        for command, owner in batch:
            self._failed(command, owner, message)

    def _failed(self, command: Command, owner: Request | None, message: str) -> None:
        self.get_logger().warning(f'command {command} refused: {message}')
        if owner is not None and owner is self.running and owner.behaviour is not None:
            owner.behaviour.notify_command_failed(command, message)

    def _publish_cable(self, command: MoveCable | StopCable | IdleCable) -> None:
        msg = CableTarget(finger=command.finger)
        if isinstance(command, MoveCable):
            msg.mode = (CableTarget.MODE_TENSION if command.mode is CableMode.TENSION
                        else CableTarget.MODE_TRAVEL)
            msg.target_travel_m = float(command.target_travel_m)
            msg.target_tension_n = float(command.target_tension_n)
            msg.max_speed_m_s = float(command.max_speed_m_s)
        elif isinstance(command, StopCable):
            msg.mode = CableTarget.MODE_STOP
        else:
            msg.mode = CableTarget.MODE_IDLE
        self.cable_pub.publish(msg)

    # ================================================================ actions
    def _run_goal(self, handle: Any, event: Event, build: Any, fingers: tuple[str, ...],
                  feedback_type: Any) -> Request:
        """Hand a goal to the control loop, relay feedback and cancel, wait for its end."""
        request = Request(event=event, build=build, fingers=fingers)

        def feedback(phase: str, elapsed: float) -> None:
            handle.publish_feedback(feedback_type(phase=phase, measured=self.snapshot(),
                                                  elapsed_s=elapsed))

        request.feedback = feedback
        with self.lock:
            self.requests.append(request)
        self._wake.set()
        while not request.done.wait(0.05):
            if handle.is_cancel_requested and not request.cancel:
                with self.lock:
                    request.cancel = True
        return request

    def _end_goal(self, handle: Any, request: Request, result: Any) -> Any:
        outcome = request.outcome
        if hasattr(result, 'measured'):
            result.measured = self.snapshot()
        if request.rejected:
            result.success, result.message = False, request.rejected
            handle.abort()
        elif outcome is None:
            result.success, result.message = False, 'the behaviour ended without an outcome'
            handle.abort()
        else:
            result.success, result.message = outcome.success, outcome.message
            if outcome.success:
                handle.succeed()
            elif handle.is_cancel_requested and outcome.final_mode is Mode.HOLD:
                handle.canceled()
            else:
                handle.abort()
        return result

    def _execute_jam(self, handle: Any) -> Jam.Result:
        goal = handle.request
        fingers = tuple(goal.fingers)
        request = self._run_goal(
            handle, Event.UNJAM_REQUESTED if goal.unjam else Event.JAM_REQUESTED,
            lambda: bh.JamBehaviour(self.rig, fingers, unjam=goal.unjam,
                                    vacuum_pa=goal.vacuum_pa, tolerance_pa=goal.tolerance_pa,
                                    timeout_s=goal.timeout_s), fingers, Jam.Feedback)
        return self._end_goal(handle, request, Jam.Result())

    def _execute_lock(self, handle: Any) -> ShapeLock.Result:
        goal = handle.request
        request = self._run_goal(
            handle,
            Event.SHAPE_UNLOCK_REQUESTED if goal.unlock else Event.SHAPE_LOCK_REQUESTED,
            lambda: bh.ShapeLockBehaviour(
                self.rig, unlock=goal.unlock, actuator_pressure_pa=goal.actuator_pressure_pa,
                vacuum_pa=goal.vacuum_pa, settle_time_s=goal.settle_time_s,
                tolerance_pa=goal.tolerance_pa, timeout_s=goal.timeout_s), (),
            ShapeLock.Feedback)
        result = ShapeLock.Result()
        obs = self.last_obs
        lock = self.rig.shape_lock
        if obs is not None:
            actuator = obs.lines[lock.pressure_line].reading
            jam = obs.lines[lock.jamming_line].reading
            result.actuator_pressure_pa = actuator if actuator is not None else math.nan
            result.vacuum_pa = jam if jam is not None else math.nan
        truth = self.ground_truth
        result.shape_retention_r2 = truth.shape_retention_r2 if truth is not None else math.nan
        return self._end_goal(handle, request, result)

    def _execute_grasp(self, handle: Any) -> Grasp.Result:
        goal = handle.request
        fingers = tuple(goal.fingers)
        if goal.grasp_type == Grasp.Goal.PINCH:
            event = Event.PINCH_REQUESTED

            def build() -> bh.Behaviour:
                return bh.PinchBehaviour(self.rig, fingers, vacuum_pa=goal.vacuum_pa,
                                         target_tension_n=goal.target_tension_n,
                                         max_travel_m=goal.max_travel_m,
                                         timeout_s=goal.timeout_s)
        else:
            event = Event.WRAP_REQUESTED

            def build() -> bh.Behaviour:
                if goal.grasp_type != Grasp.Goal.WRAP:
                    raise JammingControlError(f'unknown grasp_type {goal.grasp_type}: use 0 '
                                              '(PINCH) or 1 (WRAP)')
                return bh.WrapBehaviour(self.rig, fingers, target_tension_n=goal.target_tension_n,
                                        max_travel_m=goal.max_travel_m,
                                        jam_after=goal.jam_after_wrap, vacuum_pa=goal.vacuum_pa,
                                        timeout_s=goal.timeout_s)
        request = self._run_goal(handle, event, build, fingers, Grasp.Feedback)
        result = self._end_goal(handle, request, Grasp.Result())
        outcome = request.outcome
        result.final_mode = (outcome.final_mode.name if outcome is not None
                             else self.machine.mode.name)
        result.contact = bool(outcome.contact) if outcome is not None else False
        return result

    def _execute_release(self, handle: Any) -> Release.Result:
        goal = handle.request
        request = self._run_goal(
            handle, Event.RELEASE_REQUESTED,
            lambda: bh.ReleaseBehaviour(self.rig, keep_vacuum=goal.keep_vacuum,
                                        timeout_s=goal.timeout_s), (), Release.Feedback)
        return self._end_goal(handle, request, Release.Result())

    def _execute_stiffness(self, handle: Any) -> SetStiffness.Result:
        goal = handle.request
        fingers = (goal.finger,) if goal.finger else tuple(self.rig.fingers)
        max_vacuum = -max(self.rig.safety.vacuum_limit_pa,
                          min(self.rig.regulators[self.rig.lines[
                              self.rig.fingers[f].line].regulator].range_pa[0]
                              for f in fingers))
        # The stiffness is judged at the end moment of the pinch target tension.
        holder: dict[str, Any] = {}

        def build() -> bh.Behaviour:
            if goal.finger and goal.finger not in self.rig.fingers:
                raise JammingControlError(f"unknown finger '{goal.finger}': known fingers are "
                                          f"{', '.join(self.rig.fingers)}")
            model = finger_model(self.rig.fingers[fingers[0]])
            moment = float(model.cable_moment(self.rig.behaviour.pinch_target_tension_n))
            low, high = model.stiffness_range(moment, max_vacuum)
            holder['range'] = (low, high)
            holder['predict'] = lambda vacuum_pa: float(
                model.equivalent_bending_stiffness(moment, -vacuum_pa))

            def vacuum_for(target: float) -> float:
                return -model.vacuum_for_stiffness(target, moment, max_vacuum)

            return bh.StiffnessBehaviour(self.rig, fingers, goal.bending_stiffness_nm2,
                                         vacuum_for, reachable_nm2=(low, high),
                                         timeout_s=goal.timeout_s)

        request = self._run_goal(handle, Event.STIFFNESS_REQUESTED, build, fingers,
                                 SetStiffness.Feedback)
        result = SetStiffness.Result()
        low, high = holder.get('range', (math.nan, math.nan))
        result.min_reachable_nm2, result.max_reachable_nm2 = low, high
        outcome = request.outcome
        values = dict(outcome.values) if outcome is not None else {}
        result.vacuum_pa = float(values.get('vacuum_pa', math.nan))
        # The model's prediction at the vacuum actually reached, not the request echoed back.
        predict = holder.get('predict')
        result.predicted_bending_stiffness_nm2 = (
            predict(min(result.vacuum_pa, 0.0)) if predict is not None
            and math.isfinite(result.vacuum_pa) else math.nan)
        return self._end_goal(handle, request, result)

    # ================================================================ services
    def _direct(self, event: Event) -> str:
        request = Request(event=event, build=None)
        with self.lock:
            self.requests.append(request)
        self._wake.set()
        request.done.wait(5.0)
        return request.rejected

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Any:
        rejected = self._direct(Event.RESET)
        response.success = not rejected
        response.message = rejected or f'reset: mode {self.machine.mode.name}'
        return response

    def _on_estop(self, _request: Trigger.Request, response: Trigger.Response) -> Any:
        rejected = self._direct(Event.ESTOP)
        response.success = not rejected
        response.message = rejected or 'ESTOP: motors idle, regulators at 0 Pa, lines safe'
        return response

    def _direct_command(self, command: Command) -> tuple[bool, str]:
        with self.lock:
            if self.running is not None:
                return False, (f'{self.running.behaviour.name} is running: cancel it or send a '
                               'release first')
            if self.machine.mode in (Mode.ESTOP,):
                return False, 'ESTOP is latched: call reset first'
            try:
                bh.check_command(self.rig, command)
            except JammingControlError as error:
                return False, str(error)
            self._execute((command,), None)
        return True, f'sent: {command}'

    def _on_set_pressure(self, request: SetLinePressure.Request,
                         response: SetLinePressure.Response) -> Any:
        line = self.rig.lines.get(request.line)
        if line is None:
            response.accepted = False
            response.message = (f"unknown line '{request.line}': known lines are "
                                f"{', '.join(self.rig.lines)}")
            return response
        response.accepted, response.message = self._direct_command(
            SetPressure(line.regulator, float(request.setpoint_pa)))
        response.setpoint_pa = float(request.setpoint_pa) if response.accepted else 0.0
        return response

    def _on_set_valve(self, request: SetValveState.Request,
                      response: SetValveState.Response) -> Any:
        if request.state not in _VALVE or request.state == LineState.VALVE_UNKNOWN:
            response.accepted = False
            response.message = (f'unknown valve state {request.state}: use 1 (PRESSURIZE), '
                                '2 (HOLD) or 3 (VENT)')
            return response
        response.accepted, response.message = self._direct_command(
            SetValve(request.line, _VALVE[request.state]))
        response.state = request.state if response.accepted else LineState.VALVE_UNKNOWN
        return response

    # ================================================================ state
    def snapshot(self) -> RigSnapshot:
        obs = self.last_obs
        snap = RigSnapshot()
        if obs is None:
            return snap
        for name, line in obs.lines.items():
            reading = line.reading
            snap.line_names.append(name)
            snap.line_pressures_pa.append(reading if reading is not None else math.nan)
        for name, finger in obs.fingers.items():
            snap.finger_names.append(name)
            snap.cable_tensions_n.append(finger.tension_n)
            snap.cable_travels_m.append(finger.travel_m)
            snap.contacts.append(finger.contact)
        return snap

    def _publish_state(self, obs: Observation) -> None:
        mode = self.machine.mode
        self.last_published_mode = mode
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.get_name())
        msg = GrasperState(header=header, mode=int(mode), mode_name=mode.name,
                           active_behaviour=self.machine.active_behaviour or '',
                           phase=self.phase, fault=self.machine.fault)
        truth = self.ground_truth
        for name, spec in self.rig.lines.items():
            line = obs.lines[name]
            regulator = self.regulator_state[spec.regulator].msg
            reading = line.reading
            msg.lines.append(LineState(
                header=header, name=name,
                kind=LineState.KIND_VACUUM if spec.kind.name == 'VACUUM'
                else LineState.KIND_PRESSURE,
                setpoint_pa=regulator.setpoint_pa if regulator is not None else 0.0,
                measured_pa=reading if reading is not None else 0.0,
                valid=reading is not None, valve_state=_VALVE_MSG[line.valve],
                status_codes=list(regulator.status_codes) if regulator is not None else [],
                hold=bool(regulator.hold) if regulator is not None else False,
                connection=Connection(device=spec.regulator, state=int(line.link),
                                      detail=line.detail)))
        for index, (name, spec) in enumerate(self.rig.fingers.items()):
            finger = obs.fingers.get(name)
            line = obs.lines[spec.line]
            vacuum = line.reading if line.reading is not None else 0.0
            jammed = line.reading is not None and (
                line.reading <= self.rig.behaviour.jammed_threshold_pa)
            state = FingerState(name=name, line=spec.line, jammed=jammed, vacuum_pa=vacuum)
            if finger is not None:
                state.cable_tension_n = finger.tension_n
                state.cable_travel_m = finger.travel_m
                state.contact = finger.contact
            if truth is not None and index < len(truth.predicted_bending_stiffness_nm2):
                state.predicted_bending_stiffness_nm2 = truth.predicted_bending_stiffness_nm2[
                    index]
                state.slip_regime = truth.slip_regimes[index] if index < len(
                    truth.slip_regimes) else FingerState.REGIME_UNJAMMED
            else:
                state.slip_regime = (FingerState.REGIME_PRE_SLIP if jammed
                                     else FingerState.REGIME_UNJAMMED)
            msg.fingers.append(state)
        self.state_pub.publish(msg)
        status = DiagnosticStatus(name=f'{self.get_name()}: mode', hardware_id='grasper')
        status.level = {Mode.FAULT: DiagnosticStatus.ERROR, Mode.ESTOP: DiagnosticStatus.ERROR,
                        Mode.STARTING: DiagnosticStatus.WARN}.get(mode, DiagnosticStatus.OK)
        status.message = mode.name + (f': {self.machine.fault}' if self.machine.fault else '')
        status.values = [KeyValue(key='behaviour', value=self.machine.active_behaviour or ''),
                         KeyValue(key='phase', value=self.phase)]
        self.diagnostics_pub.publish(DiagnosticArray(header=header, status=[status]))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control mode_manager``."""
    return run_node(ModeManagerNode, args, multithreaded=True)


if __name__ == '__main__':
    raise SystemExit(main())
