"""Pinch contact and stalls end to end: the sim stack (``jamming up --sim``), /grasp PINCH goals.

Expected values are computed here, independently of the stack and of the sim's contact code:
the first touch of the 25 mm ball from the geometry of config/rig_sim.yaml (the model
library's free shape of the jammed finger at 85 kPa, swept by its half thickness and fingertip
radius, against the ball at its configured position, fingers set up with the sim's documented
2 mm clearance) and the cable travel past the slack there, ``T_c / k_c + arm theta_tip`` with
the sim's documented cable stiffness ESTIMATE (5 kN/m). The sim's ground truth is the judge of
what happened physically (contact forces, whether the ball is held).

Needs the built workspace (``make setup``); about a minute.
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

import numpy as np
import pytest
from system_stack import Topic, _wait

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / 'config' / 'rig_sim.yaml'
STATUS_SUCCEEDED, STATUS_ABORTED = 4, 6
JAM_VACUUM_PA = 85_000.0  # behaviour.jam_vacuum_pa of config/rig_sim.yaml
CLEARANCE_M = 0.002  # GraspParams.clearance_m (the sim's documented set-up)
CABLE_STIFFNESS_N_M = 5.0e3  # FingerParams.cable_stiffness_n_m (the sim's documented ESTIMATE)
KNEE_TOLERANCE_M = 1.0e-3  # measured: 1.7 .. 3.2 mm past the slack (27 pinches, 54 knees)
CONTACT = re.compile(r'(left|right): target tension 30\.0 N reached, contact at (\S+) mm of '
                     r'cable \((\S+) mm past the slack\), (\S+) N')


def first_touch_past_slack_m(rig: Any, finger: str = 'left') -> tuple[float, float]:
    """(cable travel past the slack m, tension N) at the jammed finger's first touch of the ball.

    Geometry only: the finger's centreline from the model library's free shape under the end
    moment ``T arm``, swept by its half thickness (substrate + stack) and, at the tip, the
    fingertip radius; its base at ``-(D/2 + half + clearance)`` from the ball's axis, bending
    towards it. Bisection on the tension for zero clearance.
    """
    from jamming_sim.rig_models import finger_model

    spec = rig.fingers[finger]
    model = finger_model(spec)
    obj = rig.sim.object
    radius = obj.diameter_m / 2.0
    half = 0.5 * (model.substrate_thickness + model.stacks[0].height)
    tip = max(spec.fingertip_radius_m, half)
    base = radius + half + CLEARANCE_M  # distance of the finger's base from the ball's axis
    centre_u, centre_v = obj.position_m[1], base  # ball centre in the finger's frame

    def clearance(tension: float) -> float:
        shape = model.shape(tension * model.cable_arm, JAM_VACUUM_PA, n_points=2000)
        swept = np.full(shape.s.shape, half)
        swept[-1] = tip
        gap = np.hypot(shape.x - centre_u, shape.y - centre_v) - radius - swept
        return float(gap.min())

    low = 0.0
    assert clearance(low) > 0.0
    high = low
    while clearance(high) > 0.0:  # along the bending path, 0.5 N at a time
        low, high = high, high + 0.5
        assert high <= spec.max_tension_n, 'the free finger does not reach the ball'
    for _ in range(50):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if clearance(mid) > 0.0 else (low, mid)
    tension = 0.5 * (low + high)
    rotation = float(model.tip_rotation(tension * model.cable_arm, JAM_VACUUM_PA))
    return tension / CABLE_STIFFNESS_N_M + model.cable_arm * rotation, tension


@pytest.fixture(scope='module')
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from jamming_control.cli import up
    from jamming_control.cli.ros_client import RaceFreeActionClient, RosClient
    from jamming_control.nodes.driver_base import LATCHED_QOS

    from jamming_interfaces.action import Grasp, Release
    from jamming_interfaces.msg import CableState, GrasperState, SimGroundTruth

    base = tmp_path_factory.mktemp('pinch_contact')
    args = argparse.Namespace(sim=True, config=str(CONFIG), record=False,
                              bag_dir=str(base / 'bags'), run_dir=str(base / 'run'),
                              log_dir=str(base / 'logs'), exit_after=0.0)
    with up.Session(args) as session, RosClient('pinch_contact_e2e') as ros:
        node = ros.node
        s = argparse.Namespace(session=session, ros=ros, rig=session.description)
        s.state = Topic(node, GrasperState, 'grasper_state', LATCHED_QOS)
        s.truth = Topic(node, SimGroundTruth, 'sim/ground_truth', 10)
        s.cables = Topic(node, CableState, 'turnbuckles/cable_states', 50)
        s.grasp = RaceFreeActionClient(node, Grasp, 'grasp')
        s.release = RaceFreeActionClient(node, Release, 'release')
        assert s.grasp.wait_for_server(timeout_sec=20.0)
        assert s.release.wait_for_server(timeout_sec=20.0)
        s.truth.fresh(20.0)
        s.cables.fresh(20.0)
        yield s


def _goal(client: Any, goal: Any, timeout: float = 60.0) -> Any:
    handle = _wait(client.send_goal_async(goal), 10.0, 'goal')
    assert handle.accepted
    return _wait(handle.get_result_async(), timeout, 'result')


def _pinch(stack: Any) -> Any:
    from jamming_interfaces.action import Grasp

    wrapped = _goal(stack.grasp, Grasp.Goal(grasp_type=Grasp.Goal.PINCH))
    print(f'pinch: {wrapped.result.message}')
    return wrapped


@pytest.fixture
def soft(stack: Any) -> Iterator[Any]:
    """The stack in SOFT; released (faults cleared, reset) afterwards."""
    from std_srvs.srv import Trigger

    from jamming_interfaces.action import Release
    from jamming_interfaces.srv import InjectFault

    yield stack
    for finger in ('left', 'right'):
        stack.ros.call(InjectFault, 'sim/inject_fault',
                       InjectFault.Request(target=finger, fault='clear'), timeout=10.0)
    if stack.state.fresh().mode_name in ('FAULT', 'ESTOP'):
        stack.ros.call(Trigger, 'reset', Trigger.Request(), timeout=10.0)
    wrapped = _goal(stack.release, Release.Goal())
    assert wrapped.status == STATUS_SUCCEEDED, wrapped.result.message


def test_the_expected_first_touch_lies_past_the_jammed_fingers_slip_tension(stack: Any) -> None:
    # The physics behind the contact detection: the jammed stacks slip (mu P b H l / 3 / arm =
    # 8.8 N) before the ball is reached, so the free slope falls before contact raises it.
    travel, tension = first_touch_past_slack_m(stack.rig)
    print(f'first touch: {travel * 1000.0:.2f} mm past the slack at {tension:.2f} N')
    assert 1.5e-3 < travel < 3.5e-3
    assert 8.84 < tension < 30.0


def test_a_pinch_names_each_finger_that_confirmed_contact_at_the_geometric_first_touch(
        soft: Any) -> None:
    wrapped = _pinch(soft)
    assert wrapped.status == STATUS_SUCCEEDED, wrapped.result.message
    truth = soft.truth.fresh()
    assert all(force > 0.0 for force in truth.contact_forces_n)  # the sim: both touch
    assert truth.grasp_held
    travel, tension = first_touch_past_slack_m(soft.rig)
    confirmed = {m.group(1): m for m in CONTACT.finditer(wrapped.result.message)}
    assert wrapped.result.contact, wrapped.result.message
    assert sorted(confirmed) == ['left', 'right'], wrapped.result.message
    for finger, found in confirmed.items():
        past = float(found.group(3)) / 1000.0
        assert abs(past - travel) <= KNEE_TOLERANCE_M, (finger, past, travel)
        # measured 7.6 .. 13.0 N against 10.5 N
        assert abs(float(found.group(4)) - tension) <= 4.0, (finger, found.group(4), tension)


def test_a_pinch_without_an_object_confirms_no_contact(soft: Any) -> None:
    from jamming_interfaces.action import Release
    from jamming_interfaces.srv import SetSimObject

    def put(height_m: float) -> None:
        response = soft.ros.call(SetSimObject, 'sim/set_object', SetSimObject.Request(
            shape='ball', diameter_m=0.025, position_m=[0.0, height_m, 0.0], mass_kg=0.01),
            timeout=10.0)
        assert response.accepted, response.message

    put(0.5)  # far above the fingertips (92 mm fingers)
    try:
        wrapped = _pinch(soft)
        assert wrapped.status == STATUS_SUCCEEDED, wrapped.result.message
        assert not wrapped.result.contact
        assert CONTACT.search(wrapped.result.message) is None
        assert all(force == 0.0 for force in soft.truth.fresh().contact_forces_n)
    finally:
        _goal(soft.release, Release.Goal())
        put(0.06)


def test_a_sim_starved_for_0_3_s_mid_tension_is_not_a_stalled_cable(soft: Any) -> None:
    # Freeze the whole simulator (physics, drive emulator, CAN adapter) as a loaded machine
    # does; the drive node keeps publishing its last frames. Before: "finger right cable
    # stalled at 1.7 mm at 7.4 N ... the grasp does not hold".
    sim = next(p for p in soft.session.bring.started if p.name == 'sim_rig')
    done = threading.Event()

    def freeze() -> None:
        while not done.is_set():
            msg = soft.cables.latest()
            if msg is not None and msg.cable_travel_m >= 1.5e-3:
                os.kill(sim.pid, signal.SIGSTOP)
                try:
                    time.sleep(0.3)
                finally:
                    os.kill(sim.pid, signal.SIGCONT)
                return
            time.sleep(0.005)

    thread = threading.Thread(target=freeze)
    thread.start()
    try:
        wrapped = _pinch(soft)
    finally:
        done.set()
        thread.join()
    assert wrapped.status == STATUS_SUCCEEDED, wrapped.result.message
    assert 'stalled' not in wrapped.result.message
    assert soft.truth.fresh().grasp_held


def test_a_cable_that_truly_stalls_fails_naming_finger_travel_and_tension(soft: Any) -> None:
    from jamming_interfaces.srv import InjectFault

    # The left drive train binds at 5 mN m: about 6.7 N of cable (1350 N per N m).
    response = soft.ros.call(InjectFault, 'sim/inject_fault', InjectFault.Request(
        target='left', fault='stall', value=0.005), timeout=10.0)
    assert response.accepted, response.message
    wrapped = _pinch(soft)
    assert wrapped.status == STATUS_ABORTED
    assert not wrapped.result.success
    assert 'holds' not in wrapped.result.message
    # Bound at once: the cable hardly moved; the drive's "tension" is its motor torque, which
    # the binding drive train takes (41 N read), and the message says so.
    found = re.fullmatch(
        r'finger left cable stalled at (\S+) mm( \(the drive flagged its travel stuck behind its '
        r'ramp\))? (at (\S+) N, short of the 30\.0 N target|reading (\S+) N \(the motor torque '
        r'of a drive that does not move the cable, not its tension; target 30\.0 N\)): the '
        r'cable or the turnbuckle is blocked \(check them\); the grasp does not hold',
        wrapped.result.message)
    assert found, wrapped.result.message
    assert float(found.group(1)) < 1.0
    assert math.isfinite(float(found.group(4) or found.group(5)))
    assert wrapped.result.final_mode == 'HOLD'
