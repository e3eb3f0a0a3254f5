"""Lifecycle behaviour shared by the three driver nodes (regulator, valve board, turnbuckles).

What every driver node does, implemented once here:

- parameters with descriptors and ranges (:class:`~.params.Params`); ``autostart`` configures and
  activates the node on start so ``ros2 run`` brings it up in one step;
- ``configure`` builds the pure driver from the parameters and opens the port; ``activate``
  puts the device into its safe state, then polls it and accepts commands; ``deactivate``,
  ``shutdown``, an error and process exit put it into its safe state and log what was done;
- ``~/connection`` (latched) and ``/diagnostics`` report the link: connected, lost (with the
  cause), reconnect count, garbage and timeout counters;
- a watchdog on the steady clock: once armed by a command or a heartbeat from the supervisor
  (``heartbeat_topic``), silence for ``watchdog_timeout_s`` takes the device to its safe state
  (checked after every poll, or every :data:`WATCHDOG_CHECK_S` when the poll is slower);
- stale commands refused by their stamps (:mod:`jamming_control.command_age`): a command whose
  ``stamp`` is older than ``command_max_age_s`` (default: the watchdog time), measured skew-free
  against the supervisor's clock as its heartbeats show it, is refused with the age and the next
  step, sends nothing to the device and does not feed the watchdog (DDS resends what was sent
  during a network outage shorter than its lease: such a command must not undo the safe state the
  watchdog reached meanwhile); a zero stamp (unstamped, e.g. a hand-typed ``ros2 service call``)
  is accepted unless ``accept_unstamped`` is false. Refusals are logged and put on
  ``/diagnostics`` (WARN with the refusal for :data:`STALE_REPORT_S`, counters and the clock
  offset always);
- pure-layer errors are converted once, here, into failed responses and diagnostics.

Threading: every driver node runs on a SingleThreadedExecutor (:func:`run_node`), so timers and
service callbacks never run concurrently; the turnbuckle node's action is a coroutine and its
blocking work runs on per-finger worker threads that touch shared state under its lock. The
drivers are thread-safe in any case.
"""

from __future__ import annotations

import os
import re
import sys
import time
from abc import abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from jamming_sim.shutdown import StopSignals
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header

from jamming_control.command_age import CommandAgeGate, stamp_ns
from jamming_control.devices.transport import ConnectionState
from jamming_control.errors import JammingControlError
from jamming_control.nodes.params import Params
from jamming_interfaces.msg import Connection

#: QoS of latched state topics: late subscribers get the last message at once.
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: While active, the watchdog is checked at least this often, s: after every poll when the
#: poll is at least this frequent (no timer of its own: one wake-up less per check), else by a
#: timer of this period.
WATCHDOG_CHECK_S = 0.05

#: At process exit a driver waits this long for the supervisor (the publishers of its heartbeat
#: topic) to stop first, so the supervisor's last commands still land; then it goes safe, s.
SUPERVISOR_EXIT_WAIT_S = 2.0

#: ``command_max_age_s`` when neither it nor the watchdog is set, s.
DEFAULT_COMMAND_MAX_AGE_S = 1.0

#: After a stale command was refused, ``/diagnostics`` is WARN with the refusal this long, s
#: (then OK again, the refusal count staying in its values).
STALE_REPORT_S = 10.0

# The transport's "link lost (...); <what>, next attempt in N s; command rejected, not queued":
# true while a configured node reconnects, not after a failed configure (nothing retries then).
_RETRY_CLAUSE = re.compile(r'link lost \((?P<cause>.*)\); [^;]*, next attempt in [0-9.]+ s; '
                           r'command rejected, not queued')

_CONNECTION_STATES = {
    ConnectionState.CLOSED: Connection.STATE_DISCONNECTED,
    ConnectionState.CONNECTED: Connection.STATE_CONNECTED,
    ConnectionState.LOST: Connection.STATE_CONNECTING,
}


class NotActiveError(JammingControlError):
    """A command arrived while the node is not active; it was refused."""


@dataclass
class LinkReport:
    """What a driver node says about its device on ``~/connection`` and ``/diagnostics``."""

    state: int                      # Connection.STATE_*
    detail: str = ''
    rx_errors: int = 0
    reconnects: int = 0
    values: dict[str, str] = field(default_factory=dict)


