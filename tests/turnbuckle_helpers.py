"""Shared by the turnbuckle_node tests: the node started against ODrive emulators, a goal helper.

The node runs in its own process (``ros_run``) on an SLCAN adapter emulator's pty, with two
axes (left node 0, right node 1), 1 mm of cable per turnbuckle revolution and 10 motor
revolutions per turnbuckle revolution.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

NODE = 'turnbuckles'
LEAD_M = 0.001       # 1 mm of cable per turnbuckle revolution
GEAR = 10.0          # motor revolutions per turnbuckle revolution


def wait_active(probe: Any) -> None:
    """Wait for the node's first CONNECTED report: it is active (goals before that are refused)."""
    from jamming_control.nodes.driver_base import LATCHED_QOS

    from jamming_interfaces.msg import Connection

    reports = probe.collect(Connection, f'/{NODE}/connection', LATCHED_QOS)
    assert probe.wait_until(
        lambda: any(r.state == Connection.STATE_CONNECTED for r in reports), 15.0), (
        f'{NODE} never reported CONNECTED: {[r.state for r in reports]}')


def start_turnbuckles(channel: str, ros_run: Callable[..., Any], probe: Any,
                      extra: Sequence[str] = ()) -> Any:
    """Start turnbuckle_node on the SLCAN pty ``channel``; return its process once active.

    ``extra`` are more ``-p name:=value`` arguments (they override the ones here).
    """
    args = ['--ros-args', '-r', f'__node:={NODE}', '-p', 'autostart:=true',
            '-p', 'can_interface:=slcan', '-p', f'can_channel:={channel}',
            '-p', 'slcan_sleep_after_open_s:=0.0', '-p', 'poll_rate_hz:=50.0',
            '-p', 'finger_names:=[left, right]']
    for name, node_id in (('left', 0), ('right', 1)):
        args += ['-p', f'fingers.{name}.node_id:={node_id}',
                 '-p', f'fingers.{name}.lead_m:={LEAD_M}',
                 '-p', f'fingers.{name}.gear_ratio:={GEAR}',
                 '-p', f'fingers.{name}.travel_max_m:=0.02',
                 '-p', f'fingers.{name}.vel_limit_rev_s:=50.0',
                 '-p', f'fingers.{name}.max_speed_m_s:=0.004',
                 # The emulator's default rotor needs more than the current of the 40 N tension
                 # limit to follow a 4 mm/s ramp.
                 '-p', f'fingers.{name}.current_limit_a:=10.0']
    args += list(extra)
    process = ros_run('jamming_control', 'turnbuckle_node', *args, name=NODE)
    probe.wait_for_node(NODE, process=process)
    wait_active(probe)
    return process


def move(probe: Any, finger: str, travel_m: float, timeout: float = 15.0) -> Any:
    """Run a MoveCable travel goal to its end; its result, or None when it was refused."""
    # The product's client: rclpy 7.1's ActionClient can drop a goal response (#1123).
    from jamming_control.cli.ros_client import RaceFreeActionClient as ActionClient

    from jamming_interfaces.action import MoveCable

    client = ActionClient(probe.node, MoveCable, f'/{NODE}/move_cable')
    try:
        assert probe.wait_until(client.server_is_ready, 10.0)
        goal_future = client.send_goal_async(MoveCable.Goal(
            finger=finger, mode=MoveCable.Goal.MODE_TRAVEL, target_travel_m=travel_m,
            timeout_s=timeout))
        assert probe.wait_until(goal_future.done, 10.0)
        handle = goal_future.result()
        if not handle.accepted:
            return None
        result_future = handle.get_result_async()
        assert probe.wait_until(result_future.done, timeout + 5.0)
        return result_future.result().result
    finally:
        client.destroy()
