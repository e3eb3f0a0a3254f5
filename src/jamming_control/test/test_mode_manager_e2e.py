"""The mode manager end to end: the whole simulated stack, brought up once, driven by goals.

One ``jamming up --sim`` session (:class:`jamming_control.cli.up.Session`: sim_rig, every driver
node, the mode manager, each its own process started as ``ros2 run`` would) serves the whole
module; a :class:`~jamming_control.cli.ros_client.RosClient` sends the goals and the service
calls. The sim's ground truth (``sim/ground_truth``) is the judge: what the physical model says
happened, not what the mode manager believes.

Expected values are independent of the code under test: the paper's numbers (shape kept with
R^2 = 0.9835 >= 0.98 at 16 kPa / 85 kPa; the 25 mm ball pinched with jammed fingers, the
200 mm ball wrapped with soft ones), physical limits (a held object resists its weight
m g plus the rig's perturbation force; a vented chamber is at ambient; a straight actuator has
no bend) and the configured watchdog time (drivers go safe 1.0 s after the supervisor's last
heartbeat). Error tests pin the reason text the user reads.

Leak check: the module-scoped ``stack`` fixture is requested by every test (through ``rig``),
and pytest sets up higher-scoped fixtures before function-scoped ones, so its processes and
threads exist before the autouse ``no_leaks`` snapshot of each test and are torn down after the
last test's leak check. The client's thread pool is filled to its size at start (see
:meth:`Stack._fill_thread_pool`) so no worker thread appears in the middle of a test.

The last test kills the mode manager: it must stay last (tests after it fail at once, saying
so). Needs the built workspace (``make setup``) and takes about two minutes.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from system_stack import Topic, _wait

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / 'config' / 'rig_sim.yaml'

G = 9.81  # m/s^2
PAPER_R2 = 0.98  # the paper kept the shape with R^2 = 0.9835 (20 layers, 16 kPa, 85 kPa)
LOCK_ACTUATOR_PA = 16_000.0  # the paper's actuator pressure, gauge Pa
LOCK_VACUUM_PA = -85_000.0  # the paper's jamming vacuum, gauge Pa
NEAR_AMBIENT_PA = 2_000.0  # a vented chamber: within 2 % of an atmosphere of ambient
STRAIGHT_RAD = math.radians(1.0)  # an actuator that returned: bend below 1 deg
HOME_TOLERANCE_M = 0.001  # a slack cable: within 1 mm of its home travel
WATCHDOG_S = 1.0  # the drivers' watchdog_timeout_s in the generated parameters
HEARTBEAT_PERIOD_S = 0.1  # the mode manager's heartbeat (10 Hz)
# Pinch ball and wrap ball of the paper's demonstrations (diameter m, centre height m).
PINCH_BALL = (0.025, 0.06)
WRAP_BALL = (0.2, 0.11)
BALL_MASS_KG = 0.01
PERTURBATION_N = 0.5  # sim.perturbation_force_n of config/rig_sim.yaml

STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6
AXIS_IDLE, AXIS_CLOSED_LOOP = 1, 8
VALVE_PRESSURIZE, VALVE_HOLD, VALVE_VENT = 1, 2, 3
SAFE_VALVES = {'finger_left': VALVE_HOLD, 'finger_right': VALVE_HOLD, 'lock': VALVE_HOLD,
               'actuator': VALVE_VENT}  # lines.<name>.safe_state of config/rig_sim.yaml
FINGERS = ('left', 'right')
FINGER_LINES = ('finger_left', 'finger_right')


class Stack:
    """The brought-up session, a RosClient, standing subscriptions and action clients."""

    def __init__(self, session: Any, ros: Any) -> None:
        # The product's client: rclpy 7.1's ActionClient can drop a goal response (#1123).
        from jamming_control.cli.ros_client import RaceFreeActionClient as ActionClient
        from jamming_control.nodes.driver_base import LATCHED_QOS
        from std_msgs.msg import Header

        from jamming_interfaces.action import Grasp, Jam, Release, ShapeLock
        from jamming_interfaces.msg import (
            CableState,
            GrasperState,
            LineState,
            SimGroundTruth,
            ValveBankState,
        )

        self.session = session
        self.ros = ros
        self.rig = session.description
        node = ros.node
        self.state = Topic(node, GrasperState, 'grasper_state', LATCHED_QOS)
        self.truth = Topic(node, SimGroundTruth, 'sim/ground_truth', 10)
        self.regulators = {name: Topic(node, LineState, f'{name}/state', 10)
                           for name in ('vacuum_regulator', 'pressure_regulator')}
        self.valves = Topic(node, ValveBankState, 'valves/state', 10)
        self.cables = Topic(node, CableState, 'turnbuckles/cable_states', 50)
        self.heartbeat = Topic(node, Header, 'jamming/heartbeat', 10)
        self.actions = {name: ActionClient(node, action_type, name) for name, action_type in (
            ('jam', Jam), ('shape_lock', ShapeLock), ('grasp', Grasp), ('release', Release))}
        self.object_moved = False
        self.unplugged: set[str] = set()
        self._fill_thread_pool()
        for name, client in self.actions.items():
            assert client.wait_for_server(timeout_sec=20.0), f'action {name} is not available'
        for topic in (self.state, self.truth, self.valves, self.cables, self.heartbeat,
                      *self.regulators.values()):
            topic.fresh(20.0)

    def _fill_thread_pool(self) -> None:
        """Start every worker thread of the client's executor now, not during a test.

        A MultiThreadedExecutor starts its pool's threads lazily, one more whenever callbacks
        overlap; the per-test leak check would report such a late thread. Tasks that wait for
        each other at a barrier make the pool start all of them at once.
        """
        workers = self.ros.executor._executor._max_workers
        barrier = threading.Barrier(workers, timeout=10.0)
        tasks = [self.ros.executor.create_task(barrier.wait) for _ in range(workers)]
        deadline = time.monotonic() + 10.0
        while not all(task.done() for task in tasks):
            assert time.monotonic() < deadline, 'the client thread pool did not fill'
            time.sleep(0.01)

    # ------------------------------------------------------------------ processes
    def process(self, name: str) -> Any:
        return next(p for p in self.session.bring.started if p.name == name)

    # ------------------------------------------------------------------ goals
    def start(self, action: str, goal: Any) -> tuple[Any, Any]:
        """Send a goal; return (goal handle, result future). The node accepts every goal."""
        handle = _wait(self.actions[action].send_goal_async(goal), 10.0, f'{action} goal')
        assert handle.accepted, f'{action} did not accept the goal'
        return handle, handle.get_result_async()

    @staticmethod
    def outcome(started: tuple[Any, Any], timeout: float = 60.0) -> tuple[int, Any, float]:
        """Wait for a started goal: (status, result, seconds since the call)."""
        t0 = time.monotonic()
        wrapped = _wait(started[1], timeout, 'goal result')
        return wrapped.status, wrapped.result, time.monotonic() - t0

    def goal(self, action: str, goal: Any, timeout: float = 60.0) -> tuple[int, Any, float]:
        t0 = time.monotonic()
        status, result, _ = self.outcome(self.start(action, goal), timeout)
        return status, result, time.monotonic() - t0

    def call(self, srv_type: Any, name: str, request: Any) -> Any:
        return self.ros.call(srv_type, name, request, timeout=10.0)

    # ------------------------------------------------------------------ state
    def mode(self) -> str:
        return str(self.state.fresh().mode_name)

    def wait_mode(self, mode: str, timeout: float = 10.0) -> Any:
        return self.state.wait_for(lambda m: m.mode_name == mode, timeout,
                                   what=f'mode {mode}')[1]

    def gauge(self, truth: Any) -> dict[str, float]:
        """Chamber gauge pressures of the sim's ground truth, by line (Pa)."""
        return {name: p - truth.ambient_pressure_pa
                for name, p in zip(truth.line_names, truth.chamber_pressures_pa, strict=True)}

    def cable_states(self, timeout: float = 5.0) -> dict[str, Any]:
        """A fresh CableState of every finger."""
        since = time.monotonic()
        found: dict[str, Any] = {}

        def complete(msg: Any) -> bool:
            found[msg.finger] = msg
            return all(f in found for f in FINGERS)

        self.cables.wait_for(complete, timeout, since, what='every finger')
        return found

    def travels(self) -> dict[str, float]:
        return {name: msg.cable_travel_m for name, msg in self.cable_states().items()}

    def valve_states(self) -> dict[str, int]:
        return {line.line: line.state for line in self.valves.fresh().lines}

    # ------------------------------------------------------------------ rig set-up
    def set_object(self, diameter_m: float, height_m: float) -> Any:
        from jamming_interfaces.srv import SetSimObject

        return self.call(SetSimObject, 'sim/set_object', SetSimObject.Request(
            shape='ball', diameter_m=diameter_m, position_m=[0.0, height_m, 0.0],
            mass_kg=BALL_MASS_KG))

    def inject(self, target: str, fault: str) -> Any:
        from jamming_interfaces.srv import InjectFault

        response = self.call(InjectFault, 'sim/inject_fault',
                             InjectFault.Request(target=target, fault=fault))
        if response.accepted and fault == 'unplug':
            self.unplugged.add(target)
        elif response.accepted and fault == 'replug':
            self.unplugged.discard(target)
        return response

    def release(self) -> tuple[int, Any, float]:
        from jamming_interfaces.action import Release

        return self.goal('release', Release.Goal())

    def reset(self) -> Any:
        from std_srvs.srv import Trigger

        return self.call(Trigger, 'reset', Trigger.Request())

    def make_soft(self) -> None:
        """Bring the rig back to SOFT (replug, reset, release, default object) after a test."""
        for target in sorted(self.unplugged):
            self.inject(target, 'replug')
        if self.unplugged:
            raise AssertionError(f'could not replug {", ".join(sorted(self.unplugged))}')
        mode = self.mode()
        if mode in ('FAULT', 'ESTOP'):
            deadline = time.monotonic() + 15.0
            while not self.reset().success:  # the drivers may still be reconnecting
                assert time.monotonic() < deadline, 'reset kept being refused'
                time.sleep(0.5)
        if mode != 'SOFT' or max(abs(t) for t in self.travels().values()) > HOME_TOLERANCE_M:
            status, result, _ = self.release()
            assert status == STATUS_SUCCEEDED, result.message
        self.wait_mode('SOFT')
        if self.object_moved:
            response = self.set_object(*PINCH_BALL)
            assert response.accepted, response.message
            self.object_moved = False


