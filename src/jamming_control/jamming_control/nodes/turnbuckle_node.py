"""``turnbuckle_node``: the fingers' cable-tensioning turnbuckles on ODrive drives (CAN Simple).

Interfaces:

- ``~/joint_states`` ``sensor_msgs/JointState``: ``<finger>_turnbuckle`` angle (rad), velocity
  (rad/s), effort (turnbuckle torque, N m);
- ``~/cable_states`` ``jamming_interfaces/CableState``: one message per finger per cycle, cable
  travel (m) and tension estimate (N), axis state and errors, contact flag;
- ``~/cable_target`` ``jamming_interfaces/CableTarget`` (subscription): streaming travel or
  tension targets;
- ``~/move_cable`` ``jamming_interfaces/action/MoveCable``: a move with feedback, optional stop on
  contact (tension rise or travel stall), timeout and cancel (cancel holds where the cable is);
- ``~/estop``, ``~/clear_errors`` ``std_srvs/Trigger``; ``~/connection`` (latched),
  ``/diagnostics``.

The drives' link, for the mode manager and the operator: ``~/connection`` carries the bus state
(CONNECTED / CONNECTING while reopening / SILENT when a drive is not heard / FAULT on an axis
error), ``rx_errors`` (lines the adapter garbled plus frames of a wrong length, all dropped) and
``reconnects``; its ``values`` and the ``/diagnostics`` status carry ``rx_errors``,
``garbled_lines``, ``malformed_frames`` and per finger ``<finger>.heard`` (``yes``/``no``),
``<finger>.last_heard_s`` (seconds since its last heartbeat, ``never``) and
``<finger>.firmware`` (Get_Version's answer, ``unknown`` until it came). Each ``CableState``
carries the same per finger in its ``connection`` (SILENT with the age when not heard).

Firmware: at configure every drive is asked for Get_Version; the versions are logged, and a
drive whose firmware the driver does not speak (0.5.x, or no answer while it heartbeats) is
refused at arm time with a message naming the version found.

``~/move_cable`` accepts every goal while the node runs and aborts a goal it cannot run (unknown
finger or mode, not active, limits, e-stop latched) with the reason in ``Result.message``.

Every target is checked against the finger's travel and tension limits before any frame is
sent. A cable target or goal whose ``stamp`` is older than ``command_max_age_s`` is refused
on arrival, and nothing sent (:mod:`.driver_base`): a refused goal is aborted with the reason.
Travel moves are ramped here at ``max_speed_m_s`` so a stop is immediate. Safe state: every
axis IDLE (no torque). The CAN bus is opened in ``configure`` with ``can_interface``,
``can_channel`` and ``can_bitrate`` (socketcan, slcan, virtual ...); when it fails it is reopened
with bounded backoff and the axes stay disarmed until the next command. An ``slcan`` bus is
read by :class:`~jamming_control.devices.slcan_chunked.ChunkedSlcanBus` (chunks, not bytes).

Threading: a SingleThreadedExecutor runs the polling timer, the services and the action, whose
execute callback is a coroutine that awaits (:mod:`.awaiting`) instead of holding a thread.
What can block, arming an axis (it waits up to ``confirm_timeout_s`` for the drive's
heartbeat), runs on the finger's own command lane, one worker thread per finger: a finger's
targets and moves are applied in the order they came, and arming one finger stalls neither the
polling timer nor the other finger.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import can
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from jamming_control.devices import odrive_driver as odrive
from jamming_control.devices import odrive_firmware as odrive_fw
from jamming_control.devices.cable_motion import ContactDetector, ContactSettings, TravelRamp
from jamming_control.devices.odrive_codec import ControlMode
from jamming_control.devices.slcan_chunked import ChunkedSlcanBus
from jamming_control.devices.transport import Backoff, ConnectionState, Reconnector
from jamming_control.errors import (
    ConfigError,
    JammingControlError,
    LimitError,
    NotConnectedError,
    StateError,
)
from jamming_control.nodes.awaiting import run_in, sleep
from jamming_control.nodes.driver_base import DriverNode, LinkReport, connection_code, run_node
from jamming_interfaces.action import MoveCable
from jamming_interfaces.msg import CableState, CableTarget, Connection

#: Samples in a row at the target tension before a tensioning ramp stops (rejects the motor's
#: acceleration torque, which the torque-based tension estimate also contains).
TENSION_STOP_SAMPLES = 3


@dataclass
class FingerMotion:
    """What one finger is doing; shared by the polling timer and the finger's lane (locked)."""

    cfg: odrive.FingerAxisConfig
    home_m: float
    max_speed_m_s: float
    mode: str = 'idle'                 # 'idle', 'travel' or 'tension'
    tension_stop_n: float = math.inf   # travel ramp stops once the tension reaches this
    tension_ticks: int = 0             # consecutive samples at or above tension_stop_n
    ramp: TravelRamp = field(default_factory=TravelRamp)
    contact: ContactDetector | None = None
    stop_on_contact: bool = False
    target_tension_n: float = 0.0
    snapshot: odrive.AxisSnapshot | None = None


