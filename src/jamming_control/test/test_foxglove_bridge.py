"""The Foxglove bridge spoken to as a protocol: a WebSocket client written from the spec.

The bridge runs as ``ros2 run jamming_control foxglove_bridge`` would; a node in the test process
publishes and serves at the ROS side; :mod:`foxglove_client` (PyPI ``websockets``, nothing from
foxglove-sdk) is the client. What it receives is judged independently: CDR payloads are decoded
by ``rosbags`` (a third-party CDR reader) using the ``ros2msg`` schema the bridge advertised, and
compared with the values the test published; the socket's bind address is read from
``/proc/net/tcp``.
"""

from __future__ import annotations

import os
import re
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from foxglove_client import FoxgloveClient

pytestmark = [pytest.mark.ros, pytest.mark.slow]

BRIDGE_NODE = 'foxglove_bridge'


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


class Side:
    """The ROS side of a test: one node spun by its own thread (stopped at teardown)."""

    def __init__(self, context: Any, name: str) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='bridge-test-spin')
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def side(ros_context: Any) -> Iterator[Side]:
    ros_side = Side(ros_context, f'bridge_test_{os.getpid()}')
    yield ros_side
    ros_side.close()


def start_bridge(ros_run: Any, *params: str) -> tuple[Any, str]:
    port = free_port()
    args = ['--ros-args', '-p', f'port:={port}', '-p', 'graph_period_s:=0.2']
    for param in params:
        args += ['-p', param]
    process = ros_run('jamming_control', 'foxglove_bridge', *args)
    deadline = time.monotonic() + 30.0
    while 'listening on' not in process.log():
        assert process.alive(), f'the bridge exited:\n{process.tail()}'
        assert time.monotonic() < deadline, f'the bridge did not start:\n{process.tail()}'
        time.sleep(0.1)
    return process, f'ws://127.0.0.1:{port}'


def wait_readable(client: FoxgloveClient, name: str, timeout: float = 20.0) -> None:
    """Wait until the bridge serves parameter ``name`` (``/node.param``)."""
    deadline = time.monotonic() + timeout
    while name not in {p['name'] for p in client.get_parameters([name])['parameters']}:
        assert time.monotonic() < deadline, f'{name} never readable through the bridge'
        time.sleep(0.3)


def line_state(index: int) -> Any:
    from jamming_interfaces.msg import Connection, LineState

    msg = LineState(name='finger_left', kind=LineState.KIND_VACUUM,
                    setpoint_pa=-85_000.0 + index, measured_pa=-84_321.5 - index, valid=True,
                    valve_state=LineState.VALVE_HOLD, status_codes=['HLD', f'N{index}'],
                    hold=True)
    msg.header.stamp.sec = 1_700_000_000 + index
    msg.header.stamp.nanosec = 123_456_789
    msg.header.frame_id = 'rig'
    msg.connection = Connection(device='alicat A', state=Connection.STATE_CONNECTED,
                                detail='ok', reconnects=3, rx_errors=index)
    return msg


