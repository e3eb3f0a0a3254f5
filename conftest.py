"""Workspace-wide pytest fixtures: ROS isolation, processes started as `ros2 run`, leak checks.

Every test run gets its own ROS_DOMAIN_ID (a lock file makes concurrent runs on one machine pick
different ones) and localhost-only discovery, set before anything can initialise rclpy.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent / 'tests'))

import harness

_LEASE: harness.DomainLease | None = None


def pytest_configure(config: pytest.Config) -> None:
    global _LEASE  # noqa: PLW0603  (one lease per session, released in pytest_unconfigure)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.pop('ROS_STATIC_PEERS', None)
    if 'JAMMING_TEST_DOMAIN_ID' in os.environ:
        os.environ['ROS_DOMAIN_ID'] = os.environ['JAMMING_TEST_DOMAIN_ID']
    else:
        _LEASE = harness.lease_domain()
        os.environ['ROS_DOMAIN_ID'] = str(_LEASE.domain_id)


def pytest_unconfigure(config: pytest.Config) -> None:
    if _LEASE is not None:
        _LEASE.release()


def pytest_report_header(config: pytest.Config) -> str:
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    """Fail the test if it leaves a child process, thread, pseudo-terminal or listening port."""
    before = harness.ResourceSnapshot.take()
    yield
    harness.assert_no_leaks(before)


@pytest.fixture(scope='session')
def ros_context() -> Iterator[Any]:
    """An initialised rclpy Context for the session (ROS tests only)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    yield context
    context.try_shutdown()


class RosProbe:
    """A node in the test process plus an executor to spin it while waiting."""

    def __init__(self, context: Any, name: str) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds``."""
        import time

        deadline = time.monotonic() + seconds
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))

    def wait_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        return harness.wait_until(predicate, timeout, interval=0.05, spin=self.spin)

    def node_visible(self, name: str, namespace: str = '/') -> bool:
        return (name, namespace) in self.node.get_node_names_and_namespaces()

    def wait_for_node(self, name: str, namespace: str = '/', timeout: float = 20.0,
                      process: harness.RosProcess | None = None) -> None:
        """Wait until node ``namespace/name`` is in the graph; raise with its log if not."""
        def up_or_dead() -> bool:
            return self.node_visible(name, namespace) or (process is not None
                                                          and not process.alive())

        if not self.wait_until(up_or_dead, timeout) or not self.node_visible(name, namespace):
            tail = process.tail() if process is not None else ''
            raise harness.HarnessError(
                f'node {namespace.rstrip("/")}/{name} did not appear within {timeout} s\n{tail}')

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call service ``name`` and return its response; raise HarnessError on timeout."""
        client = self.node.create_client(srv_type, name)
        try:
            if not self.wait_until(client.service_is_ready, timeout):
                raise harness.HarnessError(f'service {name} did not appear within {timeout} s')
            future = client.call_async(request)
            if not self.wait_until(future.done, timeout):
                raise harness.HarnessError(f'service {name} did not answer within {timeout} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def collect(self, msg_type: Any, topic: str, qos: Any = 10) -> list[Any]:
        """Subscribe to ``topic``; the returned list fills up as messages arrive."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def destroy(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def ros_probe(ros_context: Any, request: pytest.FixtureRequest) -> Iterator[RosProbe]:
    """A fresh probe node for one test."""
    probe = RosProbe(ros_context, f'test_probe_{os.getpid()}_{abs(hash(request.node.nodeid))}')
    yield probe
    probe.destroy()


@pytest.fixture
def ros_run(tmp_path: Path) -> Iterator[Callable[..., harness.RosProcess]]:
    """Start installed executables as `ros2 run` would; every one is stopped at teardown."""
    started: list[harness.RosProcess] = []

    def start(package: str, executable: str, *args: str, name: str | None = None,
              env: dict[str, str] | None = None) -> harness.RosProcess:
        process = harness.start_executable(package, executable, list(args), tmp_path / 'logs',
                                           name=name, env=env)
        started.append(process)
        return process

    yield start
    for process in reversed(started):
        process.stop()
