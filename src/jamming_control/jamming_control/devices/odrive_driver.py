"""Turnbuckle motors on ODrive drives (CAN Simple, firmware 0.6) over an injected ``can.BusABC``.

Each finger is one axis (one node id). Cable travel (m) and tension (N) map to motor revolutions
and torque through :class:`TurnbuckleTransmission`. Limits are checked before any frame is built:
an out-of-range or non-finite target raises :class:`LimitError` and nothing is sent.

A node drives it: :meth:`ODriveTurnbuckles.open` starts one reader thread on the bus,
:meth:`~ODriveTurnbuckles.poll` (from a timer) requests torque estimates and returns a snapshot
of every axis, services call :meth:`~ODriveTurnbuckles.arm`, :meth:`~ODriveTurnbuckles.set_travel`,
:meth:`~ODriveTurnbuckles.set_tension`, :meth:`~ODriveTurnbuckles.disarm` and
:meth:`~ODriveTurnbuckles.estop`.

Heartbeats are watched: an axis without a heartbeat for ``heartbeat_timeout_s`` is not alive,
loses its armed state, and commands to it raise :class:`NotConnectedError` (never queued). When
heartbeats come back the axis is alive again but stays disarmed until :meth:`arm` is called:
nothing is replayed. If the bus itself fails (``can.CanError``, ``OSError``: the adapter is
gone) the driver is LOST; :meth:`reopen` shuts the old bus down and opens a new one (e.g. from a
:class:`~.transport.Reconnector` loop). A line the adapter garbled (python-can's slcan ``recv``
raises ``ValueError``/``IndexError`` for it) is counted in ``rx_errors`` and dropped: the link
stays CONNECTED.

Firmware: every axis's firmware is read with Get_Version (0x00) when it is first heard (and by
:meth:`identify`, which the node calls at configure); :meth:`arm` refuses an axis whose firmware
is not a CAN Simple generation the driver speaks (:mod:`.odrive_firmware`), naming the version
found, or that sends heartbeats but does not answer Get_Version (0.5.x).

Thread-safety: all public methods are thread-safe; state is shared with the reader thread under
one lock. Only :meth:`arm` blocks (up to about three heartbeat periods plus
``confirm_timeout_s``); the other calls return after one ``bus.send``.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import can
import serial

from jamming_control.devices import odrive_codec as codec
from jamming_control.devices import odrive_firmware as odrive_fw
from jamming_control.devices.cable_motion import TurnbuckleTransmission
from jamming_control.devices.odrive_codec import AxisState, ControlMode, InputMode
from jamming_control.devices.transport import Clock, ConnectionState
from jamming_control.errors import (
    ConfigError,
    DeviceError,
    DeviceTimeoutError,
    LimitError,
    NotConnectedError,
    ProtocolError,
    StateError,
)


def _check_range(name: str, what: str, rng: tuple[float, float]) -> tuple[float, float]:
    low, high = rng
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ConfigError(f'finger {name!r}: {what} must be finite low < high, got {rng}')
    return float(low), float(high)


@dataclass(frozen=True)
class FingerAxisConfig:
    """One finger's axis: node id, transmission, limits (SI), drive limits."""

    name: str
    node_id: int
    transmission: TurnbuckleTransmission
    travel_limits_m: tuple[float, float]
    tension_limits_n: tuple[float, float]
    vel_limit_rev_s: float = 10.0
    current_limit_a: float = 10.0
    position_input_mode: InputMode = InputMode.PASSTHROUGH
    torque_input_mode: InputMode = InputMode.PASSTHROUGH

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError('finger names must not be empty')
        if not 0 <= self.node_id <= 63:
            raise ConfigError(
                f'finger {self.name!r}: node_id must be in [0, 63], got {self.node_id}'
            )
        _check_range(self.name, 'travel_limits_m', self.travel_limits_m)
        _check_range(self.name, 'tension_limits_n', self.tension_limits_n)
        for what, val in (
            ('vel_limit_rev_s', self.vel_limit_rev_s),
            ('current_limit_a', self.current_limit_a),
        ):
            if not (math.isfinite(val) and val > 0.0):
                raise ConfigError(f'finger {self.name!r}: {what} must be positive, got {val}')


