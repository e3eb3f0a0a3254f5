"""``characterize`` node: the ``/characterize`` action, and the ROS rig port it and the CLI use.

:class:`RosRigPort` is the :class:`~jamming_control.characterize.engine.RigPort` over ROS. It
commands the rig ONLY through the mode manager's interlocked services ``set_line_pressure`` and
``set_line_valve``, its ``release`` action (to make safe), and the turnbuckle driver's
``turnbuckles/move_cable`` action (travel mode); every interlock of the mode manager and the
drivers' limits stay in force, and a refusal stops the run with the refusal's message. It
measures from ``valves/state`` (each line's chamber sensor, ``ValveState.chamber_pressure_pa``)
and ``<regulator>/state`` (the regulator's reading), each sample at its header stamp (the
valve node's clock when it published the sweep; system time, as the port's own clock).
A cable point is read from ``turnbuckles/cable_states`` once the drive has settled after its
move (:mod:`~jamming_control.characterize.settle`: the samples stamped after the move ended,
over their newest 60 ms, vary by at most 0.01 N and 5 um), as the mean (travel, tension) of
that window; a drive still not settled after ``max_wait_s`` gives the mean of its newest
window, with a warning, and one that sends no ``cable_states`` at all after the move stops
the run (``CharacterizeError`` naming the finger).
A line whose chamber reading is invalid or older than ``stale_s`` is a lost device: the run
stops (``CharacterizeError`` naming it).

The node serves ``characterize`` (``jamming_interfaces/action/Characterize``) with feedback
(step, fraction, elapsed) and cancel; the result names the files written. Parameters:
``rig_description`` (path, read-only), ``out_dir`` (default folder, read-only). One goal at a
time (a second is rejected while one runs).

Threading: the port's calls block the calling thread and wait on futures completed by the
executor's other threads (a MultiThreadedExecutor is required; the CLI's RosClient spins one).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from jamming_sim.errors import JammingSimError
from jamming_sim.rig_description import RigDescription, load_rig_description
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from jamming_control.characterize.engine import LineTrace, lines_used, run
from jamming_control.characterize.errors import CancelledError, CharacterizeError
from jamming_control.characterize.protocol import default_protocol
from jamming_control.characterize.report import write_report
from jamming_control.characterize.settle import (
    CableSample,
    SettleSettings,
    newest_window,
    settled_reading,
    window_mean,
)
from jamming_control.cli.ros_client import RaceFreeActionClient
from jamming_control.errors import JammingControlError
from jamming_control.nodes.driver_base import run_node
from jamming_control.nodes.params import Params
from jamming_interfaces.action import MoveCable, Release
from jamming_interfaces.msg import CableState, LineState, ValveBankState
from jamming_interfaces.srv import SetLinePressure, SetValveState

VALVE_STATES = {'PRESSURIZE': LineState.VALVE_PRESSURIZE, 'HOLD': LineState.VALVE_HOLD,
                'VENT': LineState.VALVE_VENT}
ARM_ATTEMPTS = 3  # a move refused for an unconfirmed arm is sent again up to this many times
CABLE_POLL_S = 0.02  # how often a settling cable reading is looked at
CABLE_HISTORY = 200  # cable_states kept per finger (4 s at the drives' 50 Hz)
LATENCY_S = 0.1  # longest delivery delay of a reading after its stamp the port allows for


def _wait(future: Any, timeout: float, what: str) -> Any:
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise CharacterizeError(f'{what}: no answer within {timeout:g} s (is the stack up and '
                                'the mode manager ready? jamming up)')
    return future.result()


class RosRigPort:
    """The rig over ROS (see the module docstring). Construct, then use from one thread."""

    def __init__(self, node: Node, rig: RigDescription, stale_s: float | None = None,
                 valves: str = 'valves', turnbuckles: str = 'turnbuckles',
                 settle: SettleSettings | None = None) -> None:
        self.node = node
        self.rig = rig
        self.stale_s = rig.watchdog.observation_timeout_s if stale_s is None else stale_s
        self.settle = settle or SettleSettings()
        group = ReentrantCallbackGroup()
        self._lock = threading.Lock()
        self._samples: dict[str, LineTrace] = {n: LineTrace() for n in rig.lines}
        self._regulator: dict[str, float] = {}
        self._last_seen: dict[str, float] = {}
        self._cursor = time.time()
        node.create_subscription(ValveBankState, f'{valves}/state', self._on_valves, 20,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        for reg in rig.regulators:
            node.create_subscription(LineState, f'{reg}/state', self._on_regulator(reg), 20,
                                     callback_group=MutuallyExclusiveCallbackGroup())
        # finger: its newest cable_states as (header stamp s, travel m, tension N)
        self._cable: dict[str, deque[CableSample]] = {}
        node.create_subscription(CableState, f'{turnbuckles}/cable_states', self._on_cable, 20,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self._pressure = node.create_client(SetLinePressure, 'set_line_pressure',
                                            callback_group=group)
        self._valve = node.create_client(SetValveState, 'set_line_valve', callback_group=group)
        self._move = RaceFreeActionClient(node, MoveCable, f'{turnbuckles}/move_cable',
                                          callback_group=group)
        self._release = RaceFreeActionClient(node, Release, 'release', callback_group=group)

    # ------------------------------------------------------------------ measurements
    def _on_regulator(self, name: str) -> Any:
        def store(msg: LineState) -> None:
            if msg.valid:
                with self._lock:
                    self._regulator[name] = float(msg.measured_pa)
        return store

    def _on_valves(self, msg: ValveBankState) -> None:
        stamp = msg.header.stamp
        now = stamp.sec + 1e-9 * stamp.nanosec if stamp.sec > 0 else time.time()
        with self._lock:
            for v in msg.lines:
                if v.line in self._samples and v.chamber_pressure_valid:
                    reg = self.rig.lines[v.line].regulator
                    trace = self._samples[v.line]
                    trace.t.append(now)
                    trace.chamber_pa.append(float(v.chamber_pressure_pa))
                    trace.regulator_pa.append(self._regulator.get(reg, float('nan')))
                    self._last_seen[v.line] = now
                    if len(trace.t) > 4000:  # keep the buffer bounded between records
                        del trace.t[:2000], trace.chamber_pa[:2000], trace.regulator_pa[:2000]

    def _on_cable(self, msg: CableState) -> None:
        stamp = msg.header.stamp
        t = stamp.sec + 1e-9 * stamp.nanosec if stamp.sec > 0 else time.time()
        with self._lock:
            hist = self._cable.setdefault(msg.finger, deque(maxlen=CABLE_HISTORY))
            if hist and t <= hist[-1][0]:
                return  # out of order or repeated: the history stays in stamp order
            hist.append((t, float(msg.cable_travel_m), float(msg.cable_tension_n)))

    def now(self) -> float:
        """System clock (s), the clock of the drivers' header stamps."""
        return time.time()

    def wait_ready(self, lines: Sequence[str], timeout: float = 30.0) -> None:
        """Block until the services, actions and the readings of ``lines`` are there."""
        deadline = time.monotonic() + timeout
        for client, what in ((self._pressure, 'set_line_pressure'),
                             (self._valve, 'set_line_valve')):
            if not client.wait_for_service(timeout_sec=max(deadline - time.monotonic(), 0.1)):
                raise CharacterizeError(f'service {what} is not available (jamming up first)')
        for action, what in ((self._move, 'turnbuckles/move_cable'), (self._release, 'release')):
            if not action.wait_for_server(timeout_sec=max(deadline - time.monotonic(), 0.1)):
                raise CharacterizeError(f'action {what} is not available (jamming up first)')
        while time.monotonic() < deadline:
            with self._lock:
                missing = [n for n in lines if n not in self._last_seen]
            if not missing:
                self._cursor = time.time() - LATENCY_S
                return
            time.sleep(0.1)
        raise CharacterizeError(f'no chamber reading from {", ".join(missing)} within '
                                f'{timeout:g} s (valves/state): is the valve node up and '
                                'the sensor wired?')

    def record(self, lines: Sequence[str], duration_s: float) -> dict[str, LineTrace]:
        """Wait ``duration_s``; the samples of ``lines`` since the last record (blocks)."""
        time.sleep(max(duration_s, 0.0))
        # Samples arrive up to LATENCY_S after their stamp: the window ends that much before
        # now and the next one starts there, so none is lost or counted twice.
        end = time.time() - LATENCY_S
        start, self._cursor = self._cursor, end
        out: dict[str, LineTrace] = {}
        with self._lock:
            for n in lines:
                seen = self._last_seen.get(n, 0.0)
                if end + LATENCY_S - seen > self.stale_s:
                    raise CharacterizeError(f'line {n}: no valid chamber reading for '
                                            f'{end - seen:.1f} s (valve board or sensor lost); '
                                            'the run stops')
                tr = self._samples[n]
                keep = [i for i, t in enumerate(tr.t) if start <= t < end]
                out[n] = LineTrace([tr.t[i] for i in keep], [tr.chamber_pa[i] for i in keep],
                                   [tr.regulator_pa[i] for i in keep])
        return out

    # ------------------------------------------------------------------ commands
    def set_line_pressure(self, line: str, setpoint_pa: float) -> None:
        """``set_line_pressure`` of the mode manager. :raises CharacterizeError: refused."""
        reply = _wait(self._pressure.call_async(SetLinePressure.Request(
            line=line, setpoint_pa=float(setpoint_pa))), 10.0, 'set_line_pressure')
        if not reply.accepted:
            raise CharacterizeError(f'set_line_pressure {line} {setpoint_pa:.0f} Pa refused: '
                                    f'{reply.message}')

    def set_line_valve(self, line: str, state: str) -> None:
        """``set_line_valve`` of the mode manager. :raises CharacterizeError: refused."""
        reply = _wait(self._valve.call_async(SetValveState.Request(
            line=line, state=VALVE_STATES[state])), 10.0, 'set_line_valve')
        if not reply.accepted:
            raise CharacterizeError(f'set_line_valve {line} {state} refused: {reply.message}')

    def move_cable(self, finger: str, travel_m: float) -> tuple[float, float]:
        """``turnbuckles/move_cable`` in travel mode; returns the reported (travel, tension)."""
        goal = MoveCable.Goal(finger=finger, mode=MoveCable.Goal.MODE_TRAVEL,
                              target_travel_m=float(travel_m), max_speed_m_s=0.0,
                              stop_on_contact=False, timeout_s=0.0)
        for attempt in range(1, ARM_ATTEMPTS + 1):
            # stamped per attempt: the turnbuckles refuse a goal older than command_max_age_s
            goal.stamp = self.node.get_clock().now().to_msg()
            handle = _wait(self._move.send_goal_async(goal), 10.0, 'turnbuckles/move_cable')
            if not handle.accepted:
                raise CharacterizeError(f'move_cable {finger} to {travel_m * 1e3:.2f} mm '
                                        'rejected')
            result = _wait(handle.get_result_async(), 30.0, 'turnbuckles/move_cable').result
            if result.success:
                return self._settled_cable(finger)
            if 'no heartbeat confirming' not in result.message or attempt == ARM_ATTEMPTS:
                break
            # The drive did not confirm closed loop in time (a loaded host delays heartbeats):
            # arming is idempotent, so try again, and say so.
            self.node.get_logger().warning(f'move_cable {finger}: {result.message}; arming '
                                           f'again ({attempt}/{ARM_ATTEMPTS - 1})')
        raise CharacterizeError(f'move_cable {finger} to {travel_m * 1e3:.2f} mm failed: '
                                f'{result.message}')

    def _settled_cable(self, finger: str) -> tuple[float, float]:
        """(travel, tension) of ``finger`` once its drive settled after the move that just ended.

        Only samples stamped after the newest one received when the move's result came are
        used (that one was published before the move ended). Blocks up to
        ``settle.max_wait_s``.

        :raises CharacterizeError: no ``cable_states`` of ``finger`` after the move.
        """
        settle = self.settle
        with self._lock:
            hist = self._cable.get(finger)
            after = hist[-1][0] if hist else -math.inf
        deadline = time.monotonic() + settle.max_wait_s
        while True:
            time.sleep(CABLE_POLL_S)
            with self._lock:
                samples = [s for s in self._cable.get(finger, ()) if s[0] > after]
            reading = settled_reading(samples, settle)
            if reading is not None:
                return reading
            if time.monotonic() < deadline:
                continue
            if not samples:
                raise CharacterizeError(f'finger {finger}: no cable_states within '
                                        f'{settle.max_wait_s:g} s after its move (turnbuckle '
                                        'node or drive lost); the run stops')
            window = newest_window(samples, settle.window_s) or samples[-1:]
            travel, tension = window_mean(window)
            spread = max(s[2] for s in window) - min(s[2] for s in window)
            self.node.get_logger().warning(
                f'finger {finger}: cable reading not settled within {settle.max_wait_s:g} s '
                f'(tension spread {spread:.3f} N over the newest {len(window)} samples, '
                f'tolerance {settle.tension_tol_n:g} N); their mean is used')
            return travel, tension

    def make_safe(self, lines: Sequence[str], fingers: Sequence[str]) -> None:
        """The mode manager's ``release`` (cables home, lines vented); never raises.

        Tried up to ``ARM_ATTEMPTS`` times; each failure is logged.
        """
        for attempt in range(1, ARM_ATTEMPTS + 1):
            try:
                handle = _wait(self._release.send_goal_async(Release.Goal(keep_vacuum=False)),
                               10.0, 'release')
                result = _wait(handle.get_result_async(), 60.0, 'release').result
                if result.success:
                    return
                message = str(result.message)
            except Exception as error:  # best effort by contract: report, never raise here
                message = str(error)
            self.node.get_logger().error(f'release after the characterization failed '
                                         f'({attempt}/{ARM_ATTEMPTS}): {message}')


