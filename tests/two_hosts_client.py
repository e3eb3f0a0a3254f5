"""The operator's side of a two-host system test, run inside a network namespace.

The test process lives in the host's namespace and cannot join the rig's DDS network, so what
an operator does on the workstation runs here, started with ``ip netns exec <ns> python
tests/two_hosts_client.py VERB ...``; each verb prints one JSON object on its last line:

- ``demo [lock|grasps|all]``: the paper's sequence through the stack's actions (shape lock and
  unlock; pinch of a 25 mm ball and release, wrap of a 200 mm ball and release); exit 0 when
  each succeeded and the rig is SOFT.
- ``lock``: shape lock and stay LOCKED; exit 0 when the rig holds the lock.
- ``pinch``: place the 25 mm ball and pinch it; exit 0 when the rig holds it (GRASP_HOLD).
- ``recover TIMEOUT``: wait for every driver to be connected again, reset, release, wait for
  SOFT; prints the time each took.
- ``watch SECONDS OUT``: write every grasper_state, /diagnostics status and driver connection
  message arriving for SECONDS to OUT (JSON lines with the steady-clock arrival time, which is
  the same clock as the test's: CLOCK_MONOTONIC is not namespaced); heartbeats, the
  ``vacuum_regulator/state`` setpoint and measured pressure, and every finger's cable state
  (axis state, travel, target) too. Works without the supervisor (the rig side's view).
- ``latency COUNT``: COUNT calls of ``/vacuum_regulator/set_pressure`` (0 Pa: the safe setpoint)
  and their round-trip times in ms.
- ``stale PA TRAVEL_M``: commands straight to the drivers, driven line by line on stdin. Once the
  drivers' endpoints are matched it prints ``{"ready": ...}``; on ``send`` it publishes a
  ``left`` cable target to TRAVEL_M and calls ``/vacuum_regulator/set_pressure`` with PA, both
  stamped now, and prints ``{"sent": ...}``; on ``done`` it prints what came back (the call's
  response, if any) and exits. The process stays up in between, so its DDS writers resend what
  the network lost.
- ``stamps TOPIC SECONDS OUT``: the header stamp (ns) of every ``LineState`` arriving on TOPIC
  for SECONDS, one JSON line each in OUT (what a publisher on this side sent, seen locally).
- ``trigger SERVICE``: call a ``std_srvs/Trigger`` service; prints its success and message.

Expectations are not computed here; the test judges what this prints.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

sys.path.insert(0, str(Path(__file__).parent))


def _stack() -> Any:
    from jamming_control.cli.ros_client import RosClient
    from jamming_sim.rig_description import load_rig_description
    from system_stack import CONFIG, SystemStack

    ros = RosClient('two_hosts_operator')
    # SystemStack needs the rig description and the session's process list (none here: the
    # processes are the other namespace's).
    session = SimpleNamespace(description=load_rig_description(CONFIG),
                              bring=SimpleNamespace(started=[]), log_dir=Path('.'))
    return SystemStack(session, ros, Path('.')), ros


def demo(part: str) -> int:
    """``part``: 'lock' (shape lock, unlock), 'grasps' (pinch, release, wrap, release), 'all'."""
    from system_stack import PINCH_BALL, STATUS_SUCCEEDED, WRAP_BALL

    from jamming_interfaces.action import ShapeLock

    stack, ros = _stack()
    steps: dict[str, Any] = {}
    lock = [('shape_lock', lambda: stack.goal('shape_lock', ShapeLock.Goal(
                actuator_pressure_pa=16_000.0, vacuum_pa=-85_000.0))),
            ('unlock', lambda: stack.goal('shape_lock', ShapeLock.Goal(unlock=True)))]
    grasps = [('pinch', lambda: (stack.set_object(*PINCH_BALL), stack.pinch())[1]),
              ('release_pinch', stack.release),
              ('wrap', lambda: (stack.set_object(*WRAP_BALL), stack.wrap())[1]),
              ('release_wrap', stack.release)]
    sequence = {'lock': lock, 'grasps': grasps, 'all': lock + grasps}[part]
    try:
        for name, run in sequence:
            status, result, seconds = run()
            steps[name] = {'ok': status == STATUS_SUCCEEDED, 'message': result.message,
                           'seconds': round(seconds, 2)}
            if status != STATUS_SUCCEEDED:
                break
        steps['mode'] = stack.mode()
    finally:
        ros.close()
    print(json.dumps(steps), flush=True)
    done = all(v['ok'] for k, v in steps.items() if k != 'mode')
    return 0 if done and len(steps) == len(sequence) + 1 and steps['mode'] == 'SOFT' else 1


def lock() -> int:
    """Shape lock and stay LOCKED (the lock line held under vacuum by the drivers)."""
    from system_stack import STATUS_SUCCEEDED

    from jamming_interfaces.action import ShapeLock

    stack, ros = _stack()
    try:
        status, result, seconds = stack.goal('shape_lock', ShapeLock.Goal(
            actuator_pressure_pa=16_000.0, vacuum_pa=-85_000.0))
        mode = stack.mode()
    finally:
        ros.close()
    print(json.dumps({'ok': status == STATUS_SUCCEEDED, 'message': result.message,
                      'seconds': round(seconds, 2), 'mode': mode}), flush=True)
    return 0 if status == STATUS_SUCCEEDED and mode == 'LOCKED' else 1


def pinch() -> int:
    from system_stack import PINCH_BALL, STATUS_SUCCEEDED

    stack, ros = _stack()
    try:
        stack.set_object(*PINCH_BALL)
        status, result, seconds = stack.pinch()
        mode = stack.mode()
    finally:
        ros.close()
    print(json.dumps({'ok': status == STATUS_SUCCEEDED, 'message': result.message,
                      'seconds': round(seconds, 2), 'mode': mode}), flush=True)
    return 0 if status == STATUS_SUCCEEDED and mode == 'GRASP_HOLD' else 1


def recover(timeout: float) -> int:
    from system_stack import DRIVER_NODES, STATUS_SUCCEEDED

    t0 = time.monotonic()
    stack, ros = _stack()
    out: dict[str, Any] = {'discovered_s': round(time.monotonic() - t0, 2)}
    try:
        for name in DRIVER_NODES:
            stack.wait_connected(name, max(1.0, timeout - (time.monotonic() - t0)))
        out['connected_s'] = round(time.monotonic() - t0, 2)
        out['mode_before'] = stack.mode()
        reset = stack.reset()
        out['reset'] = {'success': reset.success, 'message': reset.message}
        status, result, _ = stack.release()
        out['release'] = {'ok': status == STATUS_SUCCEEDED, 'message': result.message}
        stack.wait_mode('SOFT', 20.0)
        out['mode'] = stack.mode()
        out['soft_s'] = round(time.monotonic() - t0, 2)
    finally:
        ros.close()
    print(json.dumps(out), flush=True)
    return 0 if out.get('mode') == 'SOFT' else 1



def _spin_for(node: Any, seconds: float, out: Any) -> int:
    """Spin ``node`` for ``seconds``, then close ``out``, the node and rclpy; print ok."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        out.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps({'ok': True}), flush=True)
    return 0