@dataclass(frozen=True)
class AxisSnapshot:
    """What the driver knows about one axis at ``stamp`` (driver clock, s).

    Estimate fields are ``None`` until the first corresponding frame arrived; they are never NaN.
    """

    name: str
    node_id: int
    stamp: float
    alive: bool
    heartbeat_age_s: float | None
    axis_state: int
    axis_error: int
    armed_mode: ControlMode | None
    position_rev: float | None
    velocity_rev_s: float | None
    torque_estimate_nm: float | None
    turnbuckle_angle_rad: float | None
    turnbuckle_velocity_rad_s: float | None
    turnbuckle_effort_nm: float | None
    travel_m: float | None
    travel_velocity_m_s: float | None
    tension_n: float | None
    firmware: str = ''  # Get_Version's answer ("0.6.10"), empty until it came

    @property
    def error_names(self) -> str:
        """Decoded axis error bits."""
        return codec.describe_errors(self.axis_error)


@dataclass(frozen=True)
class CanCounters:
    """Frame counters since construction."""

    frames_received: int = 0
    frames_sent: int = 0
    heartbeats: int = 0
    encoder_estimates: int = 0
    malformed_frames: int = 0
    other_frames: int = 0
    heartbeat_losses: int = 0
    send_errors: int = 0
    rx_errors: int = 0  # lines the adapter garbled (python-can could not parse them), dropped
    versions: int = 0


@dataclass
class _Axis:
    cfg: FingerAxisConfig
    last_heartbeat: float | None = None
    heartbeat_seq: int = 0
    axis_state: int = 0
    axis_error: int = 0
    armed_mode: ControlMode | None = None
    alive: bool = False
    position_rev: float | None = None
    velocity_rev_s: float | None = None
    torque_nm: float | None = None
    extra: dict[str, tuple[float, float]] = field(default_factory=dict)
    firmware: odrive_fw.FirmwareVersion | None = None
    version_asked: bool = False


#: Frames the driver parses. Requestable with :meth:`ODriveTurnbuckles.request`: all but the
#: heartbeat, which the firmware sends cyclically and does not answer to an RTR.
_REPLIES = {
    codec.Cmd.GET_VERSION,
    codec.Cmd.HEARTBEAT,
    codec.Cmd.GET_ENCODER_ESTIMATES,
    codec.Cmd.GET_ERROR,
    codec.Cmd.GET_IQ,
    codec.Cmd.GET_TEMPERATURE,
    codec.Cmd.GET_BUS_VOLTAGE_CURRENT,
    codec.Cmd.GET_TORQUES,
}


SEND_TIMEOUT_S = 0.1
#: A travel command this close beyond a travel limit (m) is sent as the limit: a travel read
#: back at a limit and sent again (holding where the cable is) carries the encoder estimate's
#: float noise (seen: "travel -0.000000 m outside the limits [0.000000, 0.040000] m" as a
#: drive armed at home). 1 um is about 12 encoder counts of the rig's 1.4 mm/rev turnbuckle at
#: 16384 counts/rev; anything further out is refused as before.
TRAVEL_LIMIT_SLACK_M = 1e-6
"""How long one frame may wait for the adapter to take it (python-can's write timeout)."""


def _speaks_0_6(axis: _Axis) -> bool:
    """Whether the axis reported a firmware whose CAN Simple map is the 0.6 one."""
    return axis.firmware is not None and odrive_fw.family_of(axis.firmware) is odrive_fw.FW_0_6