@pytest.fixture(scope='module')
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    """The simulated stack, up once for the module (about 6 s), stopped at its end."""
    from jamming_control.cli import up
    from jamming_control.cli.ros_client import RosClient

    base = tmp_path_factory.mktemp('mode_manager_e2e')
    args = argparse.Namespace(sim=True, config=str(CONFIG), record=False,
                              bag_dir=str(base / 'bags'), run_dir=str(base / 'run'),
                              log_dir=str(base / 'logs'), exit_after=0.0)
    with up.Session(args) as session:
        assert session.mode == 'SOFT', f'the stack came up in mode {session.mode}'
        with RosClient('mode_manager_e2e') as ros:
            yield Stack(session, ros)


@pytest.fixture
def rig(stack: Stack) -> Iterator[Stack]:
    """The stack in mode SOFT with the 25 mm ball; made SOFT again afterwards."""
    manager = stack.process('mode_manager')
    if not manager.alive():
        pytest.fail('the mode manager of this module was killed (the watchdog test must run '
                    'last)')
    stack.wait_mode('SOFT', 15.0)
    yield stack
    if manager.alive():
        stack.make_soft()


def assert_held(rig: Stack) -> Any:
    truth = rig.truth.fresh()
    weight_and_perturbation = BALL_MASS_KG * G + PERTURBATION_N  # 0.598 N
    assert truth.grasp_held
    assert truth.holding_force_n > weight_and_perturbation
    return truth


