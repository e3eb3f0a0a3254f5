"""The Foxglove bridge's message path: raw ROS subscriptions forwarded by one thread of its own.

Why not the bridge node's executor: rclpy's SingleThreadedExecutor rebuilds its wait set in
Python for every wake-up, over every entity of the node (the parameter and service clients the
bridge needs, timers, services), about 200-300 us per message on this machine, and the rig's
messages arrive one per wake-up (23 topics, ~340 messages/s): 7-10 % of a core for forwarding
alone (measured with bench/bench_bridge.py). A hand-written wait-set loop over the
subscriptions only (the version before this one) still cost ~90 us of Python per message: it
re-adds every subscription to the wait set on each wake-up.

Here the subscriptions live on a second node of the process (``<bridge>_forwarder``: no
parameter services, no rosout, no guard condition, global remappings ignored so ``__node:=``
does not rename it onto the bridge) spun by rclpy's ``EventsExecutor`` (C++, rclpy 7.1 pinned
in requirements/): the middleware's new-message callback queues an event, and the executor
takes the serialized message and calls the subscription's callback, which is the Foxglove
channel's ``log`` itself (foxglove-sdk's ``BaseChannel.log``, in Rust). No Python frame runs
per message.

The same node in a ROS context (DDS participant) of its own, with the forwarded topics'
readers only, was tried: in that run its middleware threads still cost 0.6 % of a core more
than a plain subscriber's (bench_bridge, docs/live_view.md), so the forwarder shares the
bridge's participant (one participant fewer for everyone to discover).

Threads: only the forwarding thread creates, spins and destroys the subscriptions (in rclpy
7.1.6 ``EventsExecutor.wake()`` called from another thread while it spins deadlocks, and
creating an entity calls it). Other threads ask through :meth:`Forwarder.subscribe` /
:meth:`Forwarder.unsubscribe` (thread-safe): the thread applies requests between spins of at
most :data:`SPIN_SLICE_S`, so a new route starts forwarding within that time (latched topics
deliver what they hold at once then).
"""

from __future__ import annotations

import contextlib
import ctypes
import threading
import traceback
from collections import deque
from collections.abc import Callable
from typing import Any

from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future

#: The forwarding thread's name, also its OS name (``/proc/<pid>/task/*/comm``).
THREAD_NAME = 'foxglove-fwd'
#: Longest time a subscribe/unsubscribe/close request waits for the forwarding thread, s.
SPIN_SLICE_S = 0.1


def name_os_thread(name: str) -> None:
    """Give the calling thread ``name`` (15 bytes at most) as its Linux name, if possible.

    Python does not set it (3.11), and per-thread CPU from /proc then cannot tell this thread
    from the executor's (bench/bench_bridge.py prints CPU by thread name).
    """
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(15, name.encode()[:15], 0, 0, 0)  # PR_SET_NAME


class Forwarder:
    """See the module docstring. ``close`` stops the thread and destroys the node."""

    def __init__(self, context: Any, name: str) -> None:
        self._context = context
        self._name = f'{name}_forwarder'
        self._lock = threading.Lock()
        self._requests: deque[tuple[str, str, Any, Any, Any]] = deque()
        self._routes: dict[str, Any] = {}
        self._closing = threading.Event()
        self._ready = threading.Event()
        self.node: Node | None = None
        self._thread = threading.Thread(target=self._run, name=THREAD_NAME, daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self.node is None:
            raise RuntimeError('the forwarding thread did not start')

    def subscribe(self, topic: str, msg_type: Any, qos: Any,
                  log: Callable[[bytes], Any]) -> None:
        """Forward ``topic``: ``log(cdr_bytes)`` per message (replaces an earlier route)."""
        with self._lock:
            self._requests.append(('add', topic, msg_type, qos, log))

    def unsubscribe(self, topic: str) -> None:
        with self._lock:
            self._requests.append(('remove', topic, None, None, None))

    def routes(self) -> list[str]:
        """The topics forwarded now (requests not yet applied excluded)."""
        return sorted(self._routes)

    def close(self) -> None:
        self._closing.set()
        self._thread.join(5.0)

    # ---------------------------------------------------------------- the thread
    def _apply_requests(self, node: Node) -> None:
        while True:
            with self._lock:
                if not self._requests:
                    return
                action, topic, msg_type, qos, log = self._requests.popleft()
            old = self._routes.pop(topic, None)
            if old is not None:
                node.destroy_subscription(old)
            if action == 'add':
                self._routes[topic] = node.create_subscription(msg_type, topic, log, qos,
                                                               raw=True)

    def _run(self) -> None:
        name_os_thread(THREAD_NAME)
        node = Node(self._name, context=self._context, use_global_arguments=False,
                    start_parameter_services=False, enable_rosout=False)
        executor = EventsExecutor(context=self._context)
        executor.add_node(node)
        self.node = node
        self._ready.set()
        try:
            while not self._closing.is_set() and self._context.ok():
                self._apply_requests(node)
                # rclpy 7.1.6's EventsExecutor.spin() takes no timeout: a future that never
                # completes (a new one each slice, so no done-callbacks pile up on it).
                executor.spin_until_future_complete(Future(), timeout_sec=SPIN_SLICE_S)
        except Exception:  # the context shut down (Ctrl-C) or the node is going away
            if not (self._closing.is_set() or not self._context.ok()):
                node.get_logger().fatal(f'forwarding stopped: {traceback.format_exc()}')
                raise
        finally:
            for subscription in self._routes.values():
                node.destroy_subscription(subscription)
            self._routes.clear()
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
