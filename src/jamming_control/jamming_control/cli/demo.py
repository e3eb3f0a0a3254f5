"""``jamming demo``: the paper's sequence on the simulated rig, recorded, checked, plotted.

Brings up the simulated rig and the whole stack (as ``jamming up --sim --record``), then runs:
shape lock (actuator 16 kPa, vacuum 85 kPa) and unlock; a pinch of a 25 mm ball with jammed
fingers and its release; a wrap of a 200 mm ball with soft fingers and its release. Each step
is checked against what the paper reports (shape kept with R^2 >= 0.98, the ball held against
the perturbation, the rig back to SOFT), timed, and shown next to the model's prediction. The
run is recorded to an MCAP bag and plotted from the bag. Exit code 0 only if every step passed.
"""

from __future__ import annotations

import argparse
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jamming_control.cli import up
from jamming_control.errors import JammingControlError

PAPER_R2 = 0.9835  # the paper's shape-lock retention (20 layers, 16 kPa, 85 kPa)
RETURNED_RAD = math.radians(3.0)  # an unlocked actuator counts as returned below this bend


@dataclass
class StepResult:
    """One row of the demo's table."""

    step: str
    passed: bool
    seconds: float
    measured: str
    expected: str


def pump_down_s(volume_m3: float, conductance_m3_s: float, target_pa: float,
                tolerance_pa: float, regulator_tau_s: float) -> float:
    """Model time for a chamber to come within ``tolerance_pa`` of ``target_pa`` (s).

    First-order chamber fed through its valve: tau = V / C, so |p - p_target| decays as
    exp(-t / tau) after the regulator's own lag: t = tau ln(|target| / tolerance) + tau_reg.
    """
    tau = volume_m3 / conductance_m3_s
    return tau * math.log(abs(target_pa) / tolerance_pa) + regulator_tau_s


class Demo:
    """Runs the sequence against a stack that is up; collects the table."""

    def __init__(self, ros: Any, description: Any) -> None:
        from jamming_control.nodes.driver_base import LATCHED_QOS
        from jamming_interfaces.msg import GrasperState, SimGroundTruth

        self.ros = ros
        self.rig = description
        self.rows: list[StepResult] = []
        self._latest: dict[str, tuple[Any, float]] = {}
        self._arrived = threading.Condition()
        # Standing subscriptions: a fresh one per question would wait for discovery each time.
        for topic, msg_type, qos in (('sim/ground_truth', SimGroundTruth, 10),
                                     ('grasper_state', GrasperState, LATCHED_QOS)):
            ros.node.create_subscription(msg_type, topic, self._store(topic), qos)

    def _store(self, topic: str) -> Any:
        def store(msg: Any) -> None:
            with self._arrived:
                self._latest[topic] = (msg, time.monotonic())
                self._arrived.notify_all()
        return store

    def _fresh(self, topic: str, timeout: float = 5.0) -> Any:
        """The first message on ``topic`` received after this call."""
        asked = time.monotonic()
        with self._arrived:
            ok = self._arrived.wait_for(
                lambda: topic in self._latest and self._latest[topic][1] > asked, timeout)
            if not ok:
                raise JammingControlError(f'no {topic} message within {timeout:.0f} s')
            return self._latest[topic][0]

    def truth(self) -> Any:
        return self._fresh('sim/ground_truth')

    def mode(self) -> str:
        return str(self._fresh('grasper_state').mode_name)

    def goal(self, action_type: Any, name: str, goal: Any) -> tuple[Any, float]:
        start = time.monotonic()
        result = self.ros.send_goal(action_type, name, goal, timeout=120.0)
        return result, time.monotonic() - start

    def record(self, step: str, passed: bool, seconds: float, measured: str,
               expected: str) -> None:
        self.rows.append(StepResult(step, passed, seconds, measured, expected))
        print(f"  {'PASS' if passed else 'FAIL'}  {step:<22} {seconds:5.1f} s  {measured}",
              flush=True)

    def set_object(self, diameter_m: float, height_m: float) -> None:
        from jamming_interfaces.srv import SetSimObject

        response = self.ros.call(SetSimObject, 'sim/set_object', SetSimObject.Request(
            shape='ball', diameter_m=diameter_m, position_m=[0.0, height_m, 0.0],
            mass_kg=self.rig.sim.object.mass_kg))
        if not response.accepted:
            raise JammingControlError(f'sim/set_object refused: {response.message}')

    def run(self) -> bool:
        from jamming_interfaces.action import Grasp, Release, ShapeLock

        b = self.rig.behaviour
        pneumatics = self.rig.sim.pneumatics
        lock_line = pneumatics.lines[self.rig.shape_lock.jamming_line]
        predicted_lock = (
            pump_down_s(pneumatics.lines[self.rig.shape_lock.pressure_line].volume_m3,
                        pneumatics.supply_conductance_m3_s, b.lock_actuator_pressure_pa,
                        b.lock_tolerance_pa, pneumatics.regulator_time_constant_s)
            + b.lock_settle_time_s
            + pump_down_s(lock_line.volume_m3, pneumatics.supply_conductance_m3_s,
                          b.lock_vacuum_pa, b.lock_tolerance_pa,
                          pneumatics.regulator_time_constant_s))
        result, seconds = self.goal(ShapeLock, 'shape_lock', ShapeLock.Goal(
            actuator_pressure_pa=16000.0, vacuum_pa=-85000.0))
        r2 = result.shape_retention_r2
        self.record('shape lock 16/85 kPa', result.success and r2 >= 0.98, seconds,
                    f'R^2 {r2:.4f}, vacuum {result.vacuum_pa / 1000:.1f} kPa; {result.message}',
                    f'R^2 >= 0.98 (paper {PAPER_R2}); model pump-down {predicted_lock:.1f} s')
        result, seconds = self.goal(ShapeLock, 'shape_lock', ShapeLock.Goal(unlock=True))
        bend = self.truth().actuator_bend_angle_rad
        deadline = time.monotonic() + 5.0  # the elastomer springs back as the vacuum goes
        while abs(bend) >= RETURNED_RAD and time.monotonic() < deadline:
            time.sleep(0.2)
            bend = self.truth().actuator_bend_angle_rad
        self.record('unlock', result.success and abs(bend) < RETURNED_RAD, seconds,
                    f'actuator bend {math.degrees(bend):.1f} deg; {result.message}',
                    'the actuator returns (bend < 3 deg within 5 s)')

        for label, grasp_type, diameter, height in (
                ('pinch 25 mm ball', Grasp.Goal.PINCH, 0.025, self.rig.sim.object.position_m[1]),
                ('wrap 200 mm ball', Grasp.Goal.WRAP, 0.2, 0.11)):
            self.set_object(diameter, height)
            result, seconds = self.goal(Grasp, 'grasp', Grasp.Goal(grasp_type=grasp_type))
            truth = self.truth()
            needed = self.rig.sim.object.mass_kg * 9.81 + self.rig.sim.perturbation_force_n
            travel = max(result.measured.cable_travels_m or [0.0])
            predicted = travel / b.grasp_speed_m_s
            if grasp_type == Grasp.Goal.PINCH:
                line = pneumatics.lines[next(iter(self.rig.fingers.values())).line]
                predicted += pump_down_s(line.volume_m3, pneumatics.supply_conductance_m3_s,
                                         b.jam_vacuum_pa, b.jam_tolerance_pa,
                                         pneumatics.regulator_time_constant_s)
            self.record(label, result.success and truth.grasp_held, seconds,
                        f'holds {truth.holding_force_n:.2f} N (needs {needed:.2f} N), '
                        f'{travel * 1000:.1f} mm of cable, mode {result.final_mode}',
                        'held against the perturbation' + (
                            ' with vacuum (jam first)' if grasp_type == Grasp.Goal.PINCH else
                            ' without vacuum') + f'; model {predicted:.1f} s')
            result, seconds = self.goal(Release, 'release', Release.Goal())
            mode = self.mode()
            self.record(f'release ({label.split()[0]})', result.success and mode == 'SOFT',
                        seconds, f'mode {mode}; {result.message}',
                        'SOFT: lines vented, cables home')
        return all(row.passed for row in self.rows)

    def table(self) -> str:
        lines = ['| step | result | time [s] | measured | paper / model |',
                 '|---|---|---|---|---|']
        for row in self.rows:
            lines.append(f"| {row.step} | {'pass' if row.passed else 'FAIL'} | "
                         f'{row.seconds:.1f} | {row.measured} | {row.expected} |')
        return '\n'.join(lines)