# ------------------------------------------------------------------------------- shape lock


def test_a_shape_lock_at_16_kpa_and_85_kpa_keeps_the_shape_and_unlocking_lets_it_return(
        rig: Stack) -> None:
    from jamming_interfaces.action import ShapeLock

    status, result, seconds = rig.goal('shape_lock', ShapeLock.Goal(
        actuator_pressure_pa=LOCK_ACTUATOR_PA, vacuum_pa=LOCK_VACUUM_PA))
    print(f'shape lock {seconds:.1f} s: {result.message}; R^2 {result.shape_retention_r2:.4f}')
    assert status == STATUS_SUCCEEDED, result.message
    assert result.shape_retention_r2 >= PAPER_R2
    assert abs(result.vacuum_pa - LOCK_VACUUM_PA) <= 3_000.0
    assert abs(result.actuator_pressure_pa) <= NEAR_AMBIENT_PA  # the actuator was vented
    truth = rig.truth.fresh()
    gauge = rig.gauge(truth)
    assert abs(gauge['lock'] - LOCK_VACUUM_PA) <= 3_000.0
    assert abs(gauge['actuator']) <= NEAR_AMBIENT_PA
    assert truth.shape_retention_r2 >= PAPER_R2
    # A straight actuator compared with a straight arc would score 1 too: it must be bent.
    assert truth.actuator_bend_angle_rad > math.radians(30.0)
    assert rig.mode() == 'LOCKED'

    status, result, seconds = rig.goal('shape_lock', ShapeLock.Goal(unlock=True))
    assert status == STATUS_SUCCEEDED, result.message
    assert rig.mode() == 'SOFT'
    _, truth = rig.truth.wait_for(lambda t: abs(t.actuator_bend_angle_rad) < STRAIGHT_RAD,
                                  5.0, what='the actuator straight again')
    assert truth.shape_retention_r2 < 0.5


