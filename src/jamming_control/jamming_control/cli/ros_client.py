"""A small rclpy client for the ``jamming`` CLI: services, actions, topics, with timeouts.

One node per CLI process, spun by a background executor thread; every call blocks the calling
thread until its answer or its timeout. Ctrl-C during an action cancels the goal and waits for
the cancel result, so the rig is left in the hold state the result names.
"""

from __future__ import annotations

import importlib
import os
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

from jamming_control.errors import JammingControlError, StackUnreachableError


class RaceFreeActionClient(ActionClient):
    """An ActionClient without the request/response race of rclpy 7.1 (ros2/rclpy#1123).

    rclpy 7.1.5 registers a goal (result, cancel) request in its pending table only after
    sending it; a response taken by the executor thread in between is dropped ("Ignoring
    unexpected goal response ...") and the future never completes. Here sending and registering
    hold one lock, and a taken response waits for that lock before it is looked up (the fix
    rclpy took upstream in ros2/rclpy#1308).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._race_lock = threading.Lock()

    def send_goal_async(self, *args: Any, **kwargs: Any) -> Any:
        with self._race_lock:
            return super().send_goal_async(*args, **kwargs)

    def _get_result_async(self, *args: Any, **kwargs: Any) -> Any:
        with self._race_lock:
            return super()._get_result_async(*args, **kwargs)

    def _cancel_goal_async(self, *args: Any, **kwargs: Any) -> Any:
        with self._race_lock:
            return super()._cancel_goal_async(*args, **kwargs)

    async def execute(self, taken_data: Any) -> Any:
        with self._race_lock:
            pass  # a request sent just before its response was taken is registered now
        return await super().execute(taken_data)


class GoalCancelled(JammingControlError):  # noqa: N818  (a condition, not a failure)
    """The user cancelled a goal with Ctrl-C; ``result`` holds the goal's final result."""

    def __init__(self, result: Any) -> None:
        super().__init__('cancelled by the user')
        self.result = result


def import_type(name: str) -> Any:
    """Import a ROS interface type from ``pkg/msg/Type`` (or ``pkg/srv/...``, ``pkg/action``).

    :raises JammingControlError: the name is malformed or the type is not installed.
    """
    parts = name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise JammingControlError(f"interface type '{name}' is not of the form pkg/msg/Type")
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError) as error:
        raise JammingControlError(f"interface type '{name}' is not installed: {error}") from error