class DriverNode(LifecycleNode):
    """Base class of the driver nodes; subclasses implement the ``device_*`` hooks.

    Hooks (all called from the executor thread):
    ``device_configure()`` builds the driver from parameters (raise ConfigError), ``device_open()``
    opens it, ``device_close()`` closes it (idempotent), ``device_poll()`` reads and publishes,
    ``device_safe_state(reason) -> str`` commands the safe state and says what it did,
    ``device_report() -> LinkReport`` describes the link.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        # rclpy's change_state service lets RCLError escape for a transition that does not exist
        # in the current state (e.g. configure while active), and the executor then ends the
        # whole process (ros2/rclpy#1209, fixed upstream by ros2/rclpy#1319 but not in the
        # pinned Jazzy wheel): refuse such a request with success=false instead.
        self._service_change_state.callback = self._refusing_unknown_transitions(
            self._service_change_state.callback)
        self._lifecycle_publishers: list[Any] = []
        self.params = Params(self)
        self.device_name = self.params.string(
            'device_name', self.get_name(), 'device name used in messages and diagnostics')
        self.frame_id = self.params.string('frame_id', self.get_name(),
                                           'frame_id of published headers')
        self.autostart = self.params.boolean(
            'autostart', False, 'configure and activate on start (for ros2 run)')
        self.poll_rate_hz = self.params.floating(
            'poll_rate_hz', 20.0, 'device polling rate, Hz', 0.1, 1000.0)
        self.watchdog_timeout_s = self.params.floating(
            'watchdog_timeout_s', 0.0,
            'safe state after this long without a command or supervisor heartbeat, s '
            '(0 disables; armed by the first command or heartbeat)', 0.0, 3600.0)
        self.heartbeat_topic = self.params.string(
            'heartbeat_topic', 'jamming/heartbeat', 'supervisor heartbeat (std_msgs/Header)')
        max_age = self.params.floating(
            'command_max_age_s', 0.0,
            'refuse a stamped command older than this, s, measured against the supervisor clock '
            'its heartbeats show (0: watchdog_timeout_s, or '
            f'{DEFAULT_COMMAND_MAX_AGE_S:.1f} s when the watchdog is off)', 0.0, 3600.0)
        self.command_max_age_s = max_age if max_age > 0.0 else (
            self.watchdog_timeout_s if self.watchdog_timeout_s > 0.0
            else DEFAULT_COMMAND_MAX_AGE_S)
        self.accept_unstamped = self.params.boolean(
            'accept_unstamped', True,
            'accept a command with a zero stamp (hand-typed ros2 calls, tools that do not stamp)')
        self.command_age = CommandAgeGate(self.command_max_age_s, self.accept_unstamped)
        self._stale_at: float | None = None  # steady time of the last stale refusal
        self.diagnostics_period_s = self.params.floating(
            'diagnostics_period_s', 1.0, 'period of /diagnostics messages, s', 0.05, 60.0)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._active = False
        self._configured = False
        self._poll_timer: Any = None
        self._watchdog_timer: Any = None
        self._watchdog_last: float | None = None
        self._watchdog_tripped = ''
        self._last_report: LinkReport | None = None
        self._last_poll_error = ''
        self._connection_since = Time()
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.connection_pub = self.create_publisher(Connection, '~/connection', LATCHED_QOS)
        self.create_subscription(Header, self.heartbeat_topic, self._on_heartbeat, 10)
        self.create_timer(self.diagnostics_period_s, self.publish_diagnostics, clock=self._steady)
        self._autostart_timer: Any = None
        if self.autostart:
            self._autostart_timer = self.create_timer(0.0, self._do_autostart)

    # ---------------------------------------------------------------- hooks
    @abstractmethod
    def device_configure(self) -> None: ...

    @abstractmethod
    def device_open(self) -> None: ...

    @abstractmethod
    def device_close(self) -> None: ...

    @abstractmethod
    def device_poll(self) -> None: ...

    @abstractmethod
    def device_safe_state(self, reason: str) -> str: ...

    @abstractmethod
    def device_report(self) -> LinkReport: ...

    # ---------------------------------------------------------------- lifecycle
    def create_lifecycle_publisher(self, *args: Any, **kwargs: Any) -> Any:
        """As LifecycleNode's, but remembered so :meth:`finish` can silence it at exit."""
        publisher = super().create_lifecycle_publisher(*args, **kwargs)
        self._lifecycle_publishers.append(publisher)
        return publisher

    def _refusing_unknown_transitions(self, callback: Callable[[Any, Any], Any]
                                      ) -> Callable[[Any, Any], Any]:
        def change_state(request: Any, response: Any) -> Any:
            try:
                return callback(request, response)
            except _rclpy.RCLError as error:
                self.get_logger().warning(
                    f'change_state: transition {request.transition.id} '
                    f"'{request.transition.label}' refused: {error}")
                response.success = False
                return response

        return change_state

    def _do_autostart(self) -> None:
        self.destroy_timer(self._autostart_timer)
        self._autostart_timer = None
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart: configure failed; the node stays unconfigured')
            return
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart: activate failed; the node stays inactive')

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.device_configure()
            self.device_open()
        except JammingControlError as error:
            self.get_logger().error(configure_failure_message(self.get_fully_qualified_name(),
                                                              str(error)))
            self._safe_close()
            self.publish_connection()
            return TransitionCallbackReturn.FAILURE
        self._configured = True
        self.get_logger().info(f'configured: {self.device_name} open')
        self.publish_connection()
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        what = self.go_safe('activation')
        self.get_logger().info(f'activating from a known state: {what}')
        if self.watchdog_timeout_s > 0.0:
            self.get_logger().info(watchdog_notice(
                self.watchdog_timeout_s, self.resolve_topic_name(self.heartbeat_topic),
                self.get_fully_qualified_name()))
        self._poll_timer = self.create_timer(1.0 / self.poll_rate_hz, self._poll,
                                             clock=self._steady)
        if self.watchdog_timeout_s > 0.0 and 1.0 / self.poll_rate_hz > WATCHDOG_CHECK_S:
            self._watchdog_timer = self.create_timer(WATCHDOG_CHECK_S, self._check_watchdog,
                                                     clock=self._steady)
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_polling()
        self.get_logger().info(f'deactivated; safe state: {self.go_safe("deactivate")}')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._safe_close()
        self._configured = False
        self.publish_connection()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.finish('shutdown')
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.finish('error')
        return TransitionCallbackReturn.SUCCESS

    def finish(self, reason: str, publish: bool = True) -> None:
        """Safe state and close, for shutdown, error and process exit; idempotent.

        ``publish=False`` publishes no reading while doing so. :func:`run_node` keeps the
        context valid until this has run, so the log line reaches /rosout; if the context is
        gone anyway (an external shutdown), the lifecycle publishers are silenced first, since
        publishing a reading from device_safe_state() would raise RCLError half-way through
        the safe state.
        """
        self._stop_polling()
        if not publish or not self.context.ok():
            for publisher in self._lifecycle_publishers:
                publisher.on_deactivate(None)
        if self._configured:
            text = f'{reason}: safe state: {self.go_safe(reason)}'
            if self.context.ok():
                self.get_logger().info(text)
            else:
                print(f'[{self.get_name()}] {text}', flush=True)  # /rosout is gone
        self._safe_close()
        self._configured = False

    def wait_for_supervisor_exit(self, spin_once: Callable[[float], None],
                                 stop: StopSignals, timeout_s: float) -> None:
        """At process exit: keep serving until nobody publishes the heartbeat any more.

        Blocks up to ``timeout_s`` (spinning with ``spin_once(seconds)``), less if a second
        stop signal arrives or the node is not active. Logs what it waited for and how long.
        """
        topic = self.resolve_topic_name(self.heartbeat_topic)
        publishers = self.count_publishers(topic)
        cause = stop.cause or 'exit'
        if not self._active or timeout_s <= 0.0:
            return
        if publishers == 0:
            self.get_logger().info(f'{cause}: no supervisor publishes {topic}; going safe now')
            return
        self.get_logger().info(f'{cause}: waiting up to {timeout_s:.1f} s for the supervisor '
                               f'({publishers} publisher(s) of {topic}) to stop first')
        t0 = time.monotonic()
        while (self.count_publishers(topic) > 0 and time.monotonic() - t0 < timeout_s
               and stop.count < 2 and self.context.ok()):
            spin_once(0.05)
        waited = time.monotonic() - t0
        if self.count_publishers(topic) > 0:
            self.get_logger().warning(f'{cause}: the supervisor still publishes {topic} after '
                                      f'{waited:.2f} s; going safe now')
        else:
            self.get_logger().info(f'{cause}: the supervisor stopped after {waited:.2f} s')

    def _stop_polling(self) -> None:
        self._active = False
        if self._poll_timer is not None:
            self.destroy_timer(self._poll_timer)
            self._poll_timer = None
        if self._watchdog_timer is not None:
            self.destroy_timer(self._watchdog_timer)
            self._watchdog_timer = None

    def _safe_close(self) -> None:
        try:
            self.device_close()
        except JammingControlError as error:
            self.get_logger().warning(f'closing {self.device_name}: {error}')

    def go_safe(self, reason: str) -> str:
        """Command the safe state; never raises (a failure is logged and returned as text)."""
        try:
            return self.device_safe_state(reason)
        except JammingControlError as error:
            text = f'could not reach the safe state ({reason}): {error}'
            self.get_logger().error(text)
            return text

    # ---------------------------------------------------------------- polling
    def _poll(self) -> None:
        try:
            self.device_poll()
            self._last_poll_error = ''
        except JammingControlError as error:
            text = str(error)
            # The same failure (its class) is logged once per 10 s: a lost port fails every
            # poll, with a changing "next attempt in ..." in the text.
            kind = type(error).__name__
            if kind != self._last_poll_error:
                self.get_logger().warning(f'poll: {text}')
            else:
                self.get_logger().warning(f'poll: {text}', throttle_duration_sec=10.0)
            self._last_poll_error = kind
        self.publish_connection()
        if self._watchdog_timer is None:
            self._check_watchdog()

    # ---------------------------------------------------------------- commands
    def require_active(self) -> None:
        """Raise NotActiveError unless the node is active (commands are never queued)."""
        if not self._active:
            raise NotActiveError(f'{self.get_name()} is not active: configure and activate it '
                                 'first (or start it with autostart:=true)')

    def note_command(self) -> None:
        """A command arrived: arm or feed the watchdog."""
        self._feed_watchdog()

    def check_fresh(self, what: str, stamp: Time) -> None:
        """Refuse a command older than ``command_max_age_s`` by its ``stamp`` (zero: unstamped).

        Called before anything is sent; a refusal is counted, logged by the caller and put on
        ``/diagnostics`` at once. Executor thread only.

        :raises StaleCommandError: with the age, the limit, the clock offset and the next step.
        """
        try:
            self.command_age.check(what, stamp_ns(stamp.sec, stamp.nanosec),
                                   self.get_clock().now().nanoseconds)
        except JammingControlError:
            self._stale_at = time.monotonic()
            self.publish_diagnostics()
            raise

    def guarded(self, action: Callable[[], str], what: str = '',
                stamp: Time | None = None) -> tuple[bool, str]:
        """Run a command; convert the package's errors into (accepted, message) once, here.

        With a ``stamp`` the command named ``what`` is first checked by :meth:`check_fresh`;
        a refused one neither runs nor feeds the watchdog.
        """
        try:
            self.require_active()
            if stamp is not None:
                self.check_fresh(what, stamp)
            self.note_command()
            return True, action()
        except JammingControlError as error:
            self.get_logger().warning(f'refused: {error}')
            return False, str(error)

    # ---------------------------------------------------------------- watchdog
    def _on_heartbeat(self, msg: Header) -> None:
        self.command_age.heartbeat(stamp_ns(msg.stamp.sec, msg.stamp.nanosec),
                                   self.get_clock().now().nanoseconds)
        self._feed_watchdog()

    def _feed_watchdog(self) -> None:
        self._watchdog_last = time.monotonic()
        self._watchdog_tripped = ''

    def _check_watchdog(self) -> None:
        if (self.watchdog_timeout_s <= 0.0 or self._watchdog_last is None
                or not self._active):
            return
        silent = time.monotonic() - self._watchdog_last
        if silent <= self.watchdog_timeout_s:
            return
        self._watchdog_last = None  # disarmed until the next command or heartbeat
        self._watchdog_tripped = (f'watchdog: no command or heartbeat for {silent:.2f} s '
                                  f'(limit {self.watchdog_timeout_s:.2f} s)')
        what = self.go_safe('watchdog')
        self.get_logger().error(f'{self._watchdog_tripped}; safe state: {what}')
        self.publish_diagnostics()

    # ---------------------------------------------------------------- reporting
    def stamp(self) -> Time:
        return self.get_clock().now().to_msg()

    def connection_message(self, report: LinkReport) -> Connection:
        """``report`` as a Connection message; ``since`` is when its state was entered."""
        previous = self._last_report
        if previous is None or (previous.state, previous.detail) != (report.state,
                                                                     report.detail):
            since = self.stamp()  # a state not published yet is entered now
        else:
            since = self._connection_since
        return Connection(device=self.device_name, state=report.state, detail=report.detail,
                          reconnects=report.reconnects, rx_errors=report.rx_errors, since=since)

    def publish_connection(self, force: bool = False) -> None:
        """Publish ``~/connection`` when the link report changed (or when forced).

        A change of state or detail, and also of the rx_errors / reconnects counters, is
        published (the topic is latched: a late subscriber must not read stale counters);
        ``since`` stays the time the current state was entered.
        """
        report = self.device_report() if self._configured else LinkReport(
            Connection.STATE_DISCONNECTED, 'not configured')
        previous = self._last_report
        if not force and previous is not None and (
                previous.state, previous.detail, previous.rx_errors, previous.reconnects) == (
                report.state, report.detail, report.rx_errors, report.reconnects):
            self._last_report = report
            return
        message = self.connection_message(report)
        self._connection_since = message.since
        self._last_report = report
        self.connection_pub.publish(message)
        if previous is not None and (previous.state, previous.detail) != (report.state,
                                                                          report.detail):
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        report = self._last_report or LinkReport(Connection.STATE_DISCONNECTED, 'not configured')
        status = DiagnosticStatus(name=f'{self.get_name()}: {self.device_name}',
                                  hardware_id=self.device_name)
        stale = self._stale_at is not None and time.monotonic() - self._stale_at < STALE_REPORT_S
        if report.state == Connection.STATE_CONNECTED and self._watchdog_tripped:
            status.level = DiagnosticStatus.WARN
            status.message = self._watchdog_tripped
        elif report.state == Connection.STATE_CONNECTED and stale:
            status.level = DiagnosticStatus.WARN
            status.message = self.command_age.last_refusal
        elif report.state == Connection.STATE_CONNECTED:
            status.level = DiagnosticStatus.OK
            status.message = 'connected' if self._active else 'connected, inactive'
        elif not self._configured:
            status.level = DiagnosticStatus.STALE
            status.message = report.detail or 'not configured'
        else:
            status.level = DiagnosticStatus.ERROR
            status.message = report.detail or 'disconnected'
        values = {'active': str(self._active), 'reconnects': str(report.reconnects),
                  'rx_errors': str(report.rx_errors), **self.command_age.report(),
                  **report.values}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.diagnostics_pub.publish(DiagnosticArray(header=Header(stamp=self.stamp()),
                                                     status=[status]))