def test_a_shape_lock_without_vacuum_does_not_keep_the_shape(rig: Stack) -> None:
    from jamming_interfaces.action import ShapeLock
    from jamming_interfaces.msg import LineState
    from jamming_interfaces.srv import SetLinePressure, SetValveState

    # A lock goal with a vacuum that does not jam is refused before anything moves.
    status, result, _ = rig.goal('shape_lock', ShapeLock.Goal(
        actuator_pressure_pa=LOCK_ACTUATOR_PA, vacuum_pa=-1.0))
    assert status == STATUS_ABORTED
    assert result.message == ('vacuum_pa -0.0 kPa does not jam the structure (jammed means at '
                              'most -60.0 kPa): a shape lock needs a vacuum that jams')
    # So the lock sequence runs by hand, through the direct services, with the jamming step
    # left out: pressurize the actuator to 16 kPa, let it bend, vent it. Nothing jams the
    # laminate, and the elastomer springs back as the actuator vents.
    started = time.monotonic()
    for srv_type, name, request in (
            (SetLinePressure, 'set_line_pressure',
             SetLinePressure.Request(line='actuator', setpoint_pa=LOCK_ACTUATOR_PA)),
            (SetValveState, 'set_line_valve',
             SetValveState.Request(line='actuator', state=LineState.VALVE_PRESSURIZE))):
        response = rig.call(srv_type, name, request)
        assert response.accepted, response.message
    rig.truth.wait_for(lambda t: abs(t.actuator_bend_angle_rad) > math.radians(60.0), 15.0,
                       since=started, what='the actuator bent by the 16 kPa')
    time.sleep(1.0)  # the lock's settle time
    for srv_type, name, request in (
            (SetValveState, 'set_line_valve',
             SetValveState.Request(line='actuator', state=LineState.VALVE_VENT)),
            (SetLinePressure, 'set_line_pressure',
             SetLinePressure.Request(line='actuator', setpoint_pa=0.0))):
        response = rig.call(srv_type, name, request)
        assert response.accepted, response.message
    rig.truth.wait_for(lambda t: abs(t.actuator_bend_angle_rad) < STRAIGHT_RAD, 10.0,
                       what='the actuator straight again')
    truth = rig.truth.fresh()
    print(f'shape lock without vacuum (by hand): R^2 {truth.shape_retention_r2:.4f}')
    assert abs(rig.gauge(truth)['lock']) <= NEAR_AMBIENT_PA
    assert truth.shape_retention_r2 < 0.5


# ------------------------------------------------------------------------------- grasps