def watch(seconds: float, out_path: str) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from jamming_control.nodes.driver_base import LATCHED_QOS
    from std_msgs.msg import Header
    from system_stack import CONNECTION_NAMES, DRIVER_NODES

    from jamming_interfaces.msg import CableState, Connection, GrasperState, LineState

    rclpy.init()
    node = rclpy.create_node('two_hosts_watch')
    out = open(out_path, 'w')  # noqa: SIM115  (closed below)

    def write(topic: str, data: dict[str, Any]) -> None:
        out.write(json.dumps({'t': time.monotonic(), 'topic': topic, **data}) + '\n')
        out.flush()

    def on_state(msg: Any) -> None:
        links = [line.connection for line in msg.lines] + [f.drive for f in msg.fingers]
        links.append(msg.valve_board)
        write('grasper_state', {'mode': msg.mode_name, 'fault': msg.fault, 'links': [
            f'{c.device} {CONNECTION_NAMES.get(c.state, str(c.state))} {c.detail}'.strip()
            for c in links]})

    def on_diag(msg: Any) -> None:
        for status in msg.status:
            write('/diagnostics', {'name': status.name, 'level': int.from_bytes(
                status.level, 'little') if isinstance(status.level, bytes) else
                int(status.level), 'message': status.message})

    node.create_subscription(GrasperState, 'grasper_state', on_state, LATCHED_QOS)
    node.create_subscription(Header, '/jamming/heartbeat', lambda _m: write('heartbeat', {}),
                             10)
    node.create_subscription(LineState, 'vacuum_regulator/state',
                             lambda m: write('vacuum_regulator/state', {
                                 'setpoint_pa': m.setpoint_pa, 'measured_pa': m.measured_pa}),
                             10)
    node.create_subscription(CableState, 'turnbuckles/cable_states', lambda m: write(
        'cable_state', {'finger': m.finger, 'axis_state': int(m.axis_state),
                        'travel_m': m.cable_travel_m, 'target_travel_m': m.target_travel_m}),
        50)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    for name in DRIVER_NODES:
        node.create_subscription(
            Connection, f'{name}/connection',
            lambda m, n=name: write('connection', {'node': n, 'state': CONNECTION_NAMES.get(
                m.state, str(m.state)), 'detail': m.detail}), LATCHED_QOS)
    return _spin_for(node, seconds, out)