class TurnbuckleNode(DriverNode):
    """Lifecycle node around :class:`ODriveTurnbuckles` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('turnbuckles')
        p = self.params
        self.can_interface = p.string('can_interface', 'socketcan',
                                      'python-can interface (socketcan, slcan, virtual, ...)')
        self.can_channel = p.string('can_channel', 'can0',
                                    'python-can channel (can0, a serial path for slcan, ...)')
        self.can_bitrate = p.integer('can_bitrate', 250000, 'CAN bitrate, bit/s', 10000, 1000000)
        self.slcan_sleep_after_open_s = p.floating(
            'slcan_sleep_after_open_s', 2.0, 'slcan only: wait after opening the adapter, s',
            0.0, 10.0)
        self.heartbeat_timeout_s = p.floating('heartbeat_timeout_s', 0.5,
                                              'axis dead after this long without heartbeat, s',
                                              0.05, 10.0)
        self.confirm_timeout_s = p.floating('confirm_timeout_s', 1.0,
                                            'wait for the axis state confirmation, s', 0.05, 10.0)
        self.travel_tolerance_m = p.floating('travel_tolerance_m', 0.0002,
                                             'a travel move is done within this, m', 1e-6, 0.05)
        self.tension_tolerance_n = p.floating('tension_tolerance_n', 0.5,
                                              'a tension move is done within this, N', 1e-3, 50.0)
        self.default_timeout_s = p.floating('move_timeout_s', 20.0,
                                            'default MoveCable timeout, s', 0.1, 600.0)
        self.contact = ContactSettings(
            tension_rise_n=p.floating('contact_tension_rise_n', 2.0,
                                      'contact: tension rise over the move start, N', 0.01, 500.0),
            stall_lag_m=p.floating('contact_stall_lag_m', 0.002,
                                   'contact: cable behind the ramp by more than this, m',
                                   1e-5, 0.1),
            stall_time_s=p.floating('contact_stall_time_s', 0.3,
                                    'contact: ... for this long, s', 0.01, 10.0))
        self.finger_names = p.strings('finger_names', [], 'names of the fingers (one axis each)')
        self.fingers: dict[str, FingerMotion] = {}
        for name in self.finger_names:
            self.fingers[name] = self._declare_finger(name)
        self.bus: can.BusABC | None = None
        self.driver: odrive.ODriveTurnbuckles | None = None
        self.reconnector = Reconnector(Backoff(0.2, 5.0))
        self.reconnects = 0
        self.estopped = False
        self.lock = threading.Lock()
        self._last_poll = time.monotonic()
        self.joint_pub = self.create_lifecycle_publisher(JointState, '~/joint_states', 10)
        self.cable_pub = self.create_lifecycle_publisher(CableState, '~/cable_states', 10)
        # One command lane (a worker thread) per finger. Arming an axis waits for a heartbeat
        # (up to confirm_timeout_s): that must not stall the polling timer, nor the other
        # fingers, which arm at the same time. A finger's targets are applied in the order they
        # came; a target for a finger that does not exist is refused at once.
        self.lanes = {name: ThreadPoolExecutor(max_workers=1, thread_name_prefix=f'lane-{name}')
                      for name in self.fingers}
        self.create_subscription(CableTarget, '~/cable_target', self._on_cable_target, 10)
        self.create_service(Trigger, '~/estop', self._on_estop)
        self.create_service(Trigger, '~/clear_errors', self._on_clear_errors)
        # Reentrant: each goal's coroutine keeps the group busy until the goal ends.
        self.action_server = ActionServer(
            self, MoveCable, '~/move_cable', execute_callback=self._execute_move,
            goal_callback=self._on_goal, cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup())

    def _declare_finger(self, name: str) -> FingerMotion:
        p = self.params
        key = f'fingers.{name}.'
        node_id = p.integer(key + 'node_id', -1, f'ODrive CAN node id of {name}', -1, 63)
        lead = p.floating(key + 'lead_m', 0.001, 'cable travel per turnbuckle revolution, m',
                          1e-6, 0.1)
        gear = p.floating(key + 'gear_ratio', 1.0, 'motor rev per turnbuckle rev', 0.01, 1000.0)
        efficiency = p.floating(key + 'efficiency', 1.0, 'screw efficiency', 0.01, 1.0)
        zero = p.floating(key + 'zero_position_rev', 0.0, 'motor position at zero travel, rev',
                          -1e6, 1e6)
        travel_min = p.floating(key + 'travel_min_m', 0.0, 'lowest cable travel, m', -1.0, 1.0)
        travel_max = p.floating(key + 'travel_max_m', 0.03, 'highest cable travel, m', -1.0, 1.0)
        max_tension = p.floating(key + 'max_tension_n', 40.0, 'highest cable tension, N',
                                 0.0, 5000.0)
        home = p.floating(key + 'home_travel_m', 0.0, 'slack (home) cable travel, m', -1.0, 1.0)
        speed = p.floating(key + 'max_speed_m_s', 0.01, 'cable speed limit, m/s', 1e-5, 1.0)
        vel_limit = p.floating(key + 'vel_limit_rev_s', 10.0, 'ODrive velocity limit, rev/s',
                               0.01, 200.0)
        kt = p.floating(key + 'torque_constant_nm_per_a', 0.05,
                        'motor torque constant, N m/A', 1e-4, 10.0)
        current_limit = p.floating(
            key + 'current_limit_a', 0.0,
            'ODrive current limit, A (0: 1.5 x the current of max_tension_n)', 0.0, 120.0)
        if node_id < 0:
            raise ConfigError(f"parameter '{key}node_id' must be set for finger '{name}'")
        if not travel_min <= home <= travel_max:
            raise ConfigError(f"parameter '{key}home_travel_m' ({home} m) is outside "
                              f'[{travel_min}, {travel_max}] m')
        if current_limit <= 0.0:
            # The drive itself then cannot pull much beyond the cable's tension limit.
            torque_at_max = max_tension * lead / (2.0 * math.pi * efficiency * gear)
            current_limit = max(0.1, 1.5 * torque_at_max / kt)
        drive_speed = vel_limit / gear * lead
        if speed > drive_speed:
            raise ConfigError(f"parameter '{key}max_speed_m_s' ({speed} m/s) is faster than the "
                              f'drive allows: vel_limit_rev_s / gear_ratio * lead_m = '
                              f'{drive_speed:.6f} m/s')
        cfg = odrive.FingerAxisConfig(
            name=name, node_id=node_id,
            transmission=odrive.TurnbuckleTransmission(lead, gear, efficiency, zero),
            travel_limits_m=(travel_min, travel_max), tension_limits_n=(0.0, max_tension),
            vel_limit_rev_s=vel_limit, current_limit_a=current_limit)
        return FingerMotion(cfg=cfg, home_m=home, max_speed_m_s=speed)

    # ---------------------------------------------------------------- hooks
    def _open_bus(self) -> can.BusABC:
        try:
            if self.can_interface == 'slcan':
                bus: can.BusABC = ChunkedSlcanBus(
                    channel=self.can_channel, bitrate=self.can_bitrate,
                    sleep_after_open=self.slcan_sleep_after_open_s)
                return bus
            return can.Bus(interface=self.can_interface, channel=self.can_channel,
                           bitrate=self.can_bitrate)
        except (can.CanError, OSError, ValueError, ImportError) as error:
            raise ConfigError(f'cannot open CAN bus {self.can_interface}:{self.can_channel}: '
                              f'{error}') from error

    def device_configure(self) -> None:
        if not self.fingers:
            raise ConfigError("parameter 'finger_names' is empty: configure at least one finger")

    def device_open(self) -> None:
        self.bus = self._open_bus()
        self.driver = odrive.ODriveTurnbuckles(
            self.bus, [f.cfg for f in self.fingers.values()],
            heartbeat_timeout_s=self.heartbeat_timeout_s,
            confirm_timeout_s=self.confirm_timeout_s, name=self.device_name)
        self.driver.open()
        try:
            self._log_firmware(self.driver.identify(self.confirm_timeout_s))
        except NotConnectedError as error:  # the bus failed at once: the poll reopens it
            self.get_logger().warning(f'firmware not read: {error}')

    def _log_firmware(self, versions: dict[str, Any]) -> None:
        assert self.driver is not None
        for name, version in versions.items():
            where = f"finger '{name}' (node {self.driver.config(name).node_id})"
            if version is None:
                self.get_logger().warning(
                    f'{where}: no answer to Get_Version (0x00) within {self.confirm_timeout_s} s '
                    '(drive off, or firmware before 0.6); it is checked again when it arms')
                continue
            try:
                odrive_fw.check_supported(version, where)
            except odrive_fw.UnsupportedFirmwareError as error:
                self.get_logger().error(f'{error}; it will not arm')
            else:
                self.get_logger().info(f'{where}: ODrive firmware {version}, hardware '
                                       f'{version.hardware}')

    def device_close(self) -> None:
        if self.driver is not None:
            self.driver.close()
        if self.bus is not None:
            # The adapter may be gone already; then there is nothing left to release.
            with contextlib.suppress(can.CanError, OSError):
                self.bus.shutdown()
            self.bus = None

    def device_poll(self) -> None:
        assert self.driver is not None
        self._reconnect_if_lost()
        now = time.monotonic()
        dt, self._last_poll = now - self._last_poll, now
        snapshots = self.driver.poll()
        with self.lock:
            for name, motion in self.fingers.items():
                motion.snapshot = snapshots[name]
                self._advance(name, motion, now, dt)
        self._publish(snapshots)

    def _advance(self, name: str, motion: FingerMotion, now: float, dt: float) -> None:
        snap = motion.snapshot
        if motion.mode != 'travel' or snap is None or snap.travel_m is None:
            return
        if not snap.alive or snap.armed_mode is not ControlMode.POSITION_CONTROL:
            motion.mode = 'idle'
            motion.ramp.stop_at(snap.travel_m)
            return
        contact = motion.contact is not None and motion.contact.update(
            now, snap.tension_n or 0.0, snap.travel_m, motion.ramp.setpoint_m)
        above = (snap.tension_n or 0.0) >= motion.tension_stop_n
        motion.tension_ticks = motion.tension_ticks + 1 if above else 0
        velocity_ff = 0.0
        if motion.ramp.active and motion.tension_ticks >= TENSION_STOP_SAMPLES:
            motion.ramp.stop_at(snap.travel_m)  # tension target reached: hold this travel
        elif motion.stop_on_contact and contact:
            motion.ramp.stop_at(snap.travel_m)
        elif motion.ramp.active:
            before = motion.ramp.setpoint_m
            motion.ramp.step(dt)
            if motion.ramp.active and dt > 0.0:
                velocity_ff = (motion.ramp.setpoint_m - before) / dt
        else:
            return
        self._send_travel(name, motion.ramp.setpoint_m, velocity_ff)

    def _send_travel(self, name: str, travel_m: float, velocity_ff_m_s: float = 0.0) -> None:
        """Send a travel setpoint with the ramp's speed as velocity feed-forward (no lag)."""
        assert self.driver is not None
        # Set_Input_Pos carries vel_ff as int16 x 0.001 rev/s: keep the feed-forward inside
        # +/-32 rev/s of the motor (it only reduces tracking lag; the position is what counts).
        transmission = self._finger(name).cfg.transmission
        ff_limit = 32.0 * transmission.lead_m / transmission.gear_ratio
        velocity_ff_m_s = max(-ff_limit, min(ff_limit, velocity_ff_m_s))
        try:
            self.driver.set_travel(name, travel_m, velocity_ff_m_s)
        except JammingControlError as error:
            self.get_logger().warning(f'{name}: travel command failed: {error}')

    def _reconnect_if_lost(self) -> None:
        assert self.driver is not None
        if self.driver.connection_state is not ConnectionState.LOST:
            return
        if not self.reconnector.due():
            return
        # The driver shuts the old bus down before it opens the new one: on an SLCAN adapter
        # the old bus's shutdown sends C, which would close the channel the new bus just opened.
        self.bus = None
        try:
            self.bus = self.driver.reopen(self._open_bus)
        except ConfigError as error:
            self.reconnector.failed(str(error))
            return
        self.reconnector.succeeded()
        self.reconnects += 1
        self.get_logger().info('CAN bus reopened; axes stay disarmed until the next command')

    def device_safe_state(self, reason: str) -> str:
        if self.driver is None:
            return 'no device'
        with self.lock:
            for motion in self.fingers.values():
                motion.mode = 'idle'
                motion.ramp.active = False
        failures = []
        for name in self.fingers:
            try:
                self.driver.disarm(name)
            except JammingControlError as error:
                failures.append(f'{name}: {error}')
        if failures:
            raise JammingControlError('could not idle ' + '; '.join(failures))
        return 'all axes IDLE (no torque)'

    def device_report(self) -> LinkReport:
        if self.driver is None:
            return LinkReport(Connection.STATE_DISCONNECTED, 'not configured')
        counters = self.driver.counters
        rx_errors = counters.rx_errors + counters.malformed_frames
        values = {'interface': self.can_interface, 'channel': self.can_channel,
                  'bitrate': str(self.can_bitrate),
                  'frames_received': str(counters.frames_received),
                  'frames_sent': str(counters.frames_sent),
                  'heartbeat_losses': str(counters.heartbeat_losses),
                  'garbled_lines': str(counters.rx_errors),
                  'malformed_frames': str(counters.malformed_frames)}
        for name, snap in self.driver.snapshots().items():
            age = snap.heartbeat_age_s
            values[f'{name}.heard'] = 'yes' if snap.alive else 'no'
            values[f'{name}.last_heard_s'] = 'never' if age is None else f'{age:.3f}'
            values[f'{name}.firmware'] = snap.firmware or 'unknown'
        report = LinkReport(connection_code(self.driver.connection_state),
                            self.driver.last_error, rx_errors=rx_errors,
                            reconnects=self.reconnects, values=values)
        if self.driver.connection_state is not ConnectionState.CONNECTED:
            report.detail = report.detail or self.driver.connection_state.value
            return report
        dead, faulted = [], []
        for name, snap in self.driver.snapshots().items():
            if not snap.alive:
                dead.append(f'{name} (node {snap.node_id})')
            elif snap.axis_error:
                faulted.append(f'{name}: {snap.error_names}')
        if faulted:
            report.state, report.detail = Connection.STATE_FAULT, '; '.join(faulted)
        elif dead:
            report.state = Connection.STATE_SILENT
            report.detail = 'no heartbeat from ' + ', '.join(dead) + (
                f'; check that the drive is powered, on the bus and at {self.can_bitrate} bit/s')
        return report

    # ---------------------------------------------------------------- commands
    def start_travel(self, name: str, goal_m: float, speed_m_s: float,
                     stop_on_contact: bool, tension_stop_n: float = math.inf) -> None:
        """Arm (if needed) and start a ramped travel move; it stops early at ``tension_stop_n``.

        :raises JammingControlError: limits, e-stop latched, axis not ready.
        """
        motion = self._finger(name)
        self._require_not_estopped()
        low, high = motion.cfg.travel_limits_m
        if not math.isfinite(goal_m) or not low <= goal_m <= high:
            raise LimitError(f"finger '{name}': travel {goal_m} m outside the limits "
                             f'[{low}, {high}] m; nothing sent')
        speed = motion.max_speed_m_s if speed_m_s <= 0.0 else speed_m_s
        if not math.isfinite(speed) or speed > motion.max_speed_m_s:
            raise LimitError(f"finger '{name}': speed {speed_m_s} m/s above the limit "
                             f'{motion.max_speed_m_s} m/s; nothing sent')
        snap = self._armed(name, ControlMode.POSITION_CONTROL)
        with self.lock:
            start = snap.travel_m if snap.travel_m is not None else motion.ramp.setpoint_m
            motion.ramp.start(start, goal_m, speed)
            motion.mode = 'travel'
            motion.stop_on_contact = stop_on_contact
            motion.tension_stop_n = tension_stop_n
            motion.tension_ticks = 0
            motion.contact = ContactDetector(self.contact)
            motion.contact.reset(snap.tension_n or 0.0)

    def start_tension(self, name: str, tension_n: float) -> None:
        """Arm in torque control and command a tension. :raises JammingControlError."""
        motion = self._finger(name)
        self._require_not_estopped()
        low, high = motion.cfg.tension_limits_n
        if not math.isfinite(tension_n) or not low <= tension_n <= high:
            raise LimitError(f"finger '{name}': tension {tension_n} N outside the limits "
                             f'[{low}, {high}] N; nothing sent')
        self._armed(name, ControlMode.TORQUE_CONTROL)
        assert self.driver is not None
        self.driver.set_tension(name, tension_n)
        with self.lock:
            motion.mode = 'tension'
            motion.target_tension_n = tension_n
            motion.ramp.active = False

    def stop(self, name: str) -> None:
        """Stop a finger where its cable is (travel hold)."""
        motion = self._finger(name)
        with self.lock:
            snap = motion.snapshot
            if motion.mode == 'travel' and snap is not None and snap.travel_m is not None:
                motion.ramp.stop_at(snap.travel_m)
                self._send_travel(name, snap.travel_m)
            elif motion.mode == 'tension' and snap is not None and snap.travel_m is not None:
                low, high = motion.cfg.travel_limits_m
                hold = min(max(snap.travel_m, low), high)
                motion.mode = 'idle'
                try:
                    self._armed(name, ControlMode.POSITION_CONTROL)
                    self._send_travel(name, hold)
                    motion.ramp.stop_at(hold)
                    motion.mode = 'travel'
                except JammingControlError as error:
                    self.get_logger().warning(f'{name}: hold failed: {error}')

    def _check_tension(self, name: str, tension_n: float) -> None:
        low, high = self._finger(name).cfg.tension_limits_n
        if not math.isfinite(tension_n) or not low <= tension_n <= high:
            raise LimitError(f"finger '{name}': tension {tension_n} N outside the limits "
                             f'[{low}, {high}] N; nothing sent')

    def _require_not_estopped(self) -> None:
        if self.estopped:
            raise StateError('e-stop is latched: call ~/clear_errors before moving again')

    def idle(self, name: str) -> None:
        """Disarm a finger's axis (IDLE, no torque). :raises JammingControlError."""
        motion = self._finger(name)
        with self.lock:
            motion.mode = 'idle'
            motion.ramp.active = False
        assert self.driver is not None
        self.driver.disarm(name)

    def _armed(self, name: str, mode: ControlMode) -> odrive.AxisSnapshot:
        assert self.driver is not None
        snap = self.driver.snapshots()[name]
        if snap.armed_mode is mode:
            return snap
        return self.driver.arm(name, mode)

    def _finger(self, name: str) -> FingerMotion:
        try:
            return self.fingers[name]
        except KeyError:
            raise ConfigError(f"unknown finger '{name}': known fingers are "
                              f"{', '.join(self.fingers)}") from None

    def _on_cable_target(self, msg: CableTarget) -> None:
        # Checked on arrival (executor thread), not in the lane: the age is the network's, and a
        # target queued behind an arming is not stale for having waited there.
        try:
            self.check_fresh(f"cable_target for '{msg.finger}'", msg.stamp)
        except JammingControlError as error:
            self.get_logger().warning(f'refused: {error}')
            return
        lane = self.lanes.get(msg.finger)
        if lane is None:
            self._on_target(msg)  # refused at once: unknown finger
        else:
            lane.submit(self._on_target, msg).add_done_callback(self._lane_failed)

    def _lane_failed(self, job: Any) -> None:
        """Log an error a lane's command raised past :meth:`guarded` (a bug, not a refusal)."""
        if not job.cancelled() and job.exception() is not None:
            error = job.exception()
            self.get_logger().error(f'cable_target: {type(error).__name__}: {error}')

    def destroy_node(self) -> None:
        """Stop the command lanes (a command still arming ends within confirm_timeout_s)."""
        for lane in self.lanes.values():
            lane.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()

    def _on_target(self, msg: CableTarget) -> None:
        def apply() -> str:
            if msg.mode == CableTarget.MODE_TRAVEL:
                self.start_travel(msg.finger, msg.target_travel_m, msg.max_speed_m_s, False)
                return f'{msg.finger}: travel {msg.target_travel_m} m'
            if msg.mode == CableTarget.MODE_TENSION and msg.max_speed_m_s > 0.0:
                # Position-controlled tensioning: pull cable at max_speed_m_s towards
                # target_travel_m (a cap) and hold the travel where the tension is reached.
                self._check_tension(msg.finger, msg.target_tension_n)
                self.start_travel(msg.finger, msg.target_travel_m, msg.max_speed_m_s, False,
                                  tension_stop_n=msg.target_tension_n)
                return (f'{msg.finger}: tension {msg.target_tension_n} N by travel, cap '
                        f'{msg.target_travel_m} m')
            if msg.mode == CableTarget.MODE_TENSION:
                self.start_tension(msg.finger, msg.target_tension_n)
                return f'{msg.finger}: tension {msg.target_tension_n} N'
            if msg.mode == CableTarget.MODE_STOP:
                self.stop(msg.finger)
                return f'{msg.finger}: stopped'
            if msg.mode == CableTarget.MODE_IDLE:
                self.idle(msg.finger)
                return f'{msg.finger}: idle'
            raise ConfigError(f'unknown CableTarget mode {msg.mode}: use 0 (TRAVEL), 1 '
                              '(TENSION), 2 (STOP) or 3 (IDLE)')

        self.guarded(apply)

    def _on_estop(self, _request: Trigger.Request, response: Trigger.Response) -> Any:
        assert self.driver is not None or not self._configured
        try:
            if self.driver is None:
                raise JammingControlError('not configured: no bus to send Estop on')
            with self.lock:
                for motion in self.fingers.values():
                    motion.mode = 'idle'
                    motion.ramp.active = False
            self.estopped = True  # latched until ~/clear_errors: no command re-arms an axis
            self.driver.estop()
            response.success, response.message = True, 'Estop sent to every axis'
            self.get_logger().error('ESTOP requested')
        except JammingControlError as error:
            response.success, response.message = False, str(error)
        return response

    def _on_clear_errors(self, _request: Trigger.Request, response: Trigger.Response) -> Any:
        def apply() -> str:
            assert self.driver is not None
            for name in self.fingers:
                self.driver.clear_errors(name)
            latched, self.estopped = self.estopped, False
            return 'Clear_Errors sent to every axis' + ('; e-stop latch released' if latched
                                                         else '')

        response.success, response.message = self.guarded(apply)
        return response

    # ---------------------------------------------------------------- action
    def _on_goal(self, goal: MoveCable.Goal) -> GoalResponse:
        # Every goal is accepted; one that cannot run is aborted with its reason in the result
        # (a rejected goal tells the caller nothing but "Goal was rejected.").
        return GoalResponse.ACCEPT

    def check_goal(self, goal: MoveCable.Goal) -> None:
        """Refuse a goal naming an unknown finger or mode. :raises ConfigError: with the reason."""
        self._finger(goal.finger)
        modes = {MoveCable.Goal.MODE_TRAVEL: 'TRAVEL', MoveCable.Goal.MODE_TENSION: 'TENSION'}
        if goal.mode not in modes:
            raise ConfigError(f'unknown MoveCable mode {goal.mode}: use '
                              + ' or '.join(f'{v} ({k})' for v, k in modes.items())
                              + '; nothing sent')

    async def _in_lane(self, name: str, work: Callable[[], Any]) -> Any:
        """Run ``work()`` on finger ``name``'s command lane and await it (it may arm)."""
        return await run_in(self, self.lanes[name], work)

    async def _execute_move(self, handle: Any) -> MoveCable.Result:
        goal: MoveCable.Goal = handle.request
        result = MoveCable.Result()

        def finish(success: bool, message: str) -> MoveCable.Result:
            result.success, result.message = success, message
            motion = self.fingers.get(goal.finger)
            if motion is None:
                return result
            snap = motion.snapshot
            result.contact = bool(motion.contact is not None and motion.contact.reason)
            if snap is not None:
                result.cable_travel_m = snap.travel_m or 0.0
                result.cable_tension_n = snap.tension_n or 0.0
            return result

        try:
            self.check_goal(goal)
            self.require_active()
            self.check_fresh(f"move_cable goal for '{goal.finger}'", goal.stamp)
            self.note_command()
            if goal.mode == MoveCable.Goal.MODE_TENSION:
                await self._in_lane(goal.finger, lambda: self.start_tension(
                    goal.finger, goal.target_tension_n))
            else:
                await self._in_lane(goal.finger, lambda: self.start_travel(
                    goal.finger, goal.target_travel_m, goal.max_speed_m_s,
                    goal.stop_on_contact))
        except JammingControlError as error:
            self.get_logger().warning(f'move_cable refused: {error}')
            handle.abort()
            return finish(False, str(error))
        timeout = goal.timeout_s if goal.timeout_s > 0.0 else self.default_timeout_s
        deadline = time.monotonic() + timeout
        motion = self.fingers[goal.finger]
        while True:
            await sleep(self, 1.0 / self.poll_rate_hz)
            self.note_command()
            snap = motion.snapshot
            if handle.is_cancel_requested:
                await self._in_lane(goal.finger, lambda: self.stop(goal.finger))
                handle.canceled()
                return finish(False, 'cancelled: cable held where it was')
            if snap is None or not snap.alive:
                handle.abort()
                return finish(False, f"finger '{goal.finger}': axis lost its heartbeat")
            if snap.axis_error:
                handle.abort()
                return finish(False, f"finger '{goal.finger}': axis error {snap.error_names}")
            travel, tension = snap.travel_m or 0.0, snap.tension_n or 0.0
            handle.publish_feedback(MoveCable.Feedback(
                cable_travel_m=travel, cable_tension_n=tension,
                motor_torque_nm=snap.torque_estimate_nm or 0.0,
                contact=bool(motion.contact and motion.contact.reason)))
            if goal.mode == MoveCable.Goal.MODE_TENSION:
                if abs(tension - goal.target_tension_n) <= self.tension_tolerance_n:
                    handle.succeed()
                    return finish(True, f'tension {tension:.2f} N reached')
            elif goal.stop_on_contact and motion.contact is not None and motion.contact.reason:
                handle.succeed()
                return finish(True, f'contact: {motion.contact.reason}')
            elif motion.ramp.done and abs(travel - goal.target_travel_m) <= (
                    self.travel_tolerance_m):
                handle.succeed()
                return finish(True, f'travel {travel * 1000:.2f} mm reached')
            if time.monotonic() > deadline:
                await self._in_lane(goal.finger, lambda: self.stop(goal.finger))
                handle.abort()
                return finish(False, f"finger '{goal.finger}': timeout after {timeout:.1f} s at "
                                     f'travel {travel * 1000:.2f} mm, tension {tension:.2f} N')

    # ---------------------------------------------------------------- publishing
    def _publish(self, snapshots: dict[str, odrive.AxisSnapshot]) -> None:
        header = Header(stamp=self.stamp(), frame_id=self.frame_id)
        joints = JointState(header=header)
        report = self.device_report()
        for name, snap in snapshots.items():
            if snap.turnbuckle_angle_rad is None:
                continue  # no encoder estimate yet: nothing is published rather than NaN
            motion = self.fingers[name]
            joints.name.append(f'{name}_turnbuckle')
            joints.position.append(snap.turnbuckle_angle_rad)
            joints.velocity.append(snap.turnbuckle_velocity_rad_s or 0.0)
            joints.effort.append(snap.turnbuckle_effort_nm or 0.0)
            iq = self.driver.extra(name).get('iq') if self.driver else None
            self.cable_pub.publish(CableState(
                header=header, finger=name, node_id=snap.node_id,
                motor_position_rad=(snap.position_rev or 0.0) * 2.0 * math.pi,
                motor_velocity_rad_s=(snap.velocity_rev_s or 0.0) * 2.0 * math.pi,
                motor_torque_nm=snap.torque_estimate_nm or 0.0,
                motor_current_a=float(iq[1]) if iq else 0.0,
                cable_travel_m=snap.travel_m or 0.0, cable_tension_n=snap.tension_n or 0.0,
                target_travel_m=motion.ramp.setpoint_m if motion.mode == 'travel'
                else (snap.travel_m or 0.0),
                target_tension_n=motion.target_tension_n if motion.mode == 'tension' else 0.0,
                axis_state=snap.axis_state, axis_error=snap.axis_error,
                errors=snap.error_names.split('|') if snap.axis_error else [],
                contact=bool(motion.contact is not None and motion.contact.reason),
                connection=self._drive_connection(name, snap, report, header.stamp)))
        if joints.name:
            self.joint_pub.publish(joints)


    def _drive_connection(self, name: str, snap: Any, report: LinkReport,
                          stamp: Any) -> Connection:
        """The link of one drive, for its CableState: its own, not the bus-wide report.

        A drive that is heard while the bus is up is CONNECTED (FAULT with its own axis errors),
        whatever the other drive does; the bus-wide ``~/connection`` would call both fingers
        SILENT when one drive is not heard. A drive not heard is SILENT with its age; a bus that
        is down is the bus-wide report. Counters are the bus's.
        """
        if not snap.alive:
            return Connection(
                device=f'{self.device_name}/{name}', state=Connection.STATE_SILENT,
                detail=f'no heartbeat from node {snap.node_id}' + (
                    '' if snap.heartbeat_age_s is None
                    else f' for {snap.heartbeat_age_s:.1f} s'),
                reconnects=report.reconnects, rx_errors=report.rx_errors, since=stamp)
        bus = self.connection_message(report)
        if self.driver is None or self.driver.connection_state is not ConnectionState.CONNECTED:
            return bus
        own = LinkReport(Connection.STATE_FAULT, f'{name}: {snap.error_names}',
                         rx_errors=report.rx_errors, reconnects=report.reconnects) if (
            snap.axis_error) else LinkReport(Connection.STATE_CONNECTED, '',
                                             rx_errors=report.rx_errors,
                                             reconnects=report.reconnects)
        return Connection(device=f'{self.device_name}/{name}', state=own.state,
                          detail=own.detail, reconnects=own.reconnects,
                          rx_errors=own.rx_errors,
                          since=bus.since if bus.state == own.state else stamp)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run jamming_control turnbuckle_node``."""
    return run_node(TurnbuckleNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