def run_demo(args: argparse.Namespace) -> int:
    """Entry point of ``jamming demo``."""
    from jamming_control.bag.tools import plot
    from jamming_control.cli.ros_client import RosClient

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    up_args = argparse.Namespace(sim=True, config=args.config, record=True,
                                 bag_dir=str(out / 'bags'), run_dir=args.run_dir or str(
                                     out / 'run'), log_dir=str(out / 'logs'), exit_after=0.0)
    t0 = time.monotonic()
    with up.Session(up_args) as session:
        print(f'stack up in {time.monotonic() - t0:.1f} s; running the paper sequence',
              flush=True)
        with RosClient('jamming_demo') as ros:
            demo = Demo(ros, session.description)
            try:
                passed = demo.run()
            except JammingControlError as error:
                print(f'demo stopped: {error}', flush=True)
                passed = False
    bags = sorted((out / 'bags').glob('*/metadata.yaml'))
    table = demo.table()
    report = out / 'demo.md'
    plots = []
    if bags:
        png = out / 'demo_run.png'
        plot(str(bags[-1].parent), str(png))
        plots.append(png)
    report.write_text(f'# Demo run\n\n{table}\n\nBag: {bags[-1].parent if bags else "none"}\n')
    print('\n' + table)
    print(f'\nreport {report}; bag {bags[-1].parent if bags else "none"}; '
          f"plots {', '.join(map(str, plots)) or 'none'}; total {time.monotonic() - t0:.1f} s")
    print('DEMO PASSED' if passed else 'DEMO FAILED')
    return 0 if passed else 1


def add_demo_parser(sub: Any) -> None:
    """Register ``jamming demo``."""
    demo = sub.add_parser('demo', help="bring up the simulated rig and run the paper's sequence",
                          description=__doc__,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    demo.add_argument('--out', default=os.path.join('runs', time.strftime('demo-%Y%m%d-%H%M%S')),
                      help='folder for the bag, logs, plots and the report')
    demo.add_argument('--config', help='rig description (default: config/rig_sim.yaml)')
    demo.add_argument('--run-dir', help='where the simulated device paths go')
    demo.set_defaults(handler=run_demo, json=False)