def test_a_pinch_holds_the_25_mm_ball_against_its_weight_and_the_perturbation(
        rig: Stack) -> None:
    from jamming_interfaces.action import Grasp

    status, result, seconds = rig.goal('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
    print(f'pinch {seconds:.1f} s: {result.message}')
    assert status == STATUS_SUCCEEDED, result.message
    assert result.final_mode == 'GRASP_HOLD'
    truth = assert_held(rig)
    assert abs(truth.object_diameter_m - PINCH_BALL[0]) < 1e-9
    gauge = rig.gauge(truth)
    for line in FINGER_LINES:  # jammed: the paper's 85 kPa of vacuum
        assert abs(gauge[line] - LOCK_VACUUM_PA) <= 5_000.0
    assert rig.mode() == 'GRASP_HOLD'


def test_a_pinch_with_a_vacuum_that_does_not_jam_is_refused_before_anything_moves(
        rig: Stack) -> None:
    from jamming_interfaces.action import Grasp

    before = rig.travels()
    status, result, _ = rig.goal('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH,
                                                     vacuum_pa=-40_000.0))
    assert status == STATUS_ABORTED
    assert re.fullmatch(r'vacuum_pa -40\.0 kPa does not jam the fingers \(jammed means at most '
                        r'-60\.0 kPa\): a pinch needs jammed fingers', result.message)
    assert result.final_mode == 'SOFT'
    assert rig.mode() == 'SOFT'
    gauge = rig.gauge(rig.truth.fresh())
    assert all(abs(gauge[line]) <= NEAR_AMBIENT_PA for line in FINGER_LINES)
    after = rig.travels()
    assert all(abs(after[f] - before[f]) < 0.0002 for f in FINGERS)


def test_a_pinch_refuses_to_tension_fingers_that_are_not_jammed(rig: Stack) -> None:
    from jamming_interfaces.action import Grasp

    # -61 kPa passes the goal check (at most -60 kPa), but the pump-down counts as reached
    # within its 3 kPa tolerance, at -58 kPa: not jammed yet. The interlock must refuse.
    status, result, _ = rig.goal('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH,
                                                     vacuum_pa=-61_000.0))
    print(f'pinch at -61 kPa: {result.message}')
    assert status == STATUS_ABORTED
    assert re.fullmatch(
        r'pinch refuses to tension unjammed fingers: finger (left|right) \(finger_(left|right) '
        r'at -(5[89]|60)\.\d kPa\)(, finger (left|right) \(finger_(left|right) at '
        r'-(5[89]|60)\.\d kPa\))?; jammed means at most -60\.0 kPa', result.message)
    assert result.final_mode == 'HOLD'
    assert rig.mode() == 'HOLD'
    travels = rig.travels()
    assert all(abs(travels[f]) < HOME_TOLERANCE_M for f in FINGERS)  # never tensioned
    gauge = rig.gauge(rig.truth.fresh())
    assert all(-63_000.0 <= gauge[line] <= -55_000.0 for line in FINGER_LINES)


def test_a_wrap_holds_the_200_mm_ball_without_vacuum(rig: Stack) -> None:
    from jamming_interfaces.action import Grasp

    response = rig.set_object(*WRAP_BALL)
    rig.object_moved = True
    assert response.accepted, response.message
    status, result, seconds = rig.goal('grasp', Grasp.Goal(grasp_type=Grasp.Goal.WRAP))
    print(f'wrap {seconds:.1f} s: {result.message}')
    assert status == STATUS_SUCCEEDED, result.message
    assert result.final_mode == 'GRASP_HOLD'
    truth = assert_held(rig)
    assert abs(truth.object_diameter_m - WRAP_BALL[0]) < 1e-9
    gauge = rig.gauge(truth)
    assert all(abs(gauge[line]) <= NEAR_AMBIENT_PA for line in FINGER_LINES)  # no vacuum
    assert rig.mode() == 'GRASP_HOLD'