def latency(count: int) -> int:
    from jamming_control.cli.ros_client import RosClient

    from jamming_interfaces.srv import SetLinePressure

    times = []
    with RosClient('two_hosts_latency') as ros:
        ros.call(SetLinePressure, '/vacuum_regulator/set_pressure',
                 SetLinePressure.Request(setpoint_pa=0.0), timeout=30.0)  # discovery
        for _ in range(count):
            t0 = time.perf_counter()
            response = ros.call(SetLinePressure, '/vacuum_regulator/set_pressure',
                                SetLinePressure.Request(setpoint_pa=0.0), timeout=10.0)
            times.append((time.perf_counter() - t0) * 1000.0)
            if not response.accepted:
                print(json.dumps({'ok': False, 'message': response.message}), flush=True)
                return 1
    print(json.dumps({'ok': True, 'ms': [round(t, 3) for t in times]}), flush=True)
    return 0


def stale(setpoint_pa: float, travel_m: float) -> int:
    """Commands sent straight to the drivers on cue (``send``), kept alive until ``done``."""
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from jamming_interfaces.msg import CableTarget
    from jamming_interfaces.srv import SetLinePressure

    rclpy.init()
    node = rclpy.create_node('two_hosts_stale')
    publisher = node.create_publisher(CableTarget, '/turnbuckles/cable_target', 10)
    client = node.create_client(SetLinePressure, '/vacuum_regulator/set_pressure')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(sys.stdin.readline, '')),
                              daemon=True)
    reader.start()
    out: dict[str, Any] = {}
    t0 = time.monotonic()
    try:
        while not (publisher.get_subscription_count() >= 1 and client.service_is_ready()):
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - t0 > 60.0:
                print(json.dumps({'ready': False}), flush=True)
                return 1
        end = time.monotonic() + 1.0  # the other direction of each match settles too
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        print(json.dumps({'ready': True, 'matched_s': round(time.monotonic() - t0, 2)}),
              flush=True)
        future = None
        while 'done\n' not in lines:
            executor.spin_once(timeout_sec=0.05)
            if 'send\n' in lines and future is None:
                stamp = node.get_clock().now().to_msg()
                publisher.publish(CableTarget(finger='left', mode=CableTarget.MODE_TRAVEL,
                                              target_travel_m=travel_m, stamp=stamp))
                future = client.call_async(SetLinePressure.Request(setpoint_pa=setpoint_pa,
                                                                   stamp=stamp))
                out['sent_stamp_s'] = stamp.sec + stamp.nanosec * 1e-9
                print(json.dumps({'sent': True, 't': time.monotonic()}), flush=True)
        if future is not None and future.done() and future.exception() is None:
            response = future.result()
            out['response'] = {'accepted': response.accepted, 'message': response.message}
        else:
            out['response'] = None
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(out), flush=True)
    return 0


def stamps(topic: str, seconds: float, out_path: str) -> int:
    import rclpy

    from jamming_interfaces.msg import LineState

    rclpy.init()
    node = rclpy.create_node('two_hosts_stamps')
    out = open(out_path, 'w')  # noqa: SIM115  (closed below)

    def write(msg: Any) -> None:
        out.write(json.dumps({'stamp_ns': msg.header.stamp.sec * 1_000_000_000
                              + msg.header.stamp.nanosec}) + '\n')
        out.flush()

    node.create_subscription(LineState, topic, write, 50)
    return _spin_for(node, seconds, out)


def trigger(service: str) -> int:
    from jamming_control.cli.ros_client import RosClient
    from std_srvs.srv import Trigger

    with RosClient('two_hosts_trigger') as ros:
        response = ros.call(Trigger, service, Trigger.Request(), timeout=30.0)
    print(json.dumps({'success': response.success, 'message': response.message}), flush=True)
    return 0


def main(argv: list[str]) -> int:
    verb = argv[0]
    if verb == 'demo':
        return demo(argv[1] if len(argv) > 1 else 'all')
    if verb == 'lock':
        return lock()
    if verb == 'pinch':
        return pinch()
    if verb == 'recover':
        return recover(float(argv[1]))
    if verb == 'watch':
        return watch(float(argv[1]), argv[2])
    if verb == 'latency':
        return latency(int(argv[1]))
    if verb == 'stale':
        return stale(float(argv[1]), float(argv[2]))
    if verb == 'stamps':
        return stamps(argv[1], float(argv[2]), argv[3])
    if verb == 'trigger':
        return trigger(argv[1])
    raise SystemExit(f'unknown verb {verb}')


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
