"""The mode manager's actions and services: goals and calls turned into control-loop requests.

:class:`GoalServers` is a mixin of :class:`~.mode_manager_node.ModeManagerNode`: every goal is
accepted and then runs, waits or is aborted at once with the reason in its result (so the
client learns why). Each callback hands a :class:`Request` to the control loop (``requests``
under ``lock``, then ``_wake``) and waits for its answer; it never touches the machine itself.

The callbacks are coroutines on the node's SingleThreadedExecutor: they ``await`` the request's
:class:`~.awaiting.Signal` (set by the control loop) instead of blocking an executor thread,
so any number of goals and calls wait at once while the executor keeps taking messages. A
cancel request reaches a running goal through the action's cancel callback
(:meth:`GoalServers._on_cancel`), which marks its request for the loop.

Goal values are validated before anything moves (the behaviours' constructors, run by the loop
before the machine is asked); direct commands are checked against the limits here, in the
calling thread, and then by the machine's guards (see :mod:`jamming_control.modes.machine`).
Responses carry read-backs: ``set_line_pressure`` returns the setpoint the regulator node read
back from the device, ``set_line_valve`` the state the valve node read back from the board.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

from jamming_sim.rig_models import finger_model
from rclpy.action import CancelResponse
from std_srvs.srv import Trigger

from jamming_control.errors import JammingControlError
from jamming_control.modes import behaviours as bh
from jamming_control.modes.behaviours._text import _describe
from jamming_control.modes.machine import Event, Mode
from jamming_control.modes.observation import Command, Link, SetPressure, SetValve
from jamming_control.nodes.awaiting import Signal, sleep, wait_for
from jamming_control.nodes.mode_manager_commands import COMMAND_REPLY_TIMEOUT_S
from jamming_control.nodes.mode_manager_safety import CONFIRM_TIMEOUT_S
from jamming_control.nodes.mode_manager_topics import VALVE
from jamming_interfaces.action import Grasp, Jam, Release, SetStiffness, ShapeLock
from jamming_interfaces.msg import LineState
from jamming_interfaces.srv import SetLinePressure, SetValveState

#: How long a direct command waits for the driver's read-back beyond the reply timeout, s.
_REPLY_MARGIN_S = 2.0
#: How long /reset waits for the drives to report CONNECTED after clearing their errors, s.
CLEAR_WAIT_S = 3.0
#: ... and how long they must then report no error before the reset goes on, s: an e-stop
#: error that reaches a drive after the clear (a busy bus) shows within it and is cleared again.
CLEAR_SETTLE_S = 0.5
CLEAR_ATTEMPTS = 3


@dataclass
class Request:
    """A goal or a direct command handed from a callback thread to the control loop."""

    event: Event
    build: Any                              # () -> Behaviour (may raise), or None
    fingers: tuple[str, ...] = ()
    command: Command | None = None          # DIRECT_COMMAND's command
    done: Signal = field(default_factory=Signal)
    rejected: str = ''
    outcome: bh.Outcome | None = None
    behaviour: bh.Behaviour | None = None
    cancel: bool = False
    feedback: Any = None                    # (phase, elapsed, note) -> None, set by the action
    created: float = field(default_factory=time.monotonic)
    reply: Any = None                       # direct command: (accepted, message, read-back)
    report: Any = None                      # ESTOP: the SafeReport of its outputs
    last_feedback: float = -math.inf


class GoalServers:
    """Action and service callbacks of the mode manager (a mixin; see the module docstring)."""

    # Provided by the node (attributes it sets in __init__).
    rig: Any
    lock: Any
    requests: Any
    machine: Any
    last_obs: Any
    sender: Any
    discovery_timeout_s: float
    _wake: Any  # threading.Event
    goal_requests: dict[bytes, Request]  # goal id -> its request, while the goal runs
    # Methods of the node (annotations only: nothing here shadows them at run time).
    snapshot: Any  # () -> RigSnapshot
    get_logger: Any
    topics: Any

    # ================================================================ actions
    def _on_cancel(self, handle: Any) -> Any:
        """Cancel callback of every action: accept, and mark the goal's request cancelled.

        The loop sees the mark at its next tick (it stops, or ends a waiting goal). The goal's
        coroutine resumes only after this callback has returned and the action server has put
        the goal into CANCELING (one executor thread), so its result reads the cancel.
        """
        request = self.goal_requests.get(bytes(handle.goal_id.uuid))
        if request is not None:
            with self.lock:
                request.cancel = True
        return CancelResponse.ACCEPT

    async def _run_goal(self, handle: Any, event: Event, build: Any, fingers: tuple[str, ...],
                        feedback_type: Any) -> Request:
        """Hand a goal to the control loop, relay feedback and cancel, await its end."""
        request = Request(event=event, build=build, fingers=fingers)

        def feedback(phase: str, elapsed: float, note: str = '') -> None:
            handle.publish_feedback(feedback_type(phase=phase, measured=self.snapshot(),
                                                  elapsed_s=elapsed, note=note))

        request.feedback = feedback
        key = bytes(handle.goal_id.uuid)
        self.goal_requests[key] = request
        with self.lock:
            request.cancel = bool(handle.is_cancel_requested)  # cancelled before it started
            self.requests.append(request)
        self._wake.set()
        try:
            await wait_for(self, request.done, None)
        finally:
            self.goal_requests.pop(key, None)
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

    async def _execute_jam(self, handle: Any) -> Jam.Result:
        goal = handle.request
        fingers = tuple(goal.fingers)
        request = await self._run_goal(
            handle, Event.UNJAM_REQUESTED if goal.unjam else Event.JAM_REQUESTED,
            lambda: bh.JamBehaviour(self.rig, fingers, unjam=goal.unjam,
                                    vacuum_pa=goal.vacuum_pa, tolerance_pa=goal.tolerance_pa,
                                    timeout_s=goal.timeout_s), fingers, Jam.Feedback)
        return self._end_goal(handle, request, Jam.Result())

    async def _execute_lock(self, handle: Any) -> ShapeLock.Result:
        goal = handle.request
        request = await self._run_goal(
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
        truth = self.topics.ground_truth
        result.shape_retention_r2 = truth.shape_retention_r2 if truth is not None else math.nan
        return self._end_goal(handle, request, result)

    async def _execute_grasp(self, handle: Any) -> Grasp.Result:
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
        request = await self._run_goal(handle, event, build, fingers, Grasp.Feedback)
        result = self._end_goal(handle, request, Grasp.Result())
        outcome = request.outcome
        result.final_mode = (outcome.final_mode.name if outcome is not None
                             else self.machine.mode.name)
        result.contact = bool(outcome.contact) if outcome is not None else False
        return result

    async def _execute_release(self, handle: Any) -> Release.Result:
        goal = handle.request
        request = await self._run_goal(
            handle, Event.RELEASE_REQUESTED,
            lambda: bh.ReleaseBehaviour(self.rig, keep_vacuum=goal.keep_vacuum,
                                        timeout_s=goal.timeout_s), (), Release.Feedback)
        return self._end_goal(handle, request, Release.Result())

    async def _execute_stiffness(self, handle: Any) -> SetStiffness.Result:
        goal = handle.request
        rig = self.rig
        # Judged at the end moment of the pinch target tension; computed in build(), which the
        # loop runs first, so an unknown finger is refused with its reason before anything moves.
        holder: dict[str, Any] = {}

        def build() -> bh.Behaviour:
            if goal.finger and goal.finger not in rig.fingers:
                raise JammingControlError(f"unknown finger '{goal.finger}': known fingers are "
                                          f"{', '.join(rig.fingers)}")
            fingers = (goal.finger,) if goal.finger else tuple(rig.fingers)
            max_vacuum = -max(rig.safety.vacuum_limit_pa,
                              min(rig.regulators[rig.lines[rig.fingers[f].line].regulator]
                                  .range_pa[0] for f in fingers))
            model = finger_model(rig.fingers[fingers[0]])
            moment = float(model.cable_moment(rig.behaviour.pinch_target_tension_n))
            low, high = model.stiffness_range(moment, max_vacuum)
            holder['range'] = (low, high)
            holder['predict'] = lambda vacuum_pa: float(
                model.equivalent_bending_stiffness(moment, -vacuum_pa))

            def vacuum_for(target: float) -> float:
                return -model.vacuum_for_stiffness(target, moment, max_vacuum)

            return bh.StiffnessBehaviour(rig, fingers, goal.bending_stiffness_nm2,
                                         vacuum_for, reachable_nm2=(low, high),
                                         timeout_s=goal.timeout_s)

        request = await self._run_goal(handle, Event.STIFFNESS_REQUESTED, build,
                                 (goal.finger,) if goal.finger else (), SetStiffness.Feedback)
        result = SetStiffness.Result()
        low, high = holder.get('range', (math.nan, math.nan))
        result.min_reachable_nm2, result.max_reachable_nm2 = low, high
        outcome = request.outcome
        values = dict(outcome.values) if outcome is not None else {}
        result.chosen_vacuum_pa = float(values.get('chosen_vacuum_pa', math.nan))
        result.measured_vacuum_pa = float(values.get('vacuum_pa', math.nan))
        # The model's prediction at the vacuum actually reached, not the request echoed back.
        predict = holder.get('predict')
        measured = result.measured_vacuum_pa
        result.predicted_bending_stiffness_nm2 = (
            predict(min(measured, 0.0)) if predict is not None and math.isfinite(measured)
            else math.nan)
        return self._end_goal(handle, request, result)

    # ================================================================ services
    async def _direct(self, request: Request, timeout: float) -> Request:
        with self.lock:
            self.requests.append(request)
        self._wake.set()
        if not await wait_for(self, request.done, timeout):
            request.rejected = request.rejected or (
                f'the mode manager did not answer within {timeout:.1f} s (its control loop may '
                'be stalled): check its log')
        return request

    async def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Any:
        cleared = await self._clear_drive_errors()
        if cleared:
            response.success, response.message = False, cleared
            return response
        rejected = (await self._direct(Request(event=Event.RESET, build=None), 5.0)).rejected
        response.success = not rejected
        response.message = rejected or f'reset: mode {self.machine.mode.name}'
        return response

    async def _clear_drive_errors(self) -> str:
        """In FAULT/ESTOP, clear latched drive errors (the e-stop latch) through the driver.

        Returns '' when nothing had to be cleared or it cleared, else why not (the next step).
        """
        if self.machine.mode not in (Mode.FAULT, Mode.ESTOP):
            return ''
        obs = self.last_obs
        faulted = [name for name, finger in (obs.fingers.items() if obs is not None else ())
                   if finger.link is Link.FAULT]
        client = self.sender.clear_client
        if not faulted and self.machine.mode is not Mode.ESTOP:
            return ''
        if not client.service_is_ready():
            if not faulted:
                return ''
            return (f'reset: {client.srv_name} is not available to clear the drive errors of '
                    f'finger {", ".join(faulted)}: check that the turnbuckle node runs')
        still: list[str] = []
        for _attempt in range(CLEAR_ATTEMPTS):
            refused = await self._call_clear(client)
            if refused:
                return refused
            still = await self._settled_without_drive_errors()
            if not still:
                return ''
            if still == ['(no fresh report)']:
                return (f'reset: the finger drives did not report within {CLEAR_WAIT_S:.1f} s '
                        'after clearing their errors: check the CAN bus and the turnbuckle node, '
                        'then call reset again')
            # An e-stop error that reached the drive after the clear (a busy bus): clear again.
            self.get_logger().warning(f'reset: finger {", ".join(still)} drive errors came '
                                      'back after the clear; clearing again')
        obs = self.last_obs
        details = '; '.join(f'{n}: {obs.fingers[n].detail}' for n in still
                            if obs is not None and n in obs.fingers)
        return (f'reset: the drive errors of finger {", ".join(still)} did not clear after '
                f'{CLEAR_ATTEMPTS} clears ({details}): check the drive (power, motor, encoder), '
                'then call reset again')

    async def _call_clear(self, client: Any) -> str:
        """Call ``clear_errors``; '' once it answered success, else the refusal's next step."""
        future = client.call_async(Trigger.Request())
        await wait_for(self, future, CLEAR_WAIT_S)
        answer = future.result() if future.done() and future.exception() is None else None
        if answer is None:
            return (f'reset: {client.srv_name} did not answer within {CLEAR_WAIT_S:.1f} s: '
                    'check the turnbuckle node')
        if not answer.success:
            return (f'reset: {client.srv_name} refused: {answer.message}; fix that, then call '
                    'reset again')
        self.get_logger().info(f'reset: {client.srv_name}: {answer.message}')
        return ''

    async def _settled_without_drive_errors(self) -> list[str]:
        """Wait until every drive reported without errors for CLEAR_SETTLE_S; [] then.

        Returns the fingers still (or again) in FAULT after CLEAR_WAIT_S.
        """
        cleared_at = time.monotonic()
        deadline = cleared_at + CLEAR_WAIT_S
        clean_since: float | None = None
        faulted: list[str] = []
        while time.monotonic() < deadline:
            obs = self.last_obs
            cables = self.topics.cable_state
            fresh = obs is not None and all(slot.at > cleared_at for slot in cables.values())
            faulted = [name for name, f in (obs.fingers.items() if obs is not None else ())
                       if f.link is Link.FAULT]
            now = time.monotonic()
            if fresh and not faulted:
                clean_since = now if clean_since is None else clean_since
                if now - clean_since >= CLEAR_SETTLE_S:
                    return []
            else:
                clean_since = None
            await sleep(self, 0.05)
        return faulted or ['(no fresh report)']

    async def _on_estop(self, _request: Trigger.Request, response: Trigger.Response) -> Any:
        request = await self._direct(Request(event=Event.ESTOP, build=None), 5.0)
        if request.rejected:
            response.success, response.message = False, request.rejected
            return response
        report = request.report
        if report is not None:
            await wait_for(self, report.done, CONFIRM_TIMEOUT_S + 1.0)
        response.success = report is not None and report.success
        text = report.text() if report is not None else 'no outputs were sent'
        if response.success:
            response.message = f'ESTOP: every device confirmed its safe state: {text}'
        else:
            missing = ', '.join(report.unconfirmed()) if report is not None else 'all'
            response.message = (f'ESTOP latched, but NOT every device confirmed its safe state '
                                f'({missing}): {text}; make those devices safe by hand (power '
                                'them off), then reset once they are back')
        return response

    async def _direct_command(self, command: Command) -> tuple[bool, str, Any]:
        """Run a direct command through the machine; (accepted, message, driver read-back)."""
        try:
            bh.check_command(self.rig, command)
        except JammingControlError as error:
            return False, str(error), None
        request = await self._direct(
            Request(event=Event.DIRECT_COMMAND, build=None, command=command),
            self.discovery_timeout_s + COMMAND_REPLY_TIMEOUT_S + _REPLY_MARGIN_S)
        if request.rejected:
            return False, request.rejected, None
        accepted, message, readback = request.reply
        if not accepted:
            return False, f'{_describe(command)} failed: {message}', None
        return True, message, readback

    async def _on_set_pressure(self, request: SetLinePressure.Request,
                         response: SetLinePressure.Response) -> Any:
        line = self.rig.lines.get(request.line)
        if line is None:
            response.accepted = False
            response.message = (f"unknown line '{request.line}': known lines are "
                                f"{', '.join(self.rig.lines)}")
            return response
        accepted, message, readback = await self._direct_command(
            SetPressure(line.regulator, float(request.setpoint_pa)))
        response.accepted = accepted
        if accepted:
            response.setpoint_pa = float(readback.setpoint_pa)  # read back from the device
            response.message = (f'{line.regulator} setpoint {readback.setpoint_pa / 1000.0:.2f} '
                                f'kPa (read back): {message}')
        else:
            response.message, response.setpoint_pa = message, math.nan
        return response

    async def _on_set_valve(self, request: SetValveState.Request,
                      response: SetValveState.Response) -> Any:
        if request.state not in VALVE or request.state == LineState.VALVE_UNKNOWN:
            response.accepted = False
            response.message = (f'unknown valve state {request.state}: use 1 (PRESSURIZE), '
                                '2 (HOLD) or 3 (VENT)')
            return response
        if request.line not in self.rig.lines:
            response.accepted = False
            response.message = (f"unknown line '{request.line}': known lines are "
                                f"{', '.join(self.rig.lines)}")
            return response
        accepted, message, readback = await self._direct_command(
            SetValve(request.line, VALVE[request.state]))
        response.accepted = accepted
        if accepted:
            response.state = int(readback.get(request.line, LineState.VALVE_UNKNOWN))
            shown = VALVE.get(response.state)
            response.message = (f'{request.line} valves {shown.name if shown else "UNKNOWN"} '
                                f'(read back): {message}')
        else:
            response.message, response.state = message, LineState.VALVE_UNKNOWN
        return response
