"""Mode-manager overhead per behaviour, and its reaction to a fault, on the simulated stack.

One ``jamming up --sim`` session (:class:`jamming_control.cli.up.Session`) in a ROS domain of
its own; goals go through a :class:`~jamming_control.cli.ros_client.RosClient`.

1. Overhead: the paper's sequence (shape lock 16 kPa / 85 kPa, unlock, pinch of the 25 mm
   ball, release, wrap of the 200 mm ball, release), ``--rounds`` times. Each goal's wall time
   (send to result) is set against the physical waits the sim implies, written out from the rig
   description's documented time constants: a chamber fed through its valve is first order,
   ``tau = V / G`` (``G`` the supply or exhaust conductance), so a step of ``dp`` comes within
   ``tol`` after ``tau ln(|dp| / tol)``; a cable moves ``travel / speed`` (the travel the
   result reports, the configured grasp and release speeds), and a cable tensioned to ``T``
   gets there later by the drive's following lag: the sim's ODrive (a P position loop over a
   P velocity loop) runs ``(tau + d w) / (K_v K_p)`` rev behind its ramp under the load torque
   ``tau = T / (N/N m)`` at ``w`` rev/s (gains from :mod:`jamming_sim.rig.devices`); the shape
   lock's settle time is waited as configured. Ratio = wall time / physical time (1.00 = no
   overhead).
2. Fault reaction: ``--faults`` times, the vacuum regulator is unplugged (``sim/inject_fault``)
   while a pinch pumps the fingers down. From the service request (its reply is listed too:
   the driver may see the port vanish before the reply is back) to: the regulator driver's
   ``~/connection`` report leaving CONNECTED, the goal's abort, ``grasper_state`` in FAULT, and
   the safe-state command on the wire: the finger lines' valves read back from the relay board
   in HOLD (their configured safe state; they were PRESSURIZE). Ratio = reaction / the drivers'
   1.0 s watchdog (the last resort if the supervisor did not react) and / the 1.5 s observation
   timeout (the supervisor's own silence detection).

Run inside the workspace environment (``make bench``, or ``source scripts/env.sh``).

Usage: python bench/bench_mode_manager.py [--rounds 2] [--faults 5]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / 'tests'), str(ROOT / 'src' / 'jamming_control'),
                str(ROOT / 'src' / 'jamming_sim')]

import harness  # noqa: E402
from jamming_control.cli import up  # noqa: E402  (rclpy reads ROS_DOMAIN_ID at init: main() sets it)
from jamming_control.cli.ros_client import RosClient  # noqa: E402
from jamming_control.nodes.driver_base import LATCHED_QOS  # noqa: E402
from jamming_sim.rig import devices  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from jamming_interfaces.action import Grasp, Release, ShapeLock  # noqa: E402
from jamming_interfaces.msg import Connection, GrasperState, ValveBankState  # noqa: E402
from jamming_interfaces.srv import InjectFault, SetSimObject  # noqa: E402

CONFIG = ROOT / 'config' / 'rig_sim.yaml'
WATCHDOG_S = 1.0  # watchdog_timeout_s of the generated driver parameters
OBSERVATION_TIMEOUT_S = 1.5  # watchdog.observation_timeout_s of config/rig_sim.yaml
VALVE_HOLD, VALVE_PRESSURIZE = 2, 1
CONNECTED = 2


class Topic:
    """Every message of one topic with its arrival time (steady clock, s)."""

    def __init__(self, node: Any, msg_type: Any, name: str, qos: Any) -> None:
        self.history: deque[tuple[float, Any]] = deque(maxlen=5000)
        self.arrived = threading.Condition()
        self.name = name
        node.create_subscription(msg_type, name, self._store, qos)

    def _store(self, msg: Any) -> None:
        with self.arrived:
            self.history.append((time.monotonic(), msg))
            self.arrived.notify_all()

    def first(self, predicate: Callable[[Any], bool], since: float, timeout: float) -> float:
        """Arrival time of the first message at or after ``since`` that passes ``predicate``."""
        deadline = time.monotonic() + timeout
        with self.arrived:
            while True:
                for stamp, msg in self.history:
                    if stamp >= since and predicate(msg):
                        return stamp
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    raise RuntimeError(f'{self.name}: condition not seen within {timeout} s')
                self.arrived.wait(min(remaining, 0.1))

    def latest(self) -> Any:
        with self.arrived:
            return self.history[-1][1] if self.history else None


class Bench:
    def __init__(self, session: Any, ros: Any) -> None:
        self.rig = session.description
        self.ros = ros
        node = ros.node
        self.state = Topic(node, GrasperState, 'grasper_state', LATCHED_QOS)
        self.valves = Topic(node, ValveBankState, 'valves/state', 10)
        self.connection = Topic(node, Connection, 'vacuum_regulator/connection', LATCHED_QOS)
        self.actions = {name: ActionClient(node, action_type, name) for name, action_type in (
            ('shape_lock', ShapeLock), ('grasp', Grasp), ('release', Release))}
        for name, client in self.actions.items():
            if not client.wait_for_server(timeout_sec=20.0):
                raise RuntimeError(f'action {name} is not available')
        self.state.first(lambda m: m.mode_name == 'SOFT', 0.0, 20.0)

    # ------------------------------------------------------------------ goals
    @staticmethod
    def _wait(future: Any, timeout: float) -> Any:
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise RuntimeError(f'no answer within {timeout} s')
            time.sleep(0.002)
        return future.result()

    def start(self, action: str, goal: Any) -> tuple[float, Any]:
        t0 = time.monotonic()
        handle = self._wait(self.actions[action].send_goal_async(goal), 10.0)
        if not handle.accepted:
            raise RuntimeError(f'{action} refused the goal')
        return t0, handle.get_result_async()

    def goal(self, action: str, goal: Any) -> tuple[float, Any]:
        t0, future = self.start(action, goal)
        wrapped = self._wait(future, 60.0)
        seconds = time.monotonic() - t0
        if wrapped.status != 4:
            raise RuntimeError(f'{action} ended with status {wrapped.status}: '
                               f'{wrapped.result.message}')
        return seconds, wrapped.result

    def service(self, srv: Any, name: str, request: Any) -> Any:
        return self.ros.call(srv, name, request, timeout=10.0)

    def set_object(self, diameter_m: float, height_m: float) -> None:
        response = self.service(SetSimObject, 'sim/set_object', SetSimObject.Request(
            shape='ball', diameter_m=diameter_m, position_m=[0.0, height_m, 0.0],
            mass_kg=self.rig.sim.object.mass_kg))
        if not response.accepted:
            raise RuntimeError(response.message)

    # ------------------------------------------------------------------ physics
    def fill_s(self, line: str, step_pa: float, tolerance_pa: float) -> float:
        """A chamber fed through its inlet: tau = V / G_in, within tolerance of the step."""
        pneumatics = self.rig.sim.pneumatics
        tau = pneumatics.lines[line].volume_m3 / pneumatics.supply_conductance_m3_s
        return tau * math.log(abs(step_pa) / tolerance_pa) if abs(step_pa) > tolerance_pa else 0.0

    def vent_s(self, line: str, from_pa: float) -> float:
        """A chamber vented through its exhaust: tau = V / G_ex, down to the vent threshold."""
        pneumatics = self.rig.sim.pneumatics
        threshold = self.rig.behaviour.vent_threshold_pa
        tau = pneumatics.lines[line].volume_m3 / pneumatics.exhaust_conductance_m3_s
        return tau * math.log(abs(from_pa) / threshold) if abs(from_pa) > threshold else 0.0

    def following_lag_s(self, tension_n: float, speed_m_s: float) -> float:
        """Time by which the slowest finger's cable trails its ramp under ``tension_n``."""
        lags = []
        for spec in self.rig.fingers.values():
            rev_s = speed_m_s / spec.travel_per_motor_rev_m
            torque = tension_n / spec.torque_to_tension_n_per_nm
            lag_rev = (torque + devices.TURNBUCKLE_DAMPING_NM_PER_REV_S * rev_s) / (
                devices.TURNBUCKLE_VEL_GAIN_NM_PER_REV_S * devices.TURNBUCKLE_POS_GAIN_PER_S)
            lags.append(lag_rev * spec.travel_per_motor_rev_m / speed_m_s)
        return max(lags)

    def sequence(self) -> list[tuple[str, float, float]]:
        """Run the paper's sequence once; (behaviour, wall s, physical s) per goal."""
        b = self.rig.behaviour
        lock = self.rig.shape_lock
        fingers = [spec.line for spec in self.rig.fingers.values()]
        act, jam = lock.pressure_line, lock.jamming_line
        rows = []
        seconds, _ = self.goal('shape_lock', ShapeLock.Goal(actuator_pressure_pa=16_000.0,
                                                            vacuum_pa=-85_000.0))
        physical = (self.fill_s(act, 16_000.0, b.lock_tolerance_pa) + b.lock_settle_time_s
                    + self.fill_s(jam, -85_000.0, b.lock_tolerance_pa)
                    + self.vent_s(act, 16_000.0))
        rows.append(('shape lock 16/85 kPa', seconds, physical))
        seconds, _ = self.goal('shape_lock', ShapeLock.Goal(unlock=True))
        rows.append(('unlock', seconds, self.vent_s(jam, -85_000.0)))
        for label, kind, ball in (('pinch 25 mm', Grasp.Goal.PINCH, (0.025, 0.06)),
                                  ('wrap 200 mm', Grasp.Goal.WRAP, (0.2, 0.11))):
            self.set_object(*ball)
            seconds, result = self.goal('grasp', Grasp.Goal(grasp_type=kind))
            travel = max(result.measured.cable_travels_m)
            tension = min(max(result.measured.cable_tensions_n), b.pinch_target_tension_n
                          if kind == Grasp.Goal.PINCH else b.wrap_target_tension_n)
            physical = (travel / b.grasp_speed_m_s
                        + self.following_lag_s(tension, b.grasp_speed_m_s))
            if kind == Grasp.Goal.PINCH:
                physical += max(self.fill_s(line, b.jam_vacuum_pa, b.jam_tolerance_pa)
                                for line in fingers)
            rows.append((label, seconds, physical))
            pressures = dict(zip(result.measured.line_names, result.measured.line_pressures_pa,
                                 strict=True))
            seconds, _ = self.goal('release', Release.Goal())
            physical = travel / b.release_speed_m_s + max(
                self.vent_s(line, pressures[line]) for line in fingers)
            rows.append((f'release ({label.split()[0]})', seconds, physical))
        self.set_object(0.025, 0.06)
        return rows

    # ------------------------------------------------------------------ fault reaction
    def fault_trial(self) -> dict[str, float]:
        fingers = [spec.line for spec in self.rig.fingers.values()]

        def fingers_in(state: int) -> Callable[[Any], bool]:
            return lambda m: all(v.state == state for v in m.lines if v.line in fingers)

        t0, result = self.start('grasp', Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
        self.valves.first(fingers_in(VALVE_PRESSURIZE), t0, 10.0)
        time.sleep(0.5)  # well inside the pump-down (about 2.3 s)
        requested = time.monotonic()
        reply = self.service(InjectFault, 'sim/inject_fault', InjectFault.Request(
            target='vacuum_regulator', fault='unplug'))
        replied = time.monotonic()
        if not reply.accepted:
            raise RuntimeError(reply.message)
        try:
            wrapped = self._wait(result, 20.0)
            aborted = time.monotonic()
            if wrapped.status != 6:
                raise RuntimeError(f'the pinch was not aborted: {wrapped.result.message}')
            times = {
                'inject_fault reply (sim port closed)': replied,
                'driver ~/connection leaves CONNECTED':
                    self.connection.first(lambda m: m.state != CONNECTED, requested, 5.0),
                'goal aborted (result received)': aborted,
                'grasper_state FAULT':
                    self.state.first(lambda m: m.mode_name == 'FAULT', requested, 5.0),
                'finger valves read back HOLD (safe state on the wire)':
                    self.valves.first(fingers_in(VALVE_HOLD), requested, 5.0),
            }
        finally:
            self.service(InjectFault, 'sim/inject_fault', InjectFault.Request(
                target='vacuum_regulator', fault='replug'))
        self.connection.first(lambda m: m.state == CONNECTED, replied, 20.0)
        deadline = time.monotonic() + 15.0
        while not self.service(Trigger, 'reset', Trigger.Request()).success:
            if time.monotonic() > deadline:
                raise RuntimeError('reset kept being refused after the replug')
            time.sleep(0.2)
        self.goal('release', Release.Goal())
        return {what: stamp - requested for what, stamp in times.items()}


def run(rounds: int, faults: int) -> int:
    with tempfile.TemporaryDirectory(prefix='bench_mode_manager_') as work:
        args = argparse.Namespace(sim=True, config=str(CONFIG), record=False,
                                  bag_dir=os.path.join(work, 'bags'),
                                  run_dir=os.path.join(work, 'run'),
                                  log_dir=os.path.join(work, 'logs'), exit_after=0.0)
        with up.Session(args) as session, RosClient('bench_mode_manager') as ros:
            bench = Bench(session, ros)
            rows: dict[str, list[tuple[float, float]]] = {}
            for _ in range(rounds):
                for label, wall, physical in bench.sequence():
                    rows.setdefault(label, []).append((wall, physical))
            reactions: dict[str, list[float]] = {}
            for _ in range(faults):
                for what, seconds in bench.fault_trial().items():
                    reactions.setdefault(what, []).append(seconds)

    print(f'\nmode manager: behaviour overhead, {rounds} round(s) of the paper sequence '
          f'(median over rounds)')
    print(f'  {"behaviour":<22} {"wall [s]":>9} {"physical [s]":>13} {"ratio":>7} '
          f'{"overhead [s]":>13}')
    total_wall = total_physical = 0.0
    for label, samples in rows.items():
        wall = statistics.median(s[0] for s in samples)
        physical = statistics.median(s[1] for s in samples)
        total_wall += wall
        total_physical += physical
        ratio = wall / physical if physical > 0.0 else math.inf
        print(f'  {label:<22} {wall:9.2f} {physical:13.2f} {ratio:7.2f} '
              f'{wall - physical:13.2f}')
    print(f'  {"sequence":<22} {total_wall:9.2f} {total_physical:13.2f} '
          f'{total_wall / total_physical:7.2f} {total_wall - total_physical:13.2f}')
    print(f'\nmode manager: fault reaction, vacuum regulator unplugged mid-pinch, {faults} '
          'trial(s); times from the inject_fault request')
    print(f'  {"event":<54} {"median [s]":>10} {"max [s]":>8} {"/ watchdog":>10} '
          f'{"/ obs. timeout":>14}')
    for what, samples in reactions.items():
        median, worst = statistics.median(samples), max(samples)
        print(f'  {what:<54} {median:10.3f} {worst:8.3f} {median / WATCHDOG_S:10.2f} '
              f'{median / OBSERVATION_TIMEOUT_S:14.2f}')
    safe = statistics.median(reactions['finger valves read back HOLD (safe state on the wire)'])
    print(f'safe state on the wire {safe:.3f} s after the fault: {safe / WATCHDOG_S:.2f} of '
          f"the drivers' {WATCHDOG_S:.1f} s watchdog")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--rounds', type=int, default=2, help='rounds of the paper sequence')
    parser.add_argument('--faults', type=int, default=5, help='unplug trials')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.pop('ROS_STATIC_PEERS', None)
    lease = harness.lease_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    try:
        return run(args.rounds, args.faults)
    finally:
        lease.release()


if __name__ == '__main__':
    raise SystemExit(main())
