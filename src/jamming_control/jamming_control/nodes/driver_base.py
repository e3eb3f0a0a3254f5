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
  (``heartbeat_topic``), silence for ``watchdog_timeout_s`` takes the device to its safe state;
- pure-layer errors are converted once, here, into failed responses and diagnostics.

Threading: timers and service callbacks share the node's default (mutually exclusive) callback
group, so they never run concurrently; the turnbuckle node's action runs in a reentrant group
and only touches shared state under its lock. The drivers are thread-safe in any case.
"""

from __future__ import annotations

import time
from abc import abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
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
from std_msgs.msg import Header

from jamming_control.devices.transport import ConnectionState
from jamming_control.errors import JammingControlError
from jamming_control.nodes.params import Params
from jamming_interfaces.msg import Connection

#: QoS of latched state topics: late subscribers get the last message at once.
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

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
        self.diagnostics_period_s = self.params.floating(
            'diagnostics_period_s', 1.0, 'period of /diagnostics messages, s', 0.05, 60.0)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._active = False
        self._configured = False
        self._poll_timer: Any = None
        self._watchdog_last: float | None = None
        self._watchdog_tripped = ''
        self._last_report: LinkReport | None = None
        self._last_poll_error = ''
        self._connection_since = Time()
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.connection_pub = self.create_publisher(Connection, '~/connection', LATCHED_QOS)
        self.create_subscription(Header, self.heartbeat_topic, self._on_heartbeat, 10)
        self.create_timer(self.diagnostics_period_s, self.publish_diagnostics, clock=self._steady)
        self.create_timer(0.05, self._check_watchdog, clock=self._steady)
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
            self.get_logger().error(f'configure failed: {error}')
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
        self._poll_timer = self.create_timer(1.0 / self.poll_rate_hz, self._poll,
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

        ``publish=False`` (process exit) publishes nothing while doing so.
        """
        self._stop_polling()
        if not publish or not self.context.ok():
            # Process exit after SIGINT/SIGTERM: rclpy's signal handler shuts the context down
            # (from its own thread, so possibly only now), and publishing a reading from
            # device_safe_state() would raise RCLError ("publisher's context is invalid")
            # half-way through the safe state, skip the close and end the process with a
            # traceback. Nobody can receive it at exit anyway.
            for publisher in self._lifecycle_publishers:
                publisher.on_deactivate(None)
        if self._configured:
            self.get_logger().info(f'{reason}: safe state: {self.go_safe(reason)}')
        self._safe_close()
        self._configured = False

    def _stop_polling(self) -> None:
        self._active = False
        if self._poll_timer is not None:
            self.destroy_timer(self._poll_timer)
            self._poll_timer = None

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

    # ---------------------------------------------------------------- commands
    def require_active(self) -> None:
        """Raise NotActiveError unless the node is active (commands are never queued)."""
        if not self._active:
            raise NotActiveError(f'{self.get_name()} is not active: configure and activate it '
                                 'first (or start it with autostart:=true)')

    def note_command(self) -> None:
        """A command arrived: arm or feed the watchdog."""
        self._feed_watchdog()

    def guarded(self, action: Callable[[], str]) -> tuple[bool, str]:
        """Run a command; convert the package's errors into (accepted, message) once, here."""
        try:
            self.require_active()
            self.note_command()
            return True, action()
        except JammingControlError as error:
            self.get_logger().warning(f'refused: {error}')
            return False, str(error)

    # ---------------------------------------------------------------- watchdog
    def _on_heartbeat(self, _msg: Header) -> None:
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
        if report.state == Connection.STATE_CONNECTED and not self._watchdog_tripped:
            status.level = DiagnosticStatus.OK
            status.message = 'connected' if self._active else 'connected, inactive'
        elif report.state == Connection.STATE_CONNECTED:
            status.level = DiagnosticStatus.WARN
            status.message = self._watchdog_tripped
        elif not self._configured:
            status.level = DiagnosticStatus.STALE
            status.message = report.detail or 'not configured'
        else:
            status.level = DiagnosticStatus.ERROR
            status.message = report.detail or 'disconnected'
        values = {'active': str(self._active), 'reconnects': str(report.reconnects),
                  'rx_errors': str(report.rx_errors), **report.values}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.diagnostics_pub.publish(DiagnosticArray(header=Header(stamp=self.stamp()),
                                                     status=[status]))


def connection_code(state: ConnectionState) -> int:
    """Map a pure driver's connection state onto the Connection message constants."""
    return _CONNECTION_STATES[state]


def run_node(factory: Callable[[], DriverNode | Any], args: list[str] | None = None,
             multithreaded: bool = False, threads: int | None = None) -> int:
    """Jazzy main(): init, spin, and on exit put a driver into its safe state; return exit code.

    ``multithreaded`` spins a MultiThreadedExecutor (nodes with long-running action callbacks in a
    reentrant group) with ``threads`` threads (default: one per CPU); the default
    single-threaded executor serialises every callback.
    A parameter ROS refuses at start-up (out of range, wrong type) ends the process with one log
    line naming the parameter and exit code 2.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        executor = (MultiThreadedExecutor(num_threads=threads) if multithreaded
                    else SingleThreadedExecutor())
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterValueException, ParameterException, JammingControlError) as error:
        rclpy.logging.get_logger('jamming').fatal(f'refusing to start: {error}')
        code = 2
    except _rclpy.RCLError:
        # A callback was publishing when SIGINT/SIGTERM shut the context down: that is the
        # requested exit, not a failure. With the context still up it is a real error.
        if node is None or node.context.ok():
            raise
    finally:
        if isinstance(node, DriverNode):
            node.finish('process exit', publish=False)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