def test_release_after_a_pinch_vents_every_line_and_slackens_the_cables(rig: Stack) -> None:
    from jamming_interfaces.action import Grasp

    status, result, _ = rig.goal('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
    assert status == STATUS_SUCCEEDED, result.message
    assert max(rig.travels().values()) > 0.002  # the cables were pulled

    status, result, seconds = rig.release()
    print(f'release {seconds:.1f} s: {result.message}')
    assert status == STATUS_SUCCEEDED, result.message
    assert result.message == 'released: cables relaxed, lines vented'
    assert rig.mode() == 'SOFT'
    truth = rig.truth.fresh()
    gauge = rig.gauge(truth)
    assert set(gauge) == {'finger_left', 'finger_right', 'lock', 'actuator'}
    assert all(abs(p) <= NEAR_AMBIENT_PA for p in gauge.values()), gauge
    assert not truth.grasp_held
    travels = rig.travels()
    assert all(abs(travels[f]) <= HOME_TOLERANCE_M for f in FINGERS), travels
    for topic in rig.regulators.values():
        topic.wait_for(lambda m: m.setpoint_pa == 0.0, 2.0, what='setpoint 0 Pa')
    assert all(state == VALVE_VENT for state in rig.valve_states().values())


def test_the_drivers_take_every_command_of_the_mode_manager_stamped_and_refuse_none_as_stale(
        rig: Stack) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from jamming_interfaces.action import Grasp

    diagnostics = Topic(rig.ros.node, DiagnosticArray, '/diagnostics', 50)
    status, result, _ = rig.goal('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
    assert status == STATUS_SUCCEEDED, result.message
    status, result, _ = rig.release()
    assert status == STATUS_SUCCEEDED, result.message
    since = time.monotonic()
    values = {}
    for name in ('vacuum_regulator', 'pressure_regulator', 'valves', 'turnbuckles'):
        _, msg = diagnostics.wait_for(lambda m, n=name: any(
            s.name.startswith(f'{n}:') for s in m.status), 5.0, since, f'{name} diagnostics')
        status_of = next(s for s in msg.status if s.name.startswith(f'{name}:'))
        values[name] = {kv.key: kv.value for kv in status_of.values}
    print('\ncommands at the drivers (stamped accepted / unstamped / refused stale, oldest '
          'accepted age, clock offset): ' + '; '.join(
              f"{n} {v['commands_stamped_accepted']}/{v['commands_unstamped']}/"
              f"{v['commands_refused_stale']}, {v['oldest_accepted_age_s']} s, "
              f"{v['clock_offset_s']} s" for n, v in values.items()))
    for name, v in values.items():
        # Only the mode manager commands the drivers here, and it stamps every command.
        assert v['commands_unstamped'] == '0', (name, v)
        assert v['commands_refused_stale'] == '0', (name, v['last_stale_refusal'])
        # One host: the offset is the fastest heartbeat's delivery, well under the limit.
        assert 0.0 <= float(v['clock_offset_s']) < 0.5, (name, v['clock_offset_s'])
    for name in ('vacuum_regulator', 'valves', 'turnbuckles'):  # what a pinch commands
        assert int(values[name]['commands_stamped_accepted']) > 0, (name, values[name])
        assert float(values[name]['oldest_accepted_age_s']) < WATCHDOG_S


# ------------------------------------------------------------------------------- one at a time


def test_a_second_goal_while_a_shape_lock_runs_is_rejected_with_the_reason(
        rig: Stack) -> None:
    from jamming_interfaces.action import Jam, ShapeLock
    from jamming_interfaces.srv import SetValveState

    running = rig.start('shape_lock', ShapeLock.Goal())
    rig.wait_mode('LOCKING')
    status, result, _ = rig.goal('jam', Jam.Goal(vacuum_pa=-50_000.0))
    assert status == STATUS_ABORTED
    assert result.message == ("behaviour 'shape_lock' is running (mode LOCKING): wait for it "
                              'to finish, cancel it, or send Release')
    response = rig.call(SetValveState, 'set_line_valve',
                        SetValveState.Request(line='finger_left', state=VALVE_PRESSURIZE))
    assert not response.accepted
    assert response.message == 'shape_lock is running: cancel it or send a release first'
    assert rig.mode() == 'LOCKING'  # the running lock was not disturbed
    status, result, _ = rig.outcome(running)
    assert status == STATUS_SUCCEEDED, result.message
    assert rig.mode() == 'LOCKED'


def test_release_preempts_a_running_shape_lock(rig: Stack) -> None:
    from jamming_interfaces.action import ShapeLock

    running = rig.start('shape_lock', ShapeLock.Goal())
    rig.state.wait_for(lambda m: m.phase in ('settle', 'jam'), 15.0, what='the lock jamming')
    status, result, _ = rig.release()
    assert status == STATUS_SUCCEEDED, result.message
    lock_status, lock_result, _ = rig.outcome(running, 5.0)
    assert lock_status == STATUS_ABORTED
    assert re.fullmatch(r"shape_lock aborted during phase '(settle|jam)': preempted by release",
                        lock_result.message), lock_result.message
    assert rig.mode() == 'SOFT'
    gauge = rig.gauge(rig.truth.fresh())
    assert all(abs(p) <= NEAR_AMBIENT_PA for p in gauge.values()), gauge


# ------------------------------------------------------------------------------- cancel


def test_cancelling_a_pinch_mid_tension_stops_the_cables_and_leaves_hold(rig: Stack) -> None:
    from jamming_interfaces.action import Grasp

    running = rig.start('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
    rig.state.wait_for(lambda m: m.phase == 'tension', 15.0, what='phase tension')
    rig.cables.wait_for(lambda m: m.cable_travel_m > 0.0005, 5.0, what='a cable moving')
    _wait(running[0].cancel_goal_async(), 5.0, 'cancel')
    status, result, _ = rig.outcome(running, 10.0)
    assert status == STATUS_CANCELED, result.message
    assert result.message == ("pinch cancelled during phase 'tension': cables stopped (left, "
                              'right), valves on HOLD (finger_left, finger_right); mode HOLD')
    assert result.final_mode == 'HOLD'
    assert rig.mode() == 'HOLD'
    valves = rig.valve_states()
    assert valves['finger_left'] == valves['finger_right'] == VALVE_HOLD
    first = rig.travels()
    time.sleep(1.0)  # at the grasp speed of 5 mm/s a moving cable would travel 5 mm
    second = rig.travels()
    for finger in FINGERS:
        assert abs(second[finger] - first[finger]) < 0.0002, (finger, first, second)
    # Stopped short of where a completed pinch of the ball ends (about 7.7 mm of cable).
    assert max(second.values()) < 0.007, second


# ------------------------------------------------------------------------------- faults


def test_a_regulator_unplugged_mid_pinch_aborts_the_goal_and_faults_the_rig_until_reset(
        rig: Stack) -> None:
    from jamming_interfaces.action import Grasp

    running = rig.start('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
    rig.state.wait_for(lambda m: m.phase == 'jam', 15.0, what='phase jam')
    rig.truth.wait_for(lambda t: rig.gauge(t)['finger_left'] < -20_000.0, 10.0,
                       what='the finger line pumping down')
    response = rig.inject('vacuum_regulator', 'unplug')
    assert response.accepted, response.message
    status, result, seconds = rig.outcome(running, 15.0)
    print(f'unplug -> goal end {seconds:.2f} s: {result.message}')
    assert status == STATUS_ABORTED
    # The driver's own report (its port is gone: reconnecting) with its cause, not a silence.
    assert re.fullmatch(r"pinch aborted during phase 'jam': driver lost: vacuum_regulator "
                        r'CONNECTING \(.+\)', result.message), result.message
    assert result.final_mode == 'FAULT'
    state = rig.wait_mode('FAULT')
    assert re.fullmatch(r'driver lost: vacuum_regulator CONNECTING \(.+\)', state.fault), \
        state.fault
    # The configured safe states: finger and lock lines held, the actuator vented.
    rig.valves.wait_for(lambda m: {v.line: v.state for v in m.lines} == SAFE_VALVES, 5.0,
                        what='every line in its safe state')
    refused = rig.reset()
    assert not refused.success
    assert re.fullmatch(r'not every driver is ready: vacuum_regulator is CONNECTING \(.+\); '
                        r'wait for the reconnection \(the driver retries\) or check the device',
                        refused.message), \
        refused.message
    assert rig.mode() == 'FAULT'

    response = rig.inject('vacuum_regulator', 'replug')
    assert response.accepted, response.message
    rig.regulators['vacuum_regulator'].wait_for(lambda m: m.connection.state == 2, 20.0,
                                                what='vacuum_regulator reconnected')
    deadline = time.monotonic() + 10.0
    while not (reset := rig.reset()).success:
        assert time.monotonic() < deadline, reset.message
        time.sleep(0.3)
    assert reset.message == 'reset: mode HOLD'
    state = rig.wait_mode('HOLD')
    assert state.fault == ''
    status, result, _ = rig.release()
    assert status == STATUS_SUCCEEDED, result.message
    assert rig.mode() == 'SOFT'


# ------------------------------------------------------------------------------- watchdog (last)


def test_killing_the_mode_manager_takes_every_driver_to_its_safe_state_within_the_watchdog_time(
        rig: Stack) -> None:
    from jamming_interfaces.action import Grasp
    from jamming_interfaces.srv import SetLinePressure, SetValveState

    # Nothing safe: a pinch holds the ball (-85 kPa, cables under tension, finger inlets open)
    # and the actuator is inflating (10 kPa, inlet open).
    status, result, _ = rig.goal('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
    assert status == STATUS_SUCCEEDED, result.message
    response = rig.call(SetLinePressure, 'set_line_pressure',
                        SetLinePressure.Request(line='actuator', setpoint_pa=10_000.0))
    assert response.accepted, response.message
    response = rig.call(SetValveState, 'set_line_valve',
                        SetValveState.Request(line='actuator', state=VALVE_PRESSURIZE))
    assert response.accepted, response.message
    rig.regulators['pressure_regulator'].wait_for(lambda m: m.setpoint_pa > 9_000.0, 5.0)
    rig.valves.wait_for(lambda m: {v.line: v.state for v in m.lines}['actuator']
                        == VALVE_PRESSURIZE, 5.0)
    assert rig.regulators['vacuum_regulator'].fresh().setpoint_pa < -80_000.0
    assert all(m.axis_state == AXIS_CLOSED_LOOP for m in rig.cable_states().values())

    manager = rig.process('mode_manager')
    killed = time.monotonic()
    os.kill(manager.pid, signal.SIGKILL)
    manager.process.wait(5.0)
    last_beat = rig.heartbeat.last_before(killed + 0.05)
    assert last_beat is not None
    beat = last_beat[0]

    def safe_valves(msg: Any) -> bool:
        return {v.line: v.state for v in msg.lines} == SAFE_VALVES

    safe_at = {
        'vacuum_regulator setpoint 0 Pa': rig.regulators['vacuum_regulator'].wait_for(
            lambda m: m.setpoint_pa == 0.0, 5.0, killed)[0],
        'pressure_regulator setpoint 0 Pa': rig.regulators['pressure_regulator'].wait_for(
            lambda m: m.setpoint_pa == 0.0, 5.0, killed)[0],
        'valves in their safe states': rig.valves.wait_for(safe_valves, 5.0, killed)[0],
    }
    for finger in FINGERS:
        safe_at[f'finger {finger} drive idle'] = rig.cables.wait_for(
            lambda m, f=finger: m.finger == f and m.axis_state == AXIS_IDLE, 5.0, killed)[0]
    late_beats = [t for t, _m in rig.heartbeat.history if t > killed + 0.05]
    assert not late_beats
    print(f'\nlast heartbeat {killed - beat:.3f} s before the kill; drivers safe after:')
    for what, stamp in safe_at.items():
        print(f'  {what:<34} {stamp - beat:.3f} s after the last heartbeat '
              f'({stamp - killed:.3f} s after the kill)')
    for what, stamp in safe_at.items():
        reaction = stamp - beat
        # Not before the watchdog time (less one heartbeat period of slack for the arrival
        # jitter of the last heartbeat), and within it plus a loaded machine's latencies:
        # the 50 ms watchdog check, the serial/CAN command and the next state publication.
        assert WATCHDOG_S - HEARTBEAT_PERIOD_S <= reaction <= WATCHDOG_S + 1.0, (what, reaction)
    gauge = rig.gauge(rig.truth.fresh())
    for line in FINGER_LINES:  # HOLD keeps the vacuum in the fingers
        assert gauge[line] < -60_000.0