class CharacterizeNode(Node):
    """Serves ``characterize`` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('characterize')
        params = Params(self)
        path = params.string('rig_description', '', 'rig description YAML; read at start only')
        self.out_dir = params.string('out_dir', 'runs', 'default folder of the reports; a run '
                                     'goes to <out_dir>/characterize-<UTC time>')
        if not path:
            raise JammingControlError("parameter 'rig_description' is empty: give the rig "
                                      'description YAML (config/rig_sim.yaml, ...)')
        try:
            self.rig = load_rig_description(path)
        except JammingSimError as error:
            raise JammingControlError(str(error)) from error
        # Imported here, not at the top: the port (used by the CLI) must not need the action.
        from jamming_interfaces.action import Characterize  # noqa: PLC0415

        self.port = RosRigPort(self, self.rig)
        self._busy = threading.Lock()
        ActionServer(self, Characterize, 'characterize', execute_callback=self._execute,
                     goal_callback=self._on_goal,
                     cancel_callback=lambda _handle: CancelResponse.ACCEPT,
                     callback_group=ReentrantCallbackGroup())

    def _on_goal(self, _goal: Any) -> GoalResponse:
        return GoalResponse.REJECT if self._busy.locked() else GoalResponse.ACCEPT

    def _execute(self, handle: Any) -> Any:
        from jamming_interfaces.action import Characterize  # noqa: PLC0415

        result = Characterize.Result()
        if not self._busy.acquire(blocking=False):
            handle.abort()
            result.message = 'a characterization is already running'
            return result
        t0 = time.monotonic()
        try:
            goal = handle.request
            protocol = default_protocol(self.rig, list(goal.lines) or None,
                                        list(goal.fingers) or None)
            out = Path(goal.out_dir or Path(self.out_dir) / time.strftime(
                'characterize-%Y%m%d-%H%M%S', time.gmtime()))

            def progress(step: str, fraction: float) -> None:
                fb = Characterize.Feedback(step=step, fraction=float(fraction),
                                           elapsed_s=time.monotonic() - t0)
                handle.publish_feedback(fb)

            self.port.wait_ready(lines_used(self.rig, protocol))
            results = run(self.port, self.rig, protocol, progress,
                          lambda: bool(handle.is_cancel_requested))
            written = write_report(results, out)
            result.success = True
            result.report_path = str(out / 'characterization.md')
            result.calibration_path = str(out / 'calibration.yaml')
            result.message = (f'characterized {len(results.lines)} lines and '
                              f'{len(results.fingers)} fingers in {results.duration_s:.0f} s; '
                              f'{len(written)} files in {out}')
            handle.succeed()
        except CancelledError as error:
            result.message = str(error)
            handle.canceled()
        except JammingControlError as error:
            result.message = f'{error}; the rig was released (vented, cables home)'
            handle.abort()
        finally:
            self._busy.release()
        return result


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control characterize``."""
    return run_node(CharacterizeNode, args, multithreaded=True)


if __name__ == '__main__':
    raise SystemExit(main())