def message_to_dict(msg: Any) -> Any:
    """A message as plain Python data (dicts, lists, numbers, strings) for YAML/JSON output."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {field: message_to_dict(getattr(msg, field))
                for field in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == 'ndarray':
        return [message_to_dict(item) for item in msg]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if hasattr(msg, 'tolist'):
        return msg.tolist()
    return msg


class RosClient:
    """Context manager: ``with RosClient() as ros: ros.call(...)``."""

    def __init__(self, name: str = 'jamming_cli') -> None:
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.context = Context()
        # No rclpy signal handlers: Ctrl-C must reach the CLI as KeyboardInterrupt so it can
        # cancel the running goal while the context still works.
        rclpy.init(context=self.context, args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(f'{name}_{os.getpid()}', context=self.context)
        self.executor = MultiThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # One client per service or action for the client's life: destroying one after each
        # call, while the executor thread waits on it, made rclpy raise in that thread.
        self._service_clients: dict[tuple[Any, str], Any] = {}
        self._action_clients: dict[tuple[Any, str], RaceFreeActionClient] = {}
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='jamming-cli-spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        """Spin until :meth:`close`, whatever one wait or callback raises.

        rclpy raises in the executor thread when an entity is destroyed while the executor waits
        on it ("cannot use Destroyable because destruction was requested", e.g. a subscription
        of :meth:`messages`). Ending the thread there lost every later callback: a demo waited
        5 s for ground-truth messages that kept arriving.
        """
        while not self._closing.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # any error of one wait: see the docstring
                if self._closing.is_set() or not self.context.ok():
                    return

    def __enter__(self) -> RosClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop spinning and shut the context down (idempotent)."""
        self._closing.set()
        self._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        # rclpy's MultiThreadedExecutor.shutdown leaves its worker pool running until the
        # executor is garbage-collected: stop it now (a private attribute of rclpy 7.1).
        pool = getattr(self.executor, '_executor', None)
        if pool is not None:
            pool.shutdown(wait=True)
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)

    # ---------------------------------------------------------------- services
    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call a service; raise StackUnreachableError when it is absent or silent."""
        key = (srv_type, name)
        client = self._service_clients.get(key)
        if client is None:
            client = self._service_clients[key] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise StackUnreachableError(f'service {name} is not available (is the stack '
                                        'up? try: jamming up)')
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                client.remove_pending_request(future)
                raise StackUnreachableError(f'service {name} did not answer in {timeout} s')
            time.sleep(0.01)
        return future.result()

    # ---------------------------------------------------------------- actions
    def send_goal(self, action_type: Any, name: str, goal: Any,
                  on_feedback: Callable[[Any], None] | None = None,
                  timeout: float = 600.0) -> Any:
        """Send a goal and wait for its result; Ctrl-C cancels it (raises GoalCancelled)."""
        key = (action_type, name)
        client = self._action_clients.get(key)
        if client is None:
            client = self._action_clients[key] = RaceFreeActionClient(self.node, action_type,
                                                                      name)
        if not client.wait_for_server(timeout_sec=10.0):
            raise StackUnreachableError(f'action {name} is not available (is the stack '
                                        'up? try: jamming up)')
        callback = (lambda fb: on_feedback(fb.feedback)) if on_feedback else None
        sent = client.send_goal_async(goal, feedback_callback=callback)
        handle = self._wait(sent, 10.0, f'action {name} did not accept the goal')
        if not handle.accepted:
            raise JammingControlError(f'action {name} rejected the goal')
        result_future = handle.get_result_async()
        try:
            return self._wait(result_future, timeout, f'action {name} timed out').result
        except KeyboardInterrupt:
            handle.cancel_goal_async()
            result = self._wait(result_future, 30.0, f'action {name} did not end after '
                                'the cancel').result
            raise GoalCancelled(result) from None

    @staticmethod
    def _wait(future: Any, timeout: float, message: str) -> Any:
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise StackUnreachableError(message)
            time.sleep(0.01)
        return future.result()

    # ---------------------------------------------------------------- topics
    def topic_type(self, topic: str, timeout: float = 5.0) -> str:
        """The type name of a topic in the graph (``pkg/msg/Type``)."""
        deadline = time.monotonic() + timeout
        while True:
            for name, types in self.node.get_topic_names_and_types():
                if name == topic and types:
                    return str(types[0])
            if time.monotonic() > deadline:
                raise StackUnreachableError(f'topic {topic} has no publisher (is the stack up?)')
            time.sleep(0.1)

    def qos_for(self, topic: str) -> QoSProfile:
        """A subscription QoS compatible with the topic's publishers (latched topics latch)."""
        infos = self.node.get_publishers_info_by_topic(topic)
        qos = QoSProfile(depth=10)
        if infos and all(i.qos_profile.durability.name == 'TRANSIENT_LOCAL' for i in infos):
            qos.durability = infos[0].qos_profile.durability
        if infos and any(i.qos_profile.reliability.name == 'BEST_EFFORT' for i in infos):
            qos.reliability = infos[0].qos_profile.reliability.__class__.BEST_EFFORT
        return qos

    def messages(self, msg_type: Any, topic: str, count: int, timeout: float,
                 qos: QoSProfile | None = None) -> list[Any]:
        """Collect up to ``count`` messages (fewer if ``timeout`` s pass)."""
        received: list[Any] = []
        arrived = threading.Event()

        def store(msg: Any) -> None:
            received.append(msg)
            if len(received) >= count:
                arrived.set()

        subscription = self.node.create_subscription(msg_type, topic, store,
                                                     qos or QoSProfile(depth=10))
        try:
            arrived.wait(timeout)
        finally:
            self.node.destroy_subscription(subscription)
        return received[:count]
