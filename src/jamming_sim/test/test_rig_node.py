"""The installed sim_rig executable with real driver nodes, each in its own process."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'rig_sim.yaml'
AMBIENT = 101_325.0
PSI = 6894.757293168


@pytest.fixture
def sim_rig(tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> Path:
    run_dir = tmp_path / 'run'
    process = ros_run('jamming_sim', 'sim_rig', '--ros-args', '-p', f'rig_description:={CONFIG}',
                      '-p', f'run_dir:={run_dir}', '-p', 'rate_hz:=200.0', name='sim_rig')
    ros_probe.wait_for_node('sim_rig', process=process)
    assert ros_probe.wait_until((run_dir / 'can_slcan').is_symlink, 10.0)
    return run_dir


def test_a_vacuum_set_through_the_regulator_node_shows_in_the_ground_truth(
        sim_rig: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    from jamming_interfaces.msg import LineState, SimGroundTruth
    from jamming_interfaces.srv import SetLinePressure, SetValveState

    truths = ros_probe.collect(SimGroundTruth, '/sim/ground_truth')
    reg = ros_run('jamming_control', 'regulator_node', '--ros-args',
                  '-r', '__node:=vacuum_regulator', '-p', f'port:={sim_rig / "vacuum_regulator"}',
                  '-p', 'unit_id:=A', '-p', 'device_units:=PSIG', '-p', 'autostart:=true',
                  '-p', 'range_min_pa:=-100000.0', '-p', 'range_max_pa:=0.0',
                  '-p', 'command_timeout_s:=0.2', name='vacuum_regulator')
    valves = ros_run('jamming_control', 'valve_node', '--ros-args', '-r', '__node:=valves',
                     '-p', f'port:={sim_rig / "valve_board"}', '-p', 'autostart:=true',
                     '-p', 'line_names:=[finger_left]', '-p', 'lines.finger_left.inlet_channel:=0',
                     '-p', 'lines.finger_left.exhaust_channel:=1',
                     '-p', 'lines.finger_left.safe_state:=hold', name='valves')
    ros_probe.wait_for_node('vacuum_regulator', process=reg)
    ros_probe.wait_for_node('valves', process=valves)
    assert ros_probe.wait_until(lambda: bool(truths), 10.0)
    assert truths[-1].chamber_pressures_pa[0] == pytest.approx(AMBIENT, abs=1.0)
    set_p = ros_probe.call(SetLinePressure, '/vacuum_regulator/set_pressure',
                           SetLinePressure.Request(setpoint_pa=-60_000.0))
    assert set_p.accepted, set_p.message
    opened = ros_probe.call(SetValveState, '/valves/set_state',
                            SetValveState.Request(line='finger_left',
                                                  state=LineState.VALVE_PRESSURIZE))
    assert opened.accepted, opened.message
    target = AMBIENT + set_p.setpoint_pa
    assert ros_probe.wait_until(
        lambda: abs(truths[-1].chamber_pressures_pa[0] - target) < 1_000.0, 15.0), (
        truths[-1].chamber_pressures_pa)
    assert truths[-1].line_names[0] == 'finger_left'
    assert truths[-1].slip_regimes[0] == 1  # jammed, no load: pre-slip


def test_a_cable_travel_through_the_turnbuckle_node_bends_the_finger(
        sim_rig: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    # The product's client: rclpy 7.1's ActionClient can drop a goal response (#1123).
    from jamming_control.cli.ros_client import RaceFreeActionClient as ActionClient

    from jamming_interfaces.action import MoveCable
    from jamming_interfaces.msg import CableState, Connection, FingerShape

    shapes = ros_probe.collect(FingerShape, '/sim/fingers')
    cables = ros_probe.collect(CableState, '/turnbuckles/cable_states')
    args = ['--ros-args', '-r', '__node:=turnbuckles', '-p', 'autostart:=true',
            '-p', 'can_interface:=slcan', '-p', f'can_channel:={sim_rig / "can_slcan"}',
            '-p', 'slcan_sleep_after_open_s:=0.0', '-p', 'finger_names:=[left, right]']
    for name, node_id in (('left', 0), ('right', 1)):
        # Rig description: 1.4 mm of cable per motor rev, 1350 N of tension per N m of torque:
        # efficiency = 1350 * 0.0014 / (2 pi) = 0.3008.
        args += ['-p', f'fingers.{name}.node_id:={node_id}',
                 '-p', f'fingers.{name}.lead_m:=0.0014',
                 '-p', f'fingers.{name}.efficiency:=0.3008',
                 '-p', f'fingers.{name}.travel_max_m:=0.04']
    tb = ros_run('jamming_control', 'turnbuckle_node', *args, name='turnbuckles')
    ros_probe.wait_for_node('turnbuckles', process=tb)
    assert ros_probe.wait_until(lambda: any(s.finger == 'left' for s in shapes), 10.0)
    assert ros_probe.wait_until(lambda: any(
        c.finger == 'left' and c.connection.state == Connection.STATE_CONNECTED
        for c in cables[-4:]), 15.0), cables[-1:] or 'no CableState'
    client = ActionClient(ros_probe.node, MoveCable, '/turnbuckles/move_cable')
    try:
        assert ros_probe.wait_until(client.server_is_ready, 10.0)
        goal = client.send_goal_async(MoveCable.Goal(
            finger='left', mode=MoveCable.Goal.MODE_TRAVEL, target_travel_m=0.003,
            timeout_s=15.0))
        assert ros_probe.wait_until(goal.done, 10.0)
        handle = goal.result()
        assert handle.accepted
        result = handle.get_result_async()
        assert ros_probe.wait_until(result.done, 20.0)
        outcome = result.result().result
    finally:
        client.destroy()
    assert outcome.success, outcome.message
    assert outcome.cable_travel_m == pytest.approx(0.003, abs=3e-4)
    ros_probe.spin(1.0)  # let the rotor settle: then motor torque = cable load torque
    left = [s for s in shapes if s.finger == 'left'][-1]
    # 3 mm of cable on the unjammed finger: tension 5000 * 0.003 / 1.68 = 8.9 N, end moment
    # 22 mN m; the finger touches the 25 mm ball on the way, so the moment is at least that
    # of first touch and the tip has turned inwards (+v).
    assert left.end_moment_nm > 0.005
    assert left.points[-1].y > 0.003
    # The drive's own tension estimate (from its torque) matches the simulated cable tension,
    # end moment / cable arm (2.5 mm).
    estimate = [c for c in cables if c.finger == 'left'][-1].cable_tension_n
    assert estimate == pytest.approx(left.end_moment_nm / 2.5e-3, abs=0.5)
    assert estimate > 2.0
