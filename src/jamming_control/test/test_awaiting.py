"""Coroutine waits on a SingleThreadedExecutor (jamming_control.nodes.awaiting)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from jamming_control.nodes.awaiting import Signal, sleep, wait_for
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


@pytest.fixture
def node() -> Iterator[Node]:
    context = Context()  # its own: other tests in the process may use the default one
    rclpy.init(context=context)
    node = Node('awaiting_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _run(node: Node, coroutine: Any, limit_s: float = 5.0) -> tuple[Any, float]:
    """Spin ``node``'s executor until the coroutine's task is done; (its result, seconds)."""
    executor = node.executor
    t0 = time.monotonic()
    task = executor.create_task(coroutine)
    executor.spin_until_future_complete(task, timeout_sec=limit_s)
    assert task.done(), 'the coroutine did not finish'
    return task.result(), time.monotonic() - t0


def test_a_signal_set_from_another_thread_resumes_the_waiting_coroutine_at_once(
        node: Node) -> None:
    signal = Signal()
    setter = threading.Timer(0.2, signal.set)
    setter.start()
    # No traffic wakes this executor: only the signal's own wake-up can end the wait early.
    result, took = _run(node, wait_for(node, signal, None))
    setter.join()
    assert result is True
    assert 0.19 <= took < 0.5


def test_a_wait_that_times_out_returns_false_and_removes_its_timer(node: Node) -> None:
    timers_before = len(list(node.timers))
    result, took = _run(node, wait_for(node, Signal(), 0.3))
    assert result is False
    assert 0.29 <= took < 0.8
    assert len(list(node.timers)) == timers_before


def test_a_signal_set_before_the_wait_returns_true_without_waiting(node: Node) -> None:
    signal = Signal()
    signal.set()
    result, took = _run(node, wait_for(node, signal, 10.0))
    assert result is True
    assert took < 0.2


def test_a_signal_set_after_the_timeout_leaves_the_result_false(node: Node) -> None:
    signal = Signal()

    async def wait_then_set() -> bool:
        timed_out = await wait_for(node, signal, 0.1)
        signal.set()  # the source completing late must not overwrite the verdict
        return timed_out

    result, _took = _run(node, wait_then_set())
    assert result is False
    assert signal.is_set() and signal.wait(0.0)


def test_sleep_lets_its_time_pass_while_the_executor_runs_other_callbacks(node: Node) -> None:
    ticks: list[float] = []
    node.create_timer(0.05, lambda: ticks.append(time.monotonic()))
    _result, took = _run(node, sleep(node, 0.5))
    assert 0.49 <= took < 1.0
    assert len(ticks) >= 5  # the 20 Hz timer kept running during the sleep


def test_on_set_runs_callbacks_once_each_and_at_once_when_already_set() -> None:
    signal = Signal()
    calls: list[str] = []
    signal.on_set(lambda: calls.append('before'))
    signal.set()
    signal.set()
    signal.on_set(lambda: calls.append('after'))
    assert calls == ['before', 'after']