def rosbags_decode(channel: dict[str, Any], payload: bytes) -> Any:
    """Decode ``payload`` with rosbags, from the schema text the bridge advertised."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    assert channel['encoding'] == 'cdr'
    assert channel['schemaEncoding'] == 'ros2msg'
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel['schema'], channel['schemaName']))
    return store.deserialize_cdr(payload, channel['schemaName'])


def listening_addresses(port: int) -> set[str]:
    """Local addresses in LISTEN state on ``port``, from /proc/net/tcp (IPv4)."""
    found = set()
    with open('/proc/net/tcp') as table:
        for row in table.readlines()[1:]:
            local, state = row.split()[1], row.split()[3]
            address, port_hex = local.split(':')
            if state == '0A' and int(port_hex, 16) == port:
                raw = bytes.fromhex(address)[::-1]
                found.add(socket.inet_ntoa(raw))
    return found


# ------------------------------------------------------------------------------------------
# topics


def test_a_published_topic_is_advertised_with_its_ros2msg_schema_and_its_cdr_decodes_to_what_was_sent(  # noqa: E501
        ros_run: Any, side: Side) -> None:
    from rclpy.serialization import deserialize_message

    from jamming_interfaces.msg import LineState

    process, url = start_bridge(ros_run)
    publisher = side.node.create_publisher(LineState, '/bridge_test/state', 10)
    sent = [line_state(i) for i in range(200)]
    with FoxgloveClient(url) as client:
        assert client.server_info['capabilities'] and 'clientPublish' not in (
            client.server_info['capabilities'])
        channel = client.channel('/bridge_test/state')
        assert channel['schemaName'] == 'jamming_interfaces/msg/LineState'
        # The complete definition: the type's own text, then its dependencies.
        assert 'MSG: jamming_interfaces/Connection' in channel['schema']
        assert 'MSG: std_msgs/Header' in channel['schema']
        subscription = client.subscribe(channel['id'])
        stop = threading.Event()

        def publish() -> None:
            index = 0
            while not stop.is_set() and index < len(sent):
                publisher.publish(sent[index])
                index += 1
                time.sleep(0.02)

        feeder = threading.Thread(target=publish)
        feeder.start()
        try:
            frames = [client.next_frame(subscription) for _ in range(5)]
        finally:
            stop.set()
            feeder.join()
    side.node.destroy_publisher(publisher)
    for frame in frames:
        independent = rosbags_decode(channel, frame.payload)
        index = independent.connection.rx_errors
        expected = sent[index]
        assert independent.name == expected.name
        assert independent.setpoint_pa == expected.setpoint_pa
        assert independent.measured_pa == expected.measured_pa
        assert list(independent.status_codes) == list(expected.status_codes)
        assert independent.header.stamp.sec == expected.header.stamp.sec
        assert independent.connection.device == 'alicat A'
        assert deserialize_message(frame.payload, LineState) == expected
        # The frame's timestamp is the bridge's receive time (ns since the epoch).
        assert abs(frame.timestamp_ns - frame.arrived_ns) < 5e9
    assert process.alive()


def test_a_topic_is_unadvertised_when_its_publisher_goes_and_advertised_again_when_it_returns(
        ros_run: Any, side: Side) -> None:
    from std_msgs.msg import String

    _, url = start_bridge(ros_run)
    publisher = side.node.create_publisher(String, '/bridge_test/coming_and_going', 10)
    with FoxgloveClient(url) as client:
        first = client.channel('/bridge_test/coming_and_going')
        side.node.destroy_publisher(publisher)
        client.wait_json('unadvertise', 10.0)
        assert first['id'] not in client.channels
        publisher = side.node.create_publisher(String, '/bridge_test/coming_and_going', 10)
        again = client.channel('/bridge_test/coming_and_going')
        assert again['schemaName'] == 'std_msgs/msg/String'
    side.node.destroy_publisher(publisher)


def test_a_latched_topic_reaches_a_client_that_subscribes_later(
        ros_run: Any, side: Side) -> None:
    from jamming_control.nodes.driver_base import LATCHED_QOS
    from std_msgs.msg import String

    _, url = start_bridge(ros_run)
    publisher = side.node.create_publisher(String, '/bridge_test/latched', LATCHED_QOS)
    publisher.publish(String(data='published once, before anyone listened'))
    with FoxgloveClient(url) as client:
        channel = client.channel('/bridge_test/latched')
        frame = client.next_frame(client.subscribe(channel['id']))
        assert rosbags_decode(channel, frame.payload).data == (
            'published once, before anyone listened')
    side.node.destroy_publisher(publisher)


# ------------------------------------------------------------------------------------------
# services


def test_a_service_call_reaches_the_ros_service_with_its_fields_and_returns_its_response(
        ros_run: Any, side: Side) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from jamming_interfaces.srv import SetLinePressure

    received: list[Any] = []

    def serve(request: Any, response: Any) -> Any:
        received.append(request)
        response.accepted = True
        response.message = f'set {request.line}'
        response.setpoint_pa = request.setpoint_pa
        return response

    server = side.node.create_service(SetLinePressure, '/set_line_pressure', serve)
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        service = client.service('/set_line_pressure')
        assert service['type'] == 'jamming_interfaces/srv/SetLinePressure'
        assert service['request']['schemaName'] == (
            'jamming_interfaces/srv/SetLinePressure_Request')
        assert 'float64 setpoint_pa' in service['request']['schema']
        request = SetLinePressure.Request(line='actuator', setpoint_pa=16_000.0)
        answer = client.call_service(service['id'], bytes(serialize_message(request)))
    side.node.destroy_service(server)
    assert isinstance(answer, bytes), answer
    response = deserialize_message(answer, SetLinePressure.Response)
    assert (response.accepted, response.message, response.setpoint_pa) == (
        True, 'set actuator', 16_000.0)
    assert [(r.line, r.setpoint_pa) for r in received] == [('actuator', 16_000.0)]


def test_a_call_to_a_service_whose_server_has_gone_fails_naming_the_wait_and_the_next_step(
        ros_run: Any, side: Side) -> None:
    from rclpy.serialization import serialize_message

    from jamming_interfaces.srv import SetLinePressure

    server = side.node.create_service(SetLinePressure, '/set_line_pressure',
                                      lambda request, response: response)
    _, url = start_bridge(ros_run, 'graph_period_s:=5.0', 'service_timeout_s:=1.0')
    with FoxgloveClient(url) as client:
        service = client.service('/set_line_pressure', timeout=20.0)
        side.node.destroy_service(server)
        deadline = time.monotonic() + 5.0
        while side.node.count_services('/set_line_pressure') and time.monotonic() < deadline:
            time.sleep(0.05)
        answer = client.call_service(service['id'], bytes(serialize_message(
            SetLinePressure.Request(line='actuator', setpoint_pa=16_000.0))))
    assert answer == {'op': 'serviceCallFailure', 'serviceId': service['id'], 'callId': 1,
                      'message': 'RuntimeError: service /set_line_pressure is not available '
                                 'after 1 s (is the stack up?)'}


def test_the_recorder_services_are_exposed_and_answer_through_the_bridge(
        ros_run: Any, tmp_path: Any) -> None:
    from rclpy.serialization import deserialize_message
    from std_srvs.srv import Trigger

    ros_run('jamming_control', 'recorder', '--ros-args', '-p',
            f'output_root:={tmp_path / "bags"}')
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        stop = client.service('/recorder/stop', timeout=20.0)
        assert stop['type'] == 'std_srvs/srv/Trigger'
        answer = client.call_service(stop['id'], b'\x00\x01\x00\x00\x00')
    assert isinstance(answer, bytes), answer
    response = deserialize_message(answer, Trigger.Response)
    assert response.success is False  # nothing is being recorded
    assert response.message


def test_services_outside_the_allow_list_are_not_exposed(ros_run: Any, side: Side) -> None:
    from std_srvs.srv import Trigger

    server = side.node.create_service(Trigger, '/bridge_test/secret',
                                      lambda _q, r: r)
    estop = side.node.create_service(Trigger, '/estop', lambda _q, r: r)
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        client.service('/estop')
        client.pump(1.0)
        names = {s['name'] for s in client.services.values()}
    side.node.destroy_service(server)
    side.node.destroy_service(estop)
    assert '/bridge_test/secret' not in names
    assert not any('/get_parameters' in n or 'change_state' in n for n in names)


# ------------------------------------------------------------------------------------------
# refusals: publishing and parameter writes


def test_a_client_publish_is_refused_when_the_bridge_allows_none(ros_run: Any) -> None:
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        assert 'clientPublish' not in client.server_info['capabilities']
        client.advertise('/turnbuckles/cable_target', 'jamming_interfaces/msg/CableTarget')
        status = client.wait_json('status', 10.0)
    assert status['level'] == 2
    assert status['message'] == 'Server does not support clientPublish capability'


def test_a_client_publish_outside_the_allow_list_is_refused_and_one_inside_reaches_ros(
        ros_run: Any, side: Side) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    _, url = start_bridge(ros_run, "client_publish_allow:=['/bridge_test/allowed']")
    received: list[str] = []
    subscription = side.node.create_subscription(
        String, '/bridge_test/allowed', lambda m: received.append(m.data), 10)
    refused: list[str] = []
    other = side.node.create_subscription(
        String, '/bridge_test/other', lambda m: refused.append(m.data), 10)
    with FoxgloveClient(url) as client:
        assert 'clientPublish' in client.server_info['capabilities']
        bad = client.advertise('/bridge_test/other', 'std_msgs/msg/String')
        status = client.wait_json('status', 10.0)
        good = client.advertise('/bridge_test/allowed', 'std_msgs/msg/String')
        client.pump(1.0)
        deadline = time.monotonic() + 10.0
        while not received and time.monotonic() < deadline:
            client.publish(bad, bytes(serialize_message(String(data='nope'))))
            client.publish(good, bytes(serialize_message(String(data='hello'))))
            client.pump(0.2)
    side.node.destroy_subscription(subscription)
    side.node.destroy_subscription(other)
    assert status['level'] == 2
    assert status['message'] == (
        'publishing to /bridge_test/other is not allowed: this bridge forwards client messages '
        'only on the topics of its client_publish_allow parameter (now: /bridge_test/allowed); '
        "restart it with -p client_publish_allow:=['/bridge_test/other'] to allow it")
    assert received and set(received) == {'hello'}
    assert refused == []


def test_parameters_are_readable_and_a_write_that_is_not_allowed_is_refused_and_changes_nothing(
        ros_run: Any, side: Side) -> None:
    from rcl_interfaces.msg import ParameterDescriptor

    side.node.declare_parameter('gain', 2.5, ParameterDescriptor(description='test gain'))
    name = f'/{side.node.get_name()}.gain'
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        deadline = time.monotonic() + 20.0
        while True:
            values = {p['name']: p for p in client.get_parameters([])['parameters']}
            if name in values and f'/{BRIDGE_NODE}.port' in values:
                break
            assert time.monotonic() < deadline, sorted(values)
            time.sleep(0.3)
        assert values[name]['value'] == 2.5
        assert values[f'/{BRIDGE_NODE}.address']['value'] == '127.0.0.1'
        answer = client.set_parameters([{'name': name, 'value': 7.0, 'type': 'float64'}])
        # The status may come before or after the answer.
        status = client.statuses[-1] if client.statuses else client.wait_json('status', 10.0)
    assert [(p['name'], p['value']) for p in answer['parameters']] == [(name, 2.5)]
    assert status['level'] == 2
    assert status['message'] == (
        f'parameter {name} is read-only through this bridge: restart it with '
        f"-p parameter_write_allow:=['{name}'] to allow writing it")
    assert side.node.get_parameter('gain').value == 2.5


def test_a_nodes_parameters_follow_its_parameter_events_once_read_without_the_bridge_keeping_its_clients(  # noqa: E501
        ros_run: Any, side: Side) -> None:
    from rclpy.parameter import Parameter as RosParameter
    from std_srvs.srv import Trigger

    side.node.declare_parameter('gain', 2.5)
    # An exposed service: the bridge keeps its client, which shows the graph query sees them.
    side.node.create_service(Trigger, '/reset', lambda _r, answer: answer)
    node = side.node.get_name()
    name = f'/{node}.gain'
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        wait_readable(client, name)
        # Values in: the bridge drops its list/get clients of this node (each one costs its
        # executor a wait-set entry on every wake-up) ...
        deadline = time.monotonic() + 10.0
        while True:
            clients = {n for n, _t in side.node.get_client_names_and_types_by_node(
                BRIDGE_NODE, '/')}
            if '/reset' in clients and not (
                    {f'/{node}/list_parameters', f'/{node}/get_parameters'} & clients):
                break
            assert time.monotonic() < deadline, f'the bridge still has {sorted(clients)}'
            time.sleep(0.2)
        # ... and a change made afterwards still reaches the client, from /parameter_events.
        side.node.set_parameters([RosParameter('gain', value=9.25)])
        deadline = time.monotonic() + 10.0
        while True:
            shown = client.get_parameters([name])['parameters']
            if shown and shown[0]['value'] == 9.25:
                break
            assert time.monotonic() < deadline, f'the bridge still shows {shown}'
            time.sleep(0.2)


def test_the_bridge_makes_no_parameter_clients_for_a_node_that_offers_no_parameter_services(
        ros_run: Any, side: Side, ros_context: Any) -> None:
    from rclpy.node import Node

    side.node.declare_parameter('gain', 2.5)
    mute = Node(f'bridge_test_mute_{os.getpid()}', context=ros_context,
                start_parameter_services=False)
    try:
        name = f'/{side.node.get_name()}.gain'
        _, url = start_bridge(ros_run)
        with FoxgloveClient(url) as client:
            wait_readable(client, name)
            # The graph was read with both nodes in it; five more refreshes (0.2 s apart)
            # would have made clients for the mute node, which could never answer them.
            time.sleep(1.0)
            assert mute.get_fully_qualified_name() in {
                f'{ns.rstrip("/")}/{n}' for n, ns in side.node.get_node_names_and_namespaces()}
            clients = {n for n, _t in side.node.get_client_names_and_types_by_node(
                BRIDGE_NODE, '/')}
            mute_name = mute.get_fully_qualified_name()
            assert not {f'{mute_name}/list_parameters', f'{mute_name}/get_parameters'} & clients
    finally:
        mute.destroy_node()


def test_a_parameter_write_on_the_allow_list_sets_the_node_parameter(
        ros_run: Any, side: Side) -> None:
    side.node.declare_parameter('gain', 2.5)
    name = f'/{side.node.get_name()}.gain'
    _, url = start_bridge(ros_run, f"parameter_write_allow:=['{name}']")
    with FoxgloveClient(url) as client:
        deadline = time.monotonic() + 20.0
        while name not in {p['name'] for p in client.get_parameters([name])['parameters']}:
            assert time.monotonic() < deadline
            time.sleep(0.3)
        answer = client.set_parameters([{'name': name, 'value': 7.0, 'type': 'float64'}])
    assert [(p['name'], p['value']) for p in answer['parameters']] == [(name, 7.0)]
    assert side.node.get_parameter('gain').value == 7.0


# ------------------------------------------------------------------------------------------
# connection graph, bind address


def test_the_connection_graph_names_the_publishing_and_subscribing_nodes(
        ros_run: Any, side: Side) -> None:
    from std_msgs.msg import String

    publisher = side.node.create_publisher(String, '/bridge_test/graph', 10)
    subscription = side.node.create_subscription(String, '/bridge_test/graph_in',
                                                 lambda _m: None, 10)
    me = f'/{side.node.get_name()}'
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        client.send_json({'op': 'subscribeConnectionGraph'})

        published: dict[str, list[str]] = {}
        subscribed: dict[str, list[str]] = {}

        def complete(message: Any) -> bool:
            if isinstance(message, dict) and message.get('op') == 'connectionGraphUpdate':
                published.update({t['name']: t['publisherIds']
                                  for t in message['publishedTopics']})
                subscribed.update({t['name']: t['subscriberIds']
                                   for t in message['subscribedTopics']})
            return me in published.get('/bridge_test/graph', []) and me in subscribed.get(
                '/bridge_test/graph_in', [])

        client.wait_for(complete, 15.0, 'a graph with the test node')
    side.node.destroy_publisher(publisher)
    side.node.destroy_subscription(subscription)


def test_the_bridge_listens_on_loopback_only_and_says_so_at_start(ros_run: Any) -> None:
    process, url = start_bridge(ros_run)
    port = int(url.rsplit(':', 1)[1])
    assert listening_addresses(port) == {'127.0.0.1'}
    assert re.search(rf'listening on ws://127\.0\.0\.1:{port}: bound to the loopback interface, '
                     r'only this machine can connect', process.log())
    assert 'client publishing: off; parameter writes: off (read-only)' in process.log()


def test_the_release_action_is_offered_as_a_service_that_answers_with_the_goal_result(
        ros_run: Any, side: Side) -> None:
    from rclpy.action import ActionServer
    from rclpy.serialization import deserialize_message, serialize_message

    from jamming_interfaces.action import Release

    goals: list[Any] = []

    def execute(handle: Any) -> Any:
        goals.append(handle.request)
        handle.succeed()
        return Release.Result(success=True, message='cables home, lines vented')

    server = ActionServer(side.node, Release, '/release', execute_callback=execute)
    _, url = start_bridge(ros_run)
    with FoxgloveClient(url) as client:
        service = client.service('/release', timeout=20.0)
        assert service['type'] == 'jamming_interfaces/action/Release'
        assert service['request']['schemaName'] == 'jamming_interfaces/action/Release_Goal'
        assert 'bool keep_vacuum' in service['request']['schema']
        answer = client.call_service(service['id'], bytes(serialize_message(
            Release.Goal(keep_vacuum=True))))
    server.destroy()
    assert isinstance(answer, bytes), answer
    result = deserialize_message(answer, Release.Result)
    assert (result.success, result.message) == (True, 'cables home, lines vented')
    assert [goal.keep_vacuum for goal in goals] == [True]
