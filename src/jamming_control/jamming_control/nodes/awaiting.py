"""Waiting without holding an executor thread: coroutine callbacks on a SingleThreadedExecutor.

A node whose action or service callbacks must wait for another thread (the mode manager's
control loop, a driver's arming worker) used to block a MultiThreadedExecutor worker in
``threading.Event.wait``. On these rclpy wheels that executor costs far more than the callbacks
themselves (every wake-up rebuilds the wait set in Python and hands the callback to a worker;
``docs/performance.md``). With this module the callbacks are coroutines (``async def``) on a
SingleThreadedExecutor that ``await``:

- :class:`Signal`: a one-shot flag any thread sets (``threading.Event``'s ``set`` / ``is_set`` /
  ``wait``), which also completes the rclpy futures registered on it;
- :func:`wait_for`: a Signal, an rclpy Future (a service call's) or nothing (a sleep), with an
  optional timeout from an rclpy timer of the node (so it also fires when the other thread is
  stuck), returning whether the awaited thing completed;
- :func:`run_in`: blocking work run on a worker (a ``concurrent.futures`` executor), its result
  or exception returned to the coroutine.

The futures it awaits are bound to the node's executor and carry a no-op done callback, so
completing one from any thread schedules a task on the executor, which triggers its guard
condition and wakes it: the waiting coroutine resumes at once, not at the next message.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.task import Future


class Signal:
    """A one-shot, thread-safe flag: threads ``wait()`` on it, coroutines :func:`wait_for` it."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._lock = threading.Lock()
        self._callbacks: list[Callable[[], None]] = []

    def set(self) -> None:
        """Set the flag (idempotent) and run the callbacks registered so far, in this thread."""
        with self._lock:
            self._event.set()
            callbacks, self._callbacks = self._callbacks, []
        for callback in callbacks:
            callback()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block the calling thread until set or ``timeout`` s; whether it is set."""
        return self._event.wait(timeout)

    def on_set(self, callback: Callable[[], None]) -> None:
        """Run ``callback()`` once the flag is set (now, in this thread, if it is already)."""
        with self._lock:
            if not self._event.is_set():
                self._callbacks.append(callback)
                return
        callback()


def wake_future(node: Any) -> Future:
    """A future of ``node``'s executor whose completion, from any thread, wakes that executor."""
    future = Future(executor=node.executor)
    future.add_done_callback(lambda _future: None)  # completing it schedules a task: a wake-up
    return future


async def wait_for(node: Any, source: Signal | Future | None, timeout: float | None) -> bool:
    """Await ``source`` (None: nothing, a sleep) for up to ``timeout`` s (None: no limit).

    Returns True once ``source`` completed (a Signal set, a Future done or cancelled), False
    when the timeout came first. Call it from a coroutine callback running on ``node``'s
    executor; the timeout is an rclpy timer of ``node`` (destroyed when this returns).
    """
    done = wake_future(node)
    lock = threading.Lock()

    def finish(value: bool) -> None:
        with lock:  # the source and the timer may both fire: the first one wins
            if not done.done():
                done.set_result(value)

    if isinstance(source, Signal):
        source.on_set(lambda: finish(True))
    elif source is not None:
        source.add_done_callback(lambda _future: finish(True))
    if done.done():
        return bool(done.result())
    if timeout is None:
        return bool(await done)
    if timeout <= 0.0:
        return False
    timer = node.create_timer(timeout, lambda: finish(False),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        return bool(await done)
    finally:
        node.destroy_timer(timer)


async def sleep(node: Any, seconds: float) -> None:
    """Let ``seconds`` s pass without holding the executor (an rclpy timer of ``node``)."""
    await wait_for(node, None, seconds)


async def run_in(node: Any, pool: Executor, work: Callable[[], Any]) -> Any:
    """Run ``work()`` on ``pool`` and await it; its result, or its exception raised here."""
    done = wake_future(node)
    lock = threading.Lock()

    def finished(job: Any) -> None:
        with lock:
            if done.done():
                return
            if job.cancelled():
                done.set_exception(RuntimeError('the worker was shut down before it ran'))
                return
            error = job.exception()
            if error is not None:
                done.set_exception(error)
            else:
                done.set_result(job.result())

    pool.submit(work).add_done_callback(finished)
    return await done