def connection_code(state: ConnectionState) -> int:
    """Map a pure driver's connection state onto the Connection message constants."""
    return _CONNECTION_STATES[state]


def configure_failure_message(node: str, error: str) -> str:
    """The log line of a failed configure: the cause, and that nothing retries it.

    A driver's "link lost (...); ..., next attempt in N s" describes the reconnect of a
    configured node; after a failed configure the port is closed and no attempt follows, so the
    clause is replaced by the cause itself and the step that does retry.
    """
    text = _RETRY_CLAUSE.sub(lambda m: m.group('cause'), error)
    return (f'configure failed: {text}; the node stays unconfigured and does not retry: fix '
            f'the cause, then `ros2 lifecycle set {node} configure`')


def watchdog_notice(timeout_s: float, heartbeat_topic: str, node: str) -> str:
    """The log line of activation: what the supervisor watchdog needs (a hand-started driver)."""
    return (f'watchdog: once a command or heartbeat arrives, {timeout_s:.1f} s without a '
            f'command or a message on {heartbeat_topic} (std_msgs/msg/Header, the mode manager '
            f'publishes it at 10 Hz) takes the device to its safe state; started by hand '
            f'without the mode manager, publish it (`ros2 topic pub -r 10 {heartbeat_topic} '
            f'std_msgs/msg/Header`) or run with `-p watchdog_timeout_s:=0.0` ({node})')