class ODriveTurnbuckles:
    """The finger axes on one CAN bus (see the module docstring for the contract).

    :param bus: an open python-can bus (socketcan, slcan, virtual ...); the caller owns it and
        shuts it down; :meth:`close` only stops the reader.
    :param axes: finger configurations; names and node ids unique.
    :param heartbeat_timeout_s: an axis is dead after this long without a heartbeat.
    :param confirm_timeout_s: how long :meth:`arm` waits for each state confirmation.
    :param request_torques: :meth:`poll` sends a Get_Torques RTR to every alive axis.
    :raises ConfigError: invalid configuration (no I/O in the constructor).
    """

    def __init__(
        self,
        bus: can.BusABC,
        axes: Sequence[FingerAxisConfig],
        *,
        heartbeat_timeout_s: float = 0.5,
        confirm_timeout_s: float = 1.0,
        request_torques: bool = True,
        clock: Clock = time.monotonic,
        name: str = 'turnbuckles',
    ) -> None:
        if not axes:
            raise ConfigError('odrive driver needs at least one axis')
        names = [a.name for a in axes]
        nodes = [a.node_id for a in axes]
        if len(set(names)) != len(names):
            raise ConfigError(f'finger names must be unique, got {names}')
        if len(set(nodes)) != len(nodes):
            raise ConfigError(f'finger node ids must be unique, got {nodes}')
        for what, val in (
            ('heartbeat_timeout_s', heartbeat_timeout_s),
            ('confirm_timeout_s', confirm_timeout_s),
        ):
            if not (math.isfinite(val) and val > 0.0):
                raise ConfigError(f'{what} must be finite and positive, got {val}')
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.confirm_timeout_s = confirm_timeout_s
        self.request_torques = request_torques
        self.name = name
        self._bus = bus
        self._clock = clock
        self._axes = {a.name: _Axis(a) for a in axes}
        self._by_node = {a.node_id: self._axes[a.name] for a in axes}
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._send_lock = threading.Lock()
        self._counters = CanCounters()
        self._state = ConnectionState.CLOSED
        self._bus_error = ''
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ properties
    @property
    def connection_state(self) -> ConnectionState:
        """CLOSED, CONNECTED (reader running on a working bus) or LOST (bus failed)."""
        return self._state

    @property
    def last_error(self) -> str:
        """Why the bus was lost (empty otherwise)."""
        return self._bus_error

    @property
    def counters(self) -> CanCounters:
        """A snapshot of the frame counters."""
        with self._lock:
            return self._counters

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Finger names in configuration order."""
        return tuple(self._axes)

    def config(self, name: str) -> FingerAxisConfig:
        """Return the configuration of finger ``name``. :raises ConfigError: unknown name."""
        return self._axis(name).cfg

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Start the reader thread (idempotent). No frame is sent."""
        with self._lock:
            if self._thread is not None:
                return
            self._stop.clear()
            self._state = ConnectionState.CONNECTED
            self._bus_error = ''
            self._thread = threading.Thread(
                target=self._reader, name=f'{self.name}-rx', daemon=True
            )
            self._thread.start()

    def close(self) -> None:
        """Stop the reader thread (idempotent, joins it). The bus is left to its owner."""
        thread = self._thread
        self._stop.set()
        if thread is not None:
            thread.join(timeout=2.0)
        with self._lock:
            self._thread = None
            self._state = ConnectionState.CLOSED
            for axis in self._axes.values():
                axis.armed_mode = None

    def replace_bus(self, bus: can.BusABC) -> None:
        """Swap in a new bus (after LOST) and restart the reader; axes stay disarmed.

        The caller must have shut the old bus down first: an SLCAN adapter has one channel, and
        the old bus's ``shutdown`` (``C``) would close the new one's. :meth:`reopen` does both.
        """
        self.close()
        self._bus = bus
        self.open()

    def reopen(self, open_bus: Callable[[], can.BusABC]) -> can.BusABC:
        """Stop the reader, shut the old bus down, then open a new one and restart the reader.

        The order matters: the old bus's shutdown closes the adapter channel (SLCAN ``C``) that
        a new bus on the same adapter would share. Axes stay disarmed; their firmware is read
        again when they are heard. Blocks while ``open_bus`` runs. Returns the new bus (the
        caller owns it).

        :raises: whatever ``open_bus`` raises; the driver then stays LOST with no live bus.
        """
        self.close()
        old = self._bus
        with contextlib.suppress(can.CanError, OSError, ValueError):
            old.shutdown()  # the failed adapter may refuse; nothing left to release then
        with self._lock:
            self._state = ConnectionState.LOST
            self._bus_error = self._bus_error or 'reopening'
            for axis in self._axes.values():
                axis.firmware, axis.version_asked = None, False
        bus = open_bus()
        self._bus = bus
        self.open()
        return bus

    def __enter__(self) -> ODriveTurnbuckles:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ node-facing API
    def poll(self) -> dict[str, AxisSnapshot]:
        """Check heartbeat timeouts, request torque estimates, return every axis' snapshot.

        Torques are requested only from drives that reported 0.6 firmware (Get_Version).

        Never raises for a dead axis (see ``alive``); a failing bus moves the driver to LOST and
        the snapshots keep their last values.
        """
        with self._lock:
            self._check_heartbeats_locked()
            # only drives that said they run 0.6: on 0.5.x id 0x1C is Get_ADC_Voltage
            alive = [a.cfg.node_id for a in self._axes.values() if a.alive and _speaks_0_6(a)]
        if self.request_torques and self._state is ConnectionState.CONNECTED:
            for node in alive:
                try:
                    self._send(codec.rtr(node, codec.Cmd.GET_TORQUES))
                except NotConnectedError:
                    break
        return self.snapshots()

    def snapshots(self) -> dict[str, AxisSnapshot]:
        """Every axis' snapshot without sending anything."""
        with self._lock:
            self._check_heartbeats_locked()
            now = self._clock()
            return {name: self._snapshot(axis, now) for name, axis in self._axes.items()}

    def arm(self, name: str, mode: ControlMode) -> AxisSnapshot:
        """Bring finger ``name`` into closed loop in ``mode`` (POSITION or TORQUE control).

        Sequence: (IDLE and wait if not idle), Set_Controller_Mode, Set_Limits, Clear_Errors,
        Set_Axis_State CLOSED_LOOP_CONTROL, then wait for a heartbeat received after that request
        showing CLOSED_LOOP_CONTROL without errors.

        :raises ConfigError: unknown finger or unsupported mode.
        :raises NotConnectedError: bus lost or axis without heartbeat (nothing sent).
        :raises DeviceTimeoutError: the heartbeat did not confirm within ``confirm_timeout_s``.
        :raises DeviceError: the heartbeat reports an axis error instead.
        """
        axis = self._axis(name)
        if mode not in (ControlMode.POSITION_CONTROL, ControlMode.TORQUE_CONTROL):
            raise ConfigError(
                f'finger {name!r}: arm mode must be POSITION or TORQUE, got {mode!r}'
            )
        cfg = axis.cfg
        node = cfg.node_id
        input_mode = (
            cfg.position_input_mode
            if mode is ControlMode.POSITION_CONTROL
            else cfg.torque_input_mode
        )
        with self._lock:
            self._require_alive_locked(axis)
            axis.armed_mode = None
        self._require_firmware(axis)
        with self._lock:
            current_state = axis.axis_state
        if current_state != AxisState.IDLE:
            seq = self._send_and_mark(axis, codec.set_axis_state(node, AxisState.IDLE))
            self._wait_state(axis, seq, AxisState.IDLE, allow_error=True)
        self._send(codec.set_controller_mode(node, mode, input_mode))
        self._send(codec.set_limits(node, cfg.vel_limit_rev_s, cfg.current_limit_a))
        self._send(codec.clear_errors(node))
        seq = self._send_and_mark(axis, codec.set_axis_state(node, AxisState.CLOSED_LOOP_CONTROL))
        self._wait_state(axis, seq, AxisState.CLOSED_LOOP_CONTROL, allow_error=False)
        with self._lock:
            axis.armed_mode = mode
            return self._snapshot(axis, self._clock())

    def disarm(self, name: str) -> None:
        """Request IDLE for finger ``name`` (no confirmation wait).

        :raises ConfigError: unknown finger. :raises NotConnectedError: bus lost.
        """
        axis = self._axis(name)
        with self._lock:
            axis.armed_mode = None
        self._send(codec.set_axis_state(axis.cfg.node_id, AxisState.IDLE))

    def estop(self, name: str | None = None) -> None:
        """Send Estop to finger ``name`` or to every axis, even without heartbeats.

        The axes disarm (ESTOP_REQUESTED) and need :meth:`arm` again.

        :raises ConfigError: unknown finger.
        :raises NotConnectedError: the frame could not be sent to at least one axis (all are
            tried).
        """
        targets = [self._axis(name)] if name is not None else list(self._axes.values())
        with self._lock:
            for axis in targets:
                axis.armed_mode = None
        failures: list[str] = []
        for axis in targets:
            try:
                self._send(codec.estop(axis.cfg.node_id))
            except NotConnectedError as exc:
                failures.append(f'{axis.cfg.name}: {exc}')
        if failures:
            raise NotConnectedError('estop not delivered: ' + '; '.join(failures))

    def clear_errors(self, name: str) -> None:
        """Send Clear_Errors to finger ``name``. :raises ConfigError / NotConnectedError."""
        self._send(codec.clear_errors(self._axis(name).cfg.node_id))

    def set_travel(self, name: str, travel_m: float, velocity_ff_m_s: float = 0.0) -> None:
        """Command cable travel (m) to finger ``name`` armed in POSITION_CONTROL.

        :raises LimitError: non-finite or outside ``travel_limits_m`` (nothing sent).
        :raises ConfigError: unknown finger.
        :raises NotConnectedError: bus lost or no heartbeat (nothing sent, nothing queued).
        :raises StateError: the axis is not armed in POSITION_CONTROL (nothing sent).
        """
        axis = self._axis(name)
        cfg = axis.cfg
        low, high = cfg.travel_limits_m
        if not isinstance(travel_m, (int, float)) or not math.isfinite(travel_m):
            raise LimitError(
                f'finger {name!r}: travel must be a finite number of m, got {travel_m!r}'
            )
        if not low - TRAVEL_LIMIT_SLACK_M <= travel_m <= high + TRAVEL_LIMIT_SLACK_M:
            raise LimitError(
                f'finger {name!r}: travel {travel_m:.6f} m outside the limits '
                f'[{low:.6f}, {high:.6f}] m; nothing sent'
            )
        # A travel read back at a limit (holding where the cable is, e.g. at home after a
        # release) can sit a few nanometres beyond it: it is sent as the limit itself.
        travel_m = min(max(float(travel_m), low), high)
        if not math.isfinite(velocity_ff_m_s):
            raise LimitError(f'finger {name!r}: velocity feed-forward must be finite')
        tr = cfg.transmission
        pos_rev = tr.travel_m_to_motor_rev(travel_m)
        vel_ff_rev_s = velocity_ff_m_s / tr.lead_m * tr.gear_ratio
        frame = codec.set_input_pos(cfg.node_id, pos_rev, vel_ff_rev_s, 0.0)
        self._send_armed(axis, ControlMode.POSITION_CONTROL, frame)

    def set_tension(self, name: str, tension_n: float) -> None:
        """Command cable tension (N) to finger ``name`` armed in TORQUE_CONTROL.

        :raises LimitError: non-finite or outside ``tension_limits_n`` (nothing sent).
        :raises ConfigError / NotConnectedError / StateError: as for :meth:`set_travel`.
        """
        axis = self._axis(name)
        cfg = axis.cfg
        low, high = cfg.tension_limits_n
        if not isinstance(tension_n, (int, float)) or not math.isfinite(tension_n):
            raise LimitError(
                f'finger {name!r}: tension must be a finite number of N, got {tension_n!r}'
            )
        if not low <= tension_n <= high:
            raise LimitError(
                f'finger {name!r}: tension {tension_n:.3f} N outside the limits '
                f'[{low:.3f}, {high:.3f}] N; nothing sent'
            )
        torque = cfg.transmission.tension_n_to_torque_nm(tension_n)
        frame = codec.set_input_torque(cfg.node_id, torque)
        self._send_armed(axis, ControlMode.TORQUE_CONTROL, frame)

    def identify(self, timeout_s: float) -> dict[str, odrive_fw.FirmwareVersion | None]:
        """Ask every axis for Get_Version and wait up to ``timeout_s`` for the answers.

        Blocks up to ``timeout_s``. Returns finger -> version (None: no answer, e.g. the drive is
        off or runs 0.5.x). Never raises for a silent axis.

        :raises NotConnectedError: the bus is lost.
        """
        for axis in self._axes.values():
            with self._lock:
                axis.version_asked = True
            self._send(codec.rtr(axis.cfg.node_id, codec.Cmd.GET_VERSION))
        deadline = self._clock() + timeout_s
        with self._changed:
            while any(a.firmware is None for a in self._axes.values()):
                remaining = deadline - self._clock()
                if remaining <= 0.0:
                    break
                self._changed.wait(min(remaining, 0.05))
            for axis in self._axes.values():
                if axis.firmware is None:
                    axis.version_asked = False  # ask again when it is first heard
            return {name: a.firmware for name, a in self._axes.items()}

    def firmware_of(self, name: str) -> odrive_fw.FirmwareVersion | None:
        """The firmware finger ``name``'s drive reported (None until it answered Get_Version)."""
        with self._lock:
            return self._axis(name).firmware

    def request(self, name: str, cmd: codec.Cmd) -> None:
        """Send an RTR for a Get_* value; the answer lands in the snapshot / :meth:`extra`.

        :raises ConfigError: unknown finger or not a Get_* command.
        :raises NotConnectedError: bus lost.
        """
        if cmd not in _REPLIES or cmd == codec.Cmd.HEARTBEAT:
            raise ConfigError(f'{cmd!r} is not a value an ODrive answers to an RTR')
        self._send(codec.rtr(self._axis(name).cfg.node_id, cmd))

    def extra(self, name: str) -> dict[str, tuple[float, float]]:
        """Last Get_Iq / Get_Temperature / Get_Bus_Voltage_Current / Get_Error answers."""
        with self._lock:
            return dict(self._axis(name).extra)

    # ------------------------------------------------------------------ internals
    def _axis(self, name: str) -> _Axis:
        try:
            return self._axes[name]
        except KeyError:
            known = ', '.join(self._axes)
            raise ConfigError(f'unknown finger {name!r}; known fingers: {known}') from None

    def _count(self, **inc: int) -> None:
        c = self._counters
        self._counters = replace(c, **{k: getattr(c, k) + v for k, v in inc.items()})

    def _snapshot(self, axis: _Axis, now: float) -> AxisSnapshot:
        tr = axis.cfg.transmission
        pos, vel, tq = axis.position_rev, axis.velocity_rev_s, axis.torque_nm
        return AxisSnapshot(
            name=axis.cfg.name,
            node_id=axis.cfg.node_id,
            stamp=now,
            alive=axis.alive,
            heartbeat_age_s=None if axis.last_heartbeat is None else now - axis.last_heartbeat,
            axis_state=axis.axis_state,
            axis_error=axis.axis_error,
            armed_mode=axis.armed_mode,
            position_rev=pos,
            velocity_rev_s=vel,
            torque_estimate_nm=tq,
            turnbuckle_angle_rad=None if pos is None else tr.motor_rev_to_turnbuckle_rad(pos),
            turnbuckle_velocity_rad_s=(
                None if vel is None else tr.motor_rev_s_to_turnbuckle_rad_s(vel)
            ),
            turnbuckle_effort_nm=None if tq is None else tr.motor_torque_to_turnbuckle_torque(tq),
            travel_m=None if pos is None else tr.motor_rev_to_travel_m(pos),
            travel_velocity_m_s=None if vel is None else tr.motor_rev_s_to_travel_m_s(vel),
            tension_n=None if tq is None else tr.torque_nm_to_tension_n(tq),
            firmware='' if axis.firmware is None else str(axis.firmware),
        )

    def _check_heartbeats_locked(self) -> None:
        now = self._clock()
        for axis in self._axes.values():
            if axis.alive and (
                axis.last_heartbeat is None
                or now - axis.last_heartbeat > self.heartbeat_timeout_s
            ):
                axis.alive = False
                axis.armed_mode = None
                # a drive heard again may be another one (swapped, reflashed): its firmware is
                # asked again at its first heartbeat. The last answer stands meanwhile: making
                # the next arm wait for it turned a busy host's lag into refused arms.
                axis.version_asked = False
                self._count(heartbeat_losses=1)

    def _require_alive_locked(self, axis: _Axis) -> None:
        if self._state is not ConnectionState.CONNECTED:
            raise NotConnectedError(
                f'{self.name}: CAN bus {self._state.value}'
                + (f' ({self._bus_error})' if self._bus_error else '')
                + '; command rejected, not queued'
            )
        self._check_heartbeats_locked()
        if not axis.alive:
            age = (
                'never seen'
                if axis.last_heartbeat is None
                else f'last {self._clock() - axis.last_heartbeat:.2f} s ago'
            )
            raise NotConnectedError(
                f'finger {axis.cfg.name!r} (node {axis.cfg.node_id}): no heartbeat ({age}); '
                'command rejected, not queued'
            )

    def _require_firmware(self, axis: _Axis) -> None:
        """Raise unless the axis's firmware is known and spoken; asks Get_Version if unknown.

        Waits up to ``confirm_timeout_s`` for the answer.

        :raises UnsupportedFirmwareError: unsupported version, or no answer to Get_Version.
        """
        where = f'finger {axis.cfg.name!r} (node {axis.cfg.node_id})'
        with self._lock:
            version = axis.firmware
        if version is None:
            self._send(codec.rtr(axis.cfg.node_id, codec.Cmd.GET_VERSION))
            deadline = self._clock() + self.confirm_timeout_s
            with self._changed:
                while axis.firmware is None and self._clock() < deadline:
                    self._changed.wait(min(max(deadline - self._clock(), 0.0), 0.05))
                version = axis.firmware
            if version is None:
                raise odrive_fw.no_version_answer(where, self.confirm_timeout_s)
        odrive_fw.check_supported(version, where)

    def _send_armed(self, axis: _Axis, mode: ControlMode, frame: codec.Frame) -> None:
        with self._lock:
            self._require_alive_locked(axis)
            if axis.armed_mode is not mode or axis.axis_state != AxisState.CLOSED_LOOP_CONTROL:
                current = 'not armed' if axis.armed_mode is None else axis.armed_mode.name
                raise StateError(
                    f'finger {axis.cfg.name!r}: not armed in {mode.name} ({current}, axis state '
                    f'{axis.axis_state}, errors {codec.describe_errors(axis.axis_error)}); '
                    f'call arm({axis.cfg.name!r}, ControlMode.{mode.name}) first'
                )
        self._send(frame)

    def _send_and_mark(self, axis: _Axis, frame: codec.Frame) -> int:
        with self._lock:
            seq = axis.heartbeat_seq
        self._send(frame)
        return seq

    def _wait_state(self, axis: _Axis, seq: int, state: AxisState, *, allow_error: bool) -> None:
        deadline = self._clock() + self.confirm_timeout_s
        with self._changed:
            while True:
                if axis.heartbeat_seq > seq:
                    if axis.axis_state == state and (allow_error or axis.axis_error == 0):
                        return
                    if not allow_error and axis.axis_error and axis.heartbeat_seq > seq + 1:
                        raise DeviceError(
                            f'finger {axis.cfg.name!r} (node {axis.cfg.node_id}) did not enter '
                            f'{state.name}: axis error {codec.describe_errors(axis.axis_error)}'
                        )
                remaining = deadline - self._clock()
                if remaining <= 0.0:
                    raise DeviceTimeoutError(
                        f'finger {axis.cfg.name!r} (node {axis.cfg.node_id}): no heartbeat '
                        f'confirming {state.name} within {self.confirm_timeout_s} s (last state '
                        f'{axis.axis_state}, errors {codec.describe_errors(axis.axis_error)})'
                    )
                self._changed.wait(min(remaining, 0.05))

    def _send(self, frame: codec.Frame) -> None:
        if self._state is not ConnectionState.CONNECTED:
            raise NotConnectedError(
                f'{self.name}: CAN bus {self._state.value}; command rejected, not queued'
            )
        msg = can.Message(
            arbitration_id=frame.arbitration_id,
            data=frame.data,
            is_extended_id=False,
            is_remote_frame=frame.is_remote,
            dlc=0 if frame.is_remote else len(frame.data),
        )
        try:
            with self._send_lock:
                self._bus.send(msg, timeout=SEND_TIMEOUT_S)
        except can.CanError as exc:
            if not isinstance(exc.__cause__, serial.SerialTimeoutException):
                with self._lock:
                    self._count(send_errors=1)
                    self._lost_locked(f'send failed: {exc}')
                raise NotConnectedError(
                    f'{self.name}: CAN send of id 0x{frame.arbitration_id:03x} failed ({exc}); '
                    'command rejected'
                ) from exc
            # The adapter did not take the line in time (a busy host or adapter): this frame
            # is not sent, the link is not lost; heartbeats tell whether the drives are there.
            with self._lock:
                self._count(send_errors=1)
            raise NotConnectedError(
                f'{self.name}: CAN send of id 0x{frame.arbitration_id:03x} timed out after '
                f'{SEND_TIMEOUT_S} s (the adapter did not take it); command not sent, not queued'
            ) from exc
        except (OSError, ValueError) as exc:
            with self._lock:
                self._count(send_errors=1)
                self._lost_locked(f'send failed: {exc}')
            raise NotConnectedError(
                f'{self.name}: CAN send of id 0x{frame.arbitration_id:03x} failed ({exc}); '
                'command rejected'
            ) from exc
        with self._lock:
            self._count(frames_sent=1)

    def _lost_locked(self, reason: str) -> None:
        self._state = ConnectionState.LOST
        self._bus_error = reason
        for axis in self._axes.values():
            axis.armed_mode = None
        self._changed.notify_all()

    def _reader(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._bus.recv(timeout=0.05)
            except can.CanError as exc:
                if isinstance(exc.__cause__, UnicodeDecodeError):
                    self._drop_garbled_line()
                    continue
                with self._lock:
                    self._lost_locked(f'receive failed: {exc}')
                return
            except OSError as exc:
                with self._lock:
                    self._lost_locked(f'receive failed: {exc}')
                return
            except (ValueError, IndexError):
                # python-can's slcan recv parses a line it read whole: a garbled line (cut,
                # non-hex, non-ASCII) raises here, and the next line parses again.
                with self._lock:
                    self._count(rx_errors=1)
                continue
            if msg is None:
                continue
            with self._lock:
                ask = self._handle_locked(msg)
                self._changed.notify_all()
            if ask is not None:
                with contextlib.suppress(NotConnectedError):
                    self._send(codec.rtr(ask, codec.Cmd.GET_VERSION))

    def _drop_garbled_line(self) -> None:
        """Count a line with a non-ASCII byte and clear python-can's slcan line buffer.

        python-can's slcan (4.6) raises CanOperationError from the UnicodeDecodeError and keeps
        the bytes in its buffer, so every later read would fail the same way; the adapter is
        there all along.
        """
        with self._lock:
            self._count(rx_errors=1)
        flush = getattr(self._bus, 'flush', None)
        if callable(flush):
            with contextlib.suppress(can.CanError, OSError):
                flush()

    def _handle_locked(self, msg: can.Message) -> int | None:
        """Apply one received frame; returns a node id to ask Get_Version of, if any."""
        self._count(frames_received=1)
        if (
            msg.is_extended_id
            or msg.is_error_frame
            or msg.is_remote_frame
            or msg.arbitration_id > 0x7FF
        ):
            self._count(other_frames=1)
            return None
        node, cmd = msg.arbitration_id >> 5, msg.arbitration_id & 0x1F
        axis = self._by_node.get(node)
        if axis is None or cmd not in _REPLIES:
            self._count(other_frames=1)
            return None
        data = bytes(msg.data)
        ask: int | None = None
        now = self._clock()
        try:
            if cmd == codec.Cmd.HEARTBEAT:
                hb = codec.decode_heartbeat(data)
                axis.last_heartbeat = now
                axis.heartbeat_seq += 1
                axis.axis_state = hb.axis_state
                axis.axis_error = hb.axis_error
                axis.alive = True
                if hb.axis_state != AxisState.CLOSED_LOOP_CONTROL or hb.axis_error:
                    axis.armed_mode = None
                self._count(heartbeats=1)
                if not axis.version_asked:
                    axis.version_asked = True
                    ask = axis.cfg.node_id
            elif cmd == codec.Cmd.GET_VERSION:
                axis.firmware = codec.decode_version(data)
                self._count(versions=1)
            elif cmd == codec.Cmd.GET_ENCODER_ESTIMATES:
                axis.position_rev, axis.velocity_rev_s = codec.decode_encoder_estimates(data)
                self._count(encoder_estimates=1)
            elif cmd == codec.Cmd.GET_TORQUES:
                if not _speaks_0_6(axis):
                    self._count(other_frames=1)  # 0.5.x: an ADC voltage, not torques
                    return ask
                _, axis.torque_nm = codec.decode_torques(data)
            elif cmd == codec.Cmd.GET_ERROR:
                a, b = codec.decode_get_error(data)
                axis.extra['error'] = (float(a), float(b))
            elif cmd == codec.Cmd.GET_IQ:
                axis.extra['iq'] = codec.decode_iq(data)
            elif cmd == codec.Cmd.GET_TEMPERATURE:
                axis.extra['temperature'] = codec.decode_temperature(data)
            else:
                axis.extra['bus_voltage_current'] = codec.decode_bus_voltage_current(data)
        except ProtocolError:
            self._count(malformed_frames=1)
        return ask
