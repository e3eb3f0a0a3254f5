"""``foxglove_bridge``: the live ROS graph over the Foxglove WebSocket protocol (foxglove-sdk).

    ros2 run jamming_control foxglove_bridge                       # ws://127.0.0.1:8765
    ros2 run jamming_control foxglove_bridge --ros-args -p address:=0.0.0.0 -p port:=8765

What it does (the ROS 2 C++ ``foxglove_bridge`` is not installable here; this follows its
conventions):

- **Topics**: every topic of the graph with a publisher (matching ``topics``; hidden ones only
  with ``include_hidden``) is advertised as it appears and unadvertised as it disappears, with
  its ``ros2msg`` schema (the complete definition a bag stores, from
  :mod:`jamming_control.bag.msgdefs`) and encoding ``cdr``. A topic is subscribed to in ROS only
  while a client subscribes to it (raw: the serialized CDR is forwarded without decoding), with
  a QoS that matches every publisher (latched topics arrive at once), by the thread of
  :mod:`jamming_control.nodes.foxglove_forwarder` (not this node's executor: cost).
- **Services**: the services matching ``services`` (by default the stack's reset, estop,
  set_line_pressure, set_line_valve and recorder services) are Foxglove services with
  ``<Type>_Request``/``<Type>_Response`` ``ros2msg`` schemas; a call is deserialized, sent to
  the ROS service, and its response serialized back (rclpy has no raw service client).
- **Actions** matching ``actions`` (by default ``release``) are offered as Foxglove services
  too, ``<Type>_Goal`` in and ``<Type>_Result`` out: the call sends the goal through the
  action (its feedback is on the action's hidden topics) and answers when the goal has ended,
  so Foxglove's Call Service panel can press "release". The operator page uses the actions
  directly, for their feedback.
- **Parameters**: every node's parameters, named ``/node.parameter``, read-only: kept current
  from ``/parameter_events``. A write is refused with a status naming
  ``parameter_write_allow``, unless the name is in that list.
- **Client publishing**: off (the server does not offer ``clientPublish``) unless
  ``client_publish_allow`` names topics; then only those topics are forwarded into ROS.
- **Connection graph**: publishers, subscribers and service providers by node.
- Binds ``127.0.0.1`` unless ``address`` says otherwise, and logs where it listens at start.

Threads: the ROS executor (one thread) owns every rclpy entity; the Foxglove server calls the
listener and service handlers from its own threads, which only queue work for the executor
(guard condition) or wait on a future with a timeout.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import foxglove
from foxglove import (
    Capability,
    ConnectionGraph,
    MessageSchema,
    Parameter,
    ParameterType,
    Schema,
    Service,
    ServiceSchema,
    StatusLevel,
)
from rcl_interfaces.msg import Parameter as RosParameter
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.msg import ParameterType as RosParameterType
from rcl_interfaces.msg import ParameterValue as RosParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.action import get_action_names_and_types
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from jamming_control.cli.ros_client import RaceFreeActionClient
from jamming_control.errors import JammingControlError, MessageDefinitionError
from jamming_control.nodes.driver_base import run_node
from jamming_control.nodes.foxglove_forwarder import Forwarder
from jamming_control.nodes.params import Params
from jamming_control.nodes.recorder_node import message_class, subscription_qos
from jamming_control.view.policy import (
    DEFAULT_ACTIONS,
    DEFAULT_SERVICES,
    BridgePolicy,
    bind_notice,
    diff_topics,
    parameter_name,
    split_parameter_name,
)
from jamming_control.view.schemas import SchemaSource

SERVER_NAME = 'jamming foxglove_bridge'


def ros_value_to_native(value: Any) -> tuple[Any, ParameterType | None]:
    """An rcl_interfaces/ParameterValue as (Python value, Foxglove type hint); None if unset."""
    kind = value.type
    if kind == RosParameterType.PARAMETER_BOOL:
        return bool(value.bool_value), None
    if kind == RosParameterType.PARAMETER_INTEGER:
        return int(value.integer_value), None
    if kind == RosParameterType.PARAMETER_DOUBLE:
        return float(value.double_value), ParameterType.Float64
    if kind == RosParameterType.PARAMETER_STRING:
        return str(value.string_value), None
    if kind == RosParameterType.PARAMETER_BYTE_ARRAY:
        return bytes(b[0] if isinstance(b, bytes) else b for b in value.byte_array_value), \
            ParameterType.ByteArray
    if kind == RosParameterType.PARAMETER_BOOL_ARRAY:
        return [bool(v) for v in value.bool_array_value], None
    if kind == RosParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(v) for v in value.integer_array_value], None
    if kind == RosParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(v) for v in value.double_array_value], ParameterType.Float64Array
    if kind == RosParameterType.PARAMETER_STRING_ARRAY:
        return [str(v) for v in value.string_array_value], None
    return None, None


def native_to_ros_value(value: Any, hint: ParameterType | None) -> RosParameterValue:
    """A Foxglove parameter value as rcl_interfaces/ParameterValue (for an allowed write)."""
    out = RosParameterValue()
    if isinstance(value, bool):
        out.type, out.bool_value = RosParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int) and hint != ParameterType.Float64:
        out.type, out.integer_value = RosParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, (int, float)):
        out.type, out.double_value = RosParameterType.PARAMETER_DOUBLE, float(value)
    elif isinstance(value, str):
        out.type, out.string_value = RosParameterType.PARAMETER_STRING, value
    elif isinstance(value, bytes):
        out.type, out.byte_array_value = RosParameterType.PARAMETER_BYTE_ARRAY, list(value)
    elif isinstance(value, list) and all(isinstance(v, bool) for v in value):
        out.type, out.bool_array_value = RosParameterType.PARAMETER_BOOL_ARRAY, value
    elif isinstance(value, list) and all(isinstance(v, int) for v in value) and (
            hint != ParameterType.Float64Array):
        out.type, out.integer_array_value = RosParameterType.PARAMETER_INTEGER_ARRAY, value
    elif isinstance(value, list) and all(isinstance(v, (int, float)) for v in value):
        out.type = RosParameterType.PARAMETER_DOUBLE_ARRAY
        out.double_array_value = [float(v) for v in value]
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        out.type, out.string_array_value = RosParameterType.PARAMETER_STRING_ARRAY, value
    else:
        raise JammingControlError(f'cannot set a ROS parameter to {value!r}')
    return out


@dataclass
class _Topic:
    """An advertised topic; forwarded (``subscribed``) while ``clients`` is not empty."""

    name: str
    type_name: str
    channel: Any
    msg_type: Any
    clients: set[int] = field(default_factory=set)
    subscribed: bool = False


@dataclass
class _ParameterFetch:
    """The parameter service clients of one node; ``sent`` once its parameters were asked.

    The clients are destroyed (None) once the values arrived: from then on /parameter_events
    keeps them current, and every entity of this node costs each executor wake-up its share
    of rclpy's wait-set rebuild (two clients per node of the graph).
    """

    lister: Any
    getter: Any
    sent: bool = False


@dataclass
class _Service:
    """A ROS service, or an action offered as one (``is_action``: goal in, result out)."""

    name: str
    type_name: str
    client: Any
    srv_type: Any
    is_action: bool = False


class _Listener:
    """The Foxglove server's callbacks: each queues work for the executor or answers at once."""

    def __init__(self, bridge: FoxgloveBridgeNode) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._bridge.queue(lambda: self._bridge.client_subscribed(client.id, channel.topic))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._bridge.queue(lambda: self._bridge.client_unsubscribed(client.id, channel.topic))

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        self._bridge.client_advertised(client.id, channel)

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        self._bridge.client_unadvertised(client.id, client_channel_id)

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        self._bridge.client_message(client.id, client_channel_id, data)

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        return self._bridge.parameters(param_names)

    def on_set_parameters(self, client: Any, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        return self._bridge.set_parameters(parameters)

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        return None

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        return None

    def on_connection_graph_subscribe(self) -> None:
        self._bridge.graph_wanted(True)

    def on_connection_graph_unsubscribe(self) -> None:
        self._bridge.graph_wanted(False)


class FoxgloveBridgeNode(Node):
    """The bridge; see the module docstring. rclpy entities are touched by the executor only."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('foxglove_bridge', **kwargs)
        p = Params(self)
        self.address = p.string('address', '127.0.0.1',
                                'interface to listen on (127.0.0.1: this machine only)')
        port = p.integer('port', 8765, 'WebSocket port (0: any free port)', 0, 65535)
        topics = p.strings('topics', ['.*'], 'advertise topics matching any of these regexes '
                                             '(re.search on the full name)')
        include_hidden = p.boolean('include_hidden', False,
                                   'also advertise hidden topics (a name token starting with _)')
        services = p.strings('services', list(DEFAULT_SERVICES),
                             'expose services matching any of these regexes (re.search)')
        actions = p.strings('actions', list(DEFAULT_ACTIONS),
                            'offer actions matching any of these regexes as services (goal in, '
                            'result out; the call waits for the result)')
        self.action_timeout_s = p.floating('action_timeout_s', 120.0,
                                           'wait this long for an action result, s',
                                           1.0, 3600.0)
        publish_allow = p.strings('client_publish_allow', [],
                                  'exact topic names clients may publish on (empty: none)')
        write_allow = p.strings('parameter_write_allow', [],
                                'exact parameter names (/node.param) clients may set '
                                '(empty: every parameter read-only)')
        self.graph_period_s = p.floating('graph_period_s', 1.0,
                                         'look at the ROS graph this often, s', 0.05, 60.0)
        self.service_timeout_s = p.floating('service_timeout_s', 10.0,
                                            'wait this long for a ROS service answer, s',
                                            0.1, 600.0)
        backlog = p.integer('message_backlog_size', 1024,
                            'messages buffered per client before the oldest is dropped',
                            16, 1 << 20)
        self.policy = BridgePolicy.build(topics, services, include_hidden, publish_allow,
                                         write_allow, actions)
        self._schemas = SchemaSource()
        self._fx_lock = threading.Lock()
        self._fx_work: deque[Callable[[], None]] = deque()
        self._fx_wake = self.create_guard_condition(self._run_queued)
        self._fx_topics: dict[str, _Topic] = {}
        self._refused_types: dict[str, str] = {}
        self._fx_services: dict[str, _Service] = {}
        self._fx_parameters: dict[str, Parameter] = {}
        self._parameter_nodes: set[str] = set()
        self._parameter_clients: dict[str, _ParameterFetch] = {}
        self._client_channels: dict[tuple[int, int], Any] = {}
        self._fx_publishers: dict[str, Any] = {}
        self._graph_subscribers = 0
        self._graph_signature: Any = None
        self._fox_context = foxglove.Context()
        self._forwarder = Forwarder(self.context, self.get_name())
        capabilities = [Capability.Services, Capability.Parameters, Capability.ConnectionGraph]
        if self.policy.client_publish_allow:
            capabilities.append(Capability.ClientPublish)
        self._server = foxglove.start_server(
            name=SERVER_NAME, host=self.address, port=port, capabilities=capabilities,
            server_listener=_Listener(self), supported_encodings=['cdr'],
            context=self._fox_context, message_backlog_size=backlog)
        self.port = int(self._server.port)
        self.create_subscription(ParameterEvent, '/parameter_events', self._parameter_event, 100)
        self.create_timer(self.graph_period_s, self._refresh_graph)
        logger = self.get_logger()
        logger.info(bind_notice(self.address, self.port))
        publish = ', '.join(sorted(self.policy.client_publish_allow))
        writes = ', '.join(sorted(self.policy.parameter_write_allow))
        logger.info(f'client publishing: {"on " + publish if publish else "off"}; parameter '
                    f'writes: {"allowed on " + writes if writes else "off (read-only)"}; '
                    f'services matching: {", ".join(services) or "none"}')
        self._refresh_graph()

    # ---------------------------------------------------------------- executor work queue
    def queue(self, work: Callable[[], None]) -> None:
        """Run ``work`` in the executor thread soon (thread-safe)."""
        with self._fx_lock:
            self._fx_work.append(work)
        self._fx_wake.trigger()

    def _run_queued(self) -> None:
        while True:
            with self._fx_lock:
                if not self._fx_work:
                    return
                work = self._fx_work.popleft()
            try:
                work()
            except Exception as error:  # one failed request must not stop the others
                self.get_logger().error(f'bridge request failed: {error}')

    # ---------------------------------------------------------------- topics
    def _graph_topics(self) -> dict[str, str]:
        return {name: types[0] for name, types in self.get_topic_names_and_types()
                if len(types) == 1 and self.policy.wants_topic(name)
                and self.count_publishers(name) > 0}

    def _refresh_graph(self) -> None:
        current = {name: topic.type_name for name, topic in self._fx_topics.items()}
        change = diff_topics(current, self._graph_topics())
        for name in change.removed:
            self._remove_topic(name)
        for name, type_name in change.added.items():
            self._add_topic(name, type_name)
        services = dict(self.get_service_names_and_types())
        self._refresh_services(services)
        self._refresh_parameter_nodes(services)
        if self._graph_subscribers:
            self._publish_graph()

    def _add_topic(self, name: str, type_name: str) -> None:
        if self._refused_types.get(name) == type_name:
            return
        try:
            definition = self._schemas.topic(type_name)
            msg_type = message_class(type_name)
        except (MessageDefinitionError, JammingControlError) as error:
            self._refused_types[name] = type_name
            self.get_logger().warning(f'not advertising {name}: {error}')
            return
        schema = Schema(name=definition.type_name, encoding=definition.encoding,
                        data=definition.text.encode())
        channel = foxglove.Channel(name, schema=schema, message_encoding='cdr',
                                   context=self._fox_context)
        with self._fx_lock:
            self._fx_topics[name] = _Topic(name, type_name, channel, msg_type)
        self.get_logger().debug(f'advertising {name} [{type_name}]')

    def _remove_topic(self, name: str) -> None:
        with self._fx_lock:
            topic = self._fx_topics.pop(name, None)
        if topic is None:
            return
        if topic.subscribed:
            self._forwarder.unsubscribe(name)
            topic.subscribed = False
        topic.channel.close()

    def client_subscribed(self, client_id: int, name: str) -> None:
        """Executor thread: a client subscribed to ``name``; subscribe in ROS if first."""
        topic = self._fx_topics.get(name)
        if topic is None:
            return
        topic.clients.add(client_id)
        if not topic.subscribed:
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(name)]
            # The channel's log is the subscription's callback: the CDR bytes go to the
            # Foxglove server untouched, stamped with the time it gets them (the receive time).
            # The SDK's own (Rust) BaseChannel.log, not foxglove.Channel.log: that one is a
            # Python frame per message checking the encoding before it calls this one.
            self._forwarder.subscribe(name, topic.msg_type, subscription_qos(offered, 10),
                                      topic.channel.base.log)
            topic.subscribed = True

    def client_unsubscribed(self, client_id: int, name: str) -> None:
        """Executor thread: a client left ``name``; unsubscribe in ROS if it was the last."""
        topic = self._fx_topics.get(name)
        if topic is None:
            return
        topic.clients.discard(client_id)
        if not topic.clients and topic.subscribed:
            self._forwarder.unsubscribe(name)
            topic.subscribed = False

    # ---------------------------------------------------------------- services
    def _refresh_services(self, services: dict[str, list[str]]) -> None:
        """Expose the wanted ones of ``services`` (the graph's {name: types}) and actions."""
        wanted = {name: types[0] for name, types in services.items()
                  if len(types) == 1 and self.policy.wants_service(name)}
        wanted.update({name: types[0] for name, types in get_action_names_and_types(self)
                       if len(types) == 1 and self.policy.wants_action(name)
                       and name not in wanted})
        for name in [n for n, s in self._fx_services.items() if wanted.get(n) != s.type_name]:
            service = self._fx_services.pop(name)
            self._server.remove_services([name])
            if service.is_action:
                service.client.destroy()
            else:
                self.destroy_client(service.client)
        for name, type_name in wanted.items():
            if name in self._fx_services or self._refused_types.get(name) == type_name:
                continue
            is_action = '/action/' in type_name
            try:
                definition = (self._schemas.action(type_name) if is_action
                              else self._schemas.service(type_name))
                srv_type = message_class(type_name)
            except (MessageDefinitionError, JammingControlError) as error:
                self._refused_types[name] = type_name
                self.get_logger().warning(f'not exposing service {name}: {error}')
                continue
            client = (RaceFreeActionClient(self, srv_type, name) if is_action
                      else self.create_client(srv_type, name))
            service = _Service(name, type_name, client, srv_type, is_action)
            schema = ServiceSchema(
                type_name,
                request=MessageSchema(encoding='cdr', schema=Schema(
                    name=definition.request_name, encoding='ros2msg',
                    data=definition.request_text.encode())),
                response=MessageSchema(encoding='cdr', schema=Schema(
                    name=definition.response_name, encoding='ros2msg',
                    data=definition.response_text.encode())))
            handler = (self._action_handler(service) if is_action
                       else self._service_handler(service))
            self._server.add_services([Service(name, schema=schema, handler=handler)])
            self._fx_services[name] = service

    def _service_handler(self, service: _Service) -> Callable[[Any], bytes]:
        def handle(request: Any) -> bytes:
            """Server thread: CDR request in, CDR response out; raising fails the call.

            Blocks up to ``service_timeout_s`` for the server to match (the graph can show a
            service before this client has matched it) and as long again for the answer.
            """
            if request.encoding != 'cdr':
                raise ValueError(f'{service.name}: request encoding {request.encoding!r} is not '
                                 "supported, send 'cdr'")
            message = deserialize_message(request.payload, service.srv_type.Request)
            if not service.client.wait_for_service(timeout_sec=self.service_timeout_s):
                raise RuntimeError(f'service {service.name} is not available after '
                                   f'{self.service_timeout_s:g} s (is the stack up?)')
            future = service.client.call_async(message)
            done = threading.Event()
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(self.service_timeout_s):
                service.client.remove_pending_request(future)
                raise TimeoutError(f'service {service.name} did not answer within '
                                   f'{self.service_timeout_s:g} s')
            return bytes(serialize_message(future.result()))

        return handle

    def _action_handler(self, service: _Service) -> Callable[[Any], bytes]:
        def wait(future: Any, timeout: float, what: str) -> Any:
            done = threading.Event()
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(timeout):
                raise TimeoutError(f'action {service.name}: {what} within {timeout:g} s')
            return future.result()

        def handle(request: Any) -> bytes:
            """Server thread: a CDR goal in, the CDR result out once the goal has ended.

            Blocks up to ``service_timeout_s`` for the action server to match (the graph shows
            an action before this client has matched all its services), as long again for the
            goal response and up to ``action_timeout_s`` for the result.
            """
            if request.encoding != 'cdr':
                raise ValueError(f'{service.name}: request encoding {request.encoding!r} is not '
                                 "supported, send 'cdr'")
            goal = deserialize_message(request.payload, service.srv_type.Goal)
            if not service.client.wait_for_server(timeout_sec=self.service_timeout_s):
                raise RuntimeError(f'action {service.name} is not available after '
                                   f'{self.service_timeout_s:g} s (is the stack up?)')
            handle = wait(service.client.send_goal_async(goal), self.service_timeout_s,
                          'no goal response')
            if not handle.accepted:
                raise RuntimeError(f'action {service.name} rejected the goal')
            result = wait(handle.get_result_async(), self.action_timeout_s, 'no result')
            return bytes(serialize_message(result.result))

        return handle

    # ---------------------------------------------------------------- parameters
    def _refresh_parameter_nodes(self, services: dict[str, list[str]]) -> None:
        """Fetch the parameters of every node new in the graph that offers them.

        Clients are made only for a node whose ``list_parameters`` and ``get_parameters``
        ``services`` (the graph's {name: types}) are there: a node without parameter services
        would keep its two clients in every executor wake-up's wait set, never answered.
        """
        nodes = {f'{ns.rstrip("/")}/{name}' for name, ns in self.get_node_names_and_namespaces()
                 if not name.startswith('_')}
        for gone in set(self._parameter_clients) - nodes:
            self._release_fetch(self._parameter_clients.pop(gone))
            with self._fx_lock:
                self._parameter_nodes.discard(gone)
                for name in [n for n in self._fx_parameters if n.startswith(gone + '.')]:
                    del self._fx_parameters[name]
        own = self.get_fully_qualified_name()
        if own not in self._parameter_nodes:  # its own, read directly (no service round trip)
            values = []
            for name in self.list_parameters([], 0).names:
                try:
                    parameter = self.get_parameter(name)
                except ParameterUninitializedException:  # an empty list declared by type
                    continue
                values.append(self._parameter(parameter_name(own, name),
                                              parameter.get_parameter_value()))
            with self._fx_lock:
                self._parameter_nodes.add(own)
                self._fx_parameters.update({value.name: value for value in values})
        nodes.discard(own)
        forwarder = self._forwarder.node
        if forwarder is not None:
            nodes.discard(forwarder.get_fully_qualified_name())  # no parameters
        for node in sorted(nodes - set(self._parameter_clients)):
            if not (f'{node}/list_parameters' in services
                    and f'{node}/get_parameters' in services):
                continue  # not (yet) offered: looked at again on the next refresh
            self._parameter_clients[node] = _ParameterFetch(
                self.create_client(ListParameters, f'{node}/list_parameters'),
                self.create_client(GetParameters, f'{node}/get_parameters'))
        for node, fetch in self._parameter_clients.items():
            if not fetch.sent and fetch.lister is not None and (
                    fetch.lister.service_is_ready() and fetch.getter.service_is_ready()):
                fetch.sent = True
                with self._fx_lock:
                    self._parameter_nodes.add(node)
                self._fetch_parameters(node, fetch)

    def _fetch_parameters(self, node: str, fetch: _ParameterFetch) -> None:
        """Executor thread: list then get ``node``'s parameters, asynchronously."""
        def got_values(names: list[str], future: Any) -> None:
            response = future.result()
            if response is None:
                return
            values = [self._parameter(parameter_name(node, n), v)
                      for n, v in zip(names, response.values, strict=False)]
            with self._fx_lock:
                for value in values:
                    self._fx_parameters.setdefault(value.name, value)
            self.queue(lambda: self._release_fetch(fetch))  # not inside its own callback

        def got_names(future: Any) -> None:
            response = future.result()
            if response is None or self._parameter_clients.get(node) is not fetch:
                return
            names = list(response.result.names)
            fetch.getter.call_async(GetParameters.Request(names=names)).add_done_callback(
                lambda f: got_values(names, f))

        fetch.lister.call_async(ListParameters.Request()).add_done_callback(got_names)

    def _release_fetch(self, fetch: _ParameterFetch) -> None:
        """Executor thread: destroy ``fetch``'s clients (done, or its node left)."""
        for client in (fetch.lister, fetch.getter):
            if client is not None:
                self.destroy_client(client)
        fetch.lister = fetch.getter = None

    @staticmethod
    def _parameter(name: str, value: Any) -> Parameter:
        native, hint = ros_value_to_native(value)
        if native is None:
            return Parameter(name)
        return Parameter(name, value=native, type=hint)

    def _parameter_event(self, event: ParameterEvent) -> None:
        changed = []
        with self._fx_lock:
            if event.node not in self._parameter_nodes:
                return
            for item in (*event.new_parameters, *event.changed_parameters):
                parameter = self._parameter(parameter_name(event.node, item.name), item.value)
                self._fx_parameters[parameter.name] = parameter
                changed.append(parameter)
            for item in event.deleted_parameters:
                self._fx_parameters.pop(parameter_name(event.node, item.name), None)
        if changed:
            self._server.publish_parameter_values(changed)

    def parameters(self, names: list[str]) -> list[Parameter]:
        """Server thread: the cached values of ``names`` (all when empty)."""
        with self._fx_lock:
            if not names:
                return [self._fx_parameters[n] for n in sorted(self._fx_parameters)]
            return [self._fx_parameters[n] for n in names if n in self._fx_parameters]

    def set_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        """Server thread: refuse writes not allowed; set allowed ones (waits for the node)."""
        for parameter in parameters:
            refusal = self.policy.write_refusal(parameter.name)
            if refusal:
                self.get_logger().warning(refusal)
                self._server.publish_status(refusal, StatusLevel.Error)
                continue
            try:
                self._write_parameter(parameter)
            except (JammingControlError, TimeoutError) as error:
                self._server.publish_status(str(error), StatusLevel.Error)
        return self.parameters([parameter.name for parameter in parameters])

    def _write_parameter(self, parameter: Parameter) -> None:
        node, name = split_parameter_name(parameter.name)
        value = native_to_ros_value(parameter.get_value(), parameter.type)
        done = threading.Event()
        result: list[Any] = []

        def send() -> None:
            client = self.create_client(SetParameters, f'{node}/set_parameters')

            def finished(future: Any) -> None:
                result.append(future.result())
                done.set()
                self.queue(lambda: self.destroy_client(client))

            client.call_async(SetParameters.Request(parameters=[
                RosParameter(name=name, value=value)])).add_done_callback(finished)

        self.queue(send)
        if not done.wait(self.service_timeout_s):
            raise TimeoutError(f'{node} did not answer the parameter write within '
                               f'{self.service_timeout_s:g} s')
        response = result[0]
        outcome = response.results[0] if response is not None and response.results else None
        if outcome is None or not outcome.successful:
            reason = outcome.reason if outcome is not None else 'no answer'
            raise JammingControlError(f'{node} refused {name}: {reason}')
        with self._fx_lock:
            self._fx_parameters[parameter.name] = self._parameter(parameter.name, value)

    # ---------------------------------------------------------------- client publishing
    def client_advertised(self, client_id: int, channel: Any) -> None:
        """Server thread: a client offers to publish; only allowed topics get a publisher."""
        refusal = self.policy.publish_refusal(channel.topic)
        if not refusal and channel.encoding != 'cdr':
            refusal = (f'publishing to {channel.topic} needs encoding cdr, got '
                       f'{channel.encoding!r}')
        if refusal:
            self.get_logger().warning(refusal)
            self._server.publish_status(refusal, StatusLevel.Error)
            return
        key = (client_id, channel.id)

        def create() -> None:
            publisher = self._fx_publishers.get(channel.topic)
            if publisher is None:
                try:
                    msg_type = message_class(channel.schema_name)
                except JammingControlError as error:
                    self._server.publish_status(f'publishing to {channel.topic}: {error}',
                                                StatusLevel.Error)
                    return
                publisher = self.create_publisher(msg_type, channel.topic, 10)
                self._fx_publishers[channel.topic] = publisher
            with self._fx_lock:
                self._client_channels[key] = publisher

        self.queue(create)

    def client_unadvertised(self, client_id: int, channel_id: int) -> None:
        with self._fx_lock:
            self._client_channels.pop((client_id, channel_id), None)

    def client_message(self, client_id: int, channel_id: int, data: bytes) -> None:
        """Server thread: publish the client's CDR bytes, if its channel was allowed."""
        with self._fx_lock:
            publisher = self._client_channels.get((client_id, channel_id))
        if publisher is not None:
            publisher.publish(bytes(data))

    # ---------------------------------------------------------------- connection graph
    def graph_wanted(self, wanted: bool) -> None:
        """Server thread: the first client subscribed, or the last one left."""
        with self._fx_lock:
            self._graph_subscribers = 1 if wanted else 0
            self._graph_signature = None
        if wanted:
            self.queue(self._publish_graph)

    def _publish_graph(self) -> None:
        def names(infos: Any) -> list[str]:
            return sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos})

        published: dict[str, list[str]] = {}
        subscribed: dict[str, list[str]] = {}
        for topic, _types in self.get_topic_names_and_types():
            if publishers := names(self.get_publishers_info_by_topic(topic)):
                published[topic] = publishers
            if subscribers := names(self.get_subscriptions_info_by_topic(topic)):
                subscribed[topic] = subscribers
        providers: dict[str, list[str]] = {}
        for name, namespace in self.get_node_names_and_namespaces():
            node = f'{namespace.rstrip("/")}/{name}'
            try:
                services = self.get_service_names_and_types_by_node(name, namespace)
            except Exception:  # the node left between the two graph queries
                continue
            for service, _types in services:
                providers.setdefault(service, []).append(node)
        signature = (sorted(published.items()), sorted(subscribed.items()),
                     sorted(providers.items()))
        with self._fx_lock:
            if signature == self._graph_signature:
                return
            self._graph_signature = signature
        graph = ConnectionGraph()
        for topic, ids in published.items():
            graph.set_published_topic(topic, ids)
        for topic, ids in subscribed.items():
            graph.set_subscribed_topic(topic, ids)
        for service, ids in providers.items():
            graph.set_advertised_service(service, sorted(ids))
        self._server.publish_connection_graph(graph)

    # ---------------------------------------------------------------- shutdown
    def destroy_node(self) -> None:
        self._forwarder.close()
        self._server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control foxglove_bridge``."""
    return run_node(FoxgloveBridgeNode, args, spin_timeout_s=1.0)  # nothing of its own polls


if __name__ == '__main__':
    raise SystemExit(main())