def run_node(factory: Callable[[], DriverNode | Any], args: list[str] | None = None,
             multithreaded: bool = False, threads: int | None = None,
             spin_timeout_s: float = 0.1) -> int:
    """Jazzy main(): init, spin, and on exit put a driver into its safe state; return exit code.

    ``multithreaded`` spins a MultiThreadedExecutor (nodes with long-running action callbacks in a
    reentrant group) with ``threads`` threads (default: one per CPU); the default
    single-threaded executor serialises every callback. ``spin_timeout_s`` is how long one spin
    waits for work before the loop checks for a stop (a signal wakes it at once anyway; each
    timeout costs a wait-set rebuild, so a node with little traffic may pass a longer one).
    A parameter ROS refuses at start-up (out of range, wrong type) ends the process with one log
    line naming the parameter and exit code 2.

    Exit on SIGINT or SIGTERM (:class:`~jamming_sim.shutdown.StopSignals`: rclpy's own handler
    is off, so the context stays valid until the end): a driver first lets the supervisor stop
    (up to :data:`SUPERVISOR_EXIT_WAIT_S`, still serving commands and heartbeats; a second
    signal skips the wait), then puts its device into the safe state and logs it, and only then
    is the node destroyed and rclpy shut down. So under ``ros2 launch``, which signals every
    process at once, the order is supervisor, drivers, simulator (which waits for its ports to
    be closed), and nothing is logged to a dead /rosout.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    executor: SingleThreadedExecutor | MultiThreadedExecutor = (
        MultiThreadedExecutor(num_threads=threads) if multithreaded
        else SingleThreadedExecutor())
    with StopSignals(wake=executor.wake) as stop:
        try:
            node = factory()
            executor.add_node(node)
            while not stop.requested and node.context.ok():
                executor.spin_once(timeout_sec=spin_timeout_s)
            if isinstance(node, DriverNode) and node.context.ok():
                node.wait_for_supervisor_exit(
                    lambda seconds: executor.spin_once(timeout_sec=seconds), stop,
                    SUPERVISOR_EXIT_WAIT_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except (InvalidParameterValueException, ParameterException, JammingControlError) as error:
            rclpy.logging.get_logger('jamming').fatal(f'refusing to start: {error}')
            code = 2
        except _rclpy.RCLError:
            # The context was shut down from outside while a callback published: that is an
            # exit, not a failure. With the context still up it is a real error.
            if node is None or node.context.ok():
                raise
        finally:
            if isinstance(node, DriverNode):
                node.finish('process exit')
            executor.shutdown(timeout_sec=2.0)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    stuck = _end_worker_threads(executor, grace_s=1.0)
    if stuck:
        # A callback that never returns (e.g. a goal waiting for a control loop that was just
        # stopped) would keep the interpreter from exiting (concurrent.futures joins its
        # workers at exit) until launch escalates to SIGKILL. Everything that had to happen
        # at exit has happened: end the process here.
        print(f'exit: {len(stuck)} callback thread(s) still running ({", ".join(stuck)}); '
              'ending the process without waiting for them', file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(code)
    return code


def _end_worker_threads(executor: Any, grace_s: float) -> list[str]:
    """Stop a MultiThreadedExecutor's worker pool; return the threads still busy after it.

    Waits up to ``grace_s`` s for the workers; empty for a single-threaded executor.
    """
    pool = getattr(executor, '_executor', None)  # rclpy's ThreadPoolExecutor of the workers
    if pool is None:
        return []
    pool.shutdown(wait=False, cancel_futures=True)
    threads = list(getattr(pool, '_threads', ()))
    deadline = time.monotonic() + grace_s
    for thread in threads:
        thread.join(max(0.0, deadline - time.monotonic()))
    return [thread.name for thread in threads if thread.is_alive()]
