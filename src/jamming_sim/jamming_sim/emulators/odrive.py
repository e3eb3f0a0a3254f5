"""Emulator of ODrive axes speaking CAN Simple (firmware 0.6) on one bus.

:class:`ODriveEmulator` holds one or more :class:`AxisSim` and is transport-free: it consumes
frames (:meth:`~ODriveEmulator.handle`) and emits replies and cyclic frames
(:meth:`~ODriveEmulator.tick`) as ``(arbitration_id, data)`` pairs. :class:`CanBusRunner` puts it
on any python-can bus (``virtual`` in the same process, or a real/virtual socketcan);
:mod:`jamming_sim.emulators.slcan` puts it behind an SLCAN adapter on a pty.

Implemented (sources in ``docs/devices.md``, "ODrive (CAN Simple)"): heartbeat and encoder
estimates sent cyclically; answers to an RTR, or to a data frame with DLC 0 (firmware 0.5.5
release notes; 0.5.6 ``can_simple.cpp`` ``if (msg.rtr || msg.len == 0)``), for Get_Version,
Get_Error, Get_Encoder_Estimates, Get_Iq, Get_Temperature, Get_Bus_Voltage_Current, Get_Torques;
no answer to a Heartbeat RTR (0.5.6 ``do_command``: "We don't currently do anything to respond
to ODrive heartbeat messages"). Estop, Set_Axis_State (closed loop refused: procedure result
14 NOT_CALIBRATED on an uncalibrated axis, 3 DISARMED while an error is set), Set_Controller_Mode,
Set_Input_Pos/Vel/Torque, Set_Limits, Set_Pos_Gain, Set_Vel_Gains, Clear_Errors,
Set_Absolute_Position, Reboot. ``AxisSim.family = "0.5"`` makes an axis speak what a 0.5.x drive
does where the driver's firmware check looks: the 0.5.6 heartbeat layout, ESTOP_REQUESTED
0x4000, no answer on ids 0x00 (CANopen NMT there) and 0x1C (Get_ADC_Voltage, a data request).

Dynamics: a rotor of inertia ``inertia_kg_m2`` with viscous damping, driven by the firmware's
cascade (0.5.6 ``controller.cpp`` ``Controller::update``): a P position loop
(``pos_gain``) into a PI velocity loop (``vel_gain``, ``vel_integrator_gain``; the integrator
decays by 0.99 per control period while the torque is limited, is clamped at
``vel_integrator_limit`` and reset outside velocity/position control), or by the torque input;
clamped by ``torque_constant * current_limit`` and the velocity limit, minus an external load
torque from :meth:`AxisSim.set_load_torque` (the sim's cable model). Faults:
:meth:`ODriveEmulator.drop_node`, :meth:`ODriveEmulator.raise_axis_error`.

The encoding here is written independently of ``jamming_control`` (plain :mod:`struct`), so a
codec bug on either side shows up in the contract tests. Thread-safety: one internal lock.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import can

from jamming_sim.emulators._history import append_bounded
from jamming_sim.errors import EmulatorError

GET_VERSION = 0x00
HEARTBEAT = 0x01
ESTOP = 0x02
GET_ERROR = 0x03
SET_AXIS_STATE = 0x07
GET_ENCODER_ESTIMATES = 0x09
SET_CONTROLLER_MODE = 0x0B
SET_INPUT_POS = 0x0C
SET_INPUT_VEL = 0x0D
SET_INPUT_TORQUE = 0x0E
SET_LIMITS = 0x0F
GET_IQ = 0x14
GET_TEMPERATURE = 0x15
REBOOT = 0x16
GET_BUS_VOLTAGE_CURRENT = 0x17
CLEAR_ERRORS = 0x18
SET_ABSOLUTE_POSITION = 0x19
SET_POS_GAIN = 0x1A
SET_VEL_GAINS = 0x1B
GET_TORQUES = 0x1C

IDLE = 1
CLOSED_LOOP = 8
TORQUE_CONTROL = 1
VELOCITY_CONTROL = 2
POSITION_CONTROL = 3
ESTOP_REQUESTED = 0x2000000
ESTOP_REQUESTED_0_5 = 0x4000  # fw-v0.5.6 odrive-interface.yaml, ODrive.Axis error bit 14
PROCEDURE_SUCCESS = 0
PROCEDURE_DISARMED = 3
PROCEDURE_NOT_CALIBRATED = 14
CONTROL_PERIOD_S = 1.0 / 8000.0  # ODrive v3 current_meas_period (8 kHz control loop)
INTEGRATOR_DECAY = 0.99  # per control period while the torque is limited (controller.cpp)

#: Ids answered to an RTR or an empty data frame (0.6); never the heartbeat.
_REQUESTS = frozenset({GET_VERSION, GET_ERROR, GET_ENCODER_ESTIMATES, GET_IQ, GET_TEMPERATURE,
                       GET_BUS_VOLTAGE_CURRENT, GET_TORQUES})
#: Of those, the ones a 0.5.x drive answers with the same id and layout (0.5.6 can_simple.hpp:
#: 0x03 is Get_Motor_Error, 0x15 Get_Sensorless_Estimates, 0x1C Get_ADC_Voltage there).
_REQUESTS_0_5 = frozenset({GET_ENCODER_ESTIMATES, GET_IQ, GET_BUS_VOLTAGE_CURRENT})
LoadTorque = Callable[[float, float, float], float]  # (now, pos_rev, vel_rev_s) -> N m
Frame = tuple[int, bytes]


def _same_bits(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Whether two tuples of floats are equal bit for bit (0.0 and -0.0 differ, NaN never)."""
    return a == b and all(math.copysign(1.0, x) == math.copysign(1.0, y)
                          for x, y in zip(a, b, strict=True))


@dataclass
class AxisSim:
    """One emulated axis. Units: rev, rev/s, N m, A, s."""

    node_id: int
    heartbeat_period_s: float = 0.1
    encoder_period_s: float = 0.01
    inertia_kg_m2: float = 3.0e-4
    damping_nm_per_rev_s: float = 0.002
    torque_constant_nm_per_a: float = 0.05
    pos_gain: float = 20.0  # (rev/s) per rev
    vel_gain: float = 0.1  # N m per (rev/s)
    vel_integrator_gain: float = 0.2  # N m per rev; ODrive's default ratio to vel_gain is 2 /s
    vel_integrator_limit: float = math.inf  # N m
    calibrated: bool = True
    family: str = '0.6'  # '0.6' or '0.5': which CAN Simple generation the axis speaks
    firmware_version: tuple[int, int, int] = (0, 6, 10)
    hardware_version: tuple[int, int, int] = (4, 4, 58)  # made up: no source gives a value
    vel_limit: float = 10.0
    current_limit: float = 10.0
    bus_voltage: float = 24.0
    state: int = IDLE
    error: int = 0
    disarm_reason: int = 0
    control_mode: int = POSITION_CONTROL
    input_mode: int = 1
    input_pos: float = 0.0
    input_vel: float = 0.0
    input_torque: float = 0.0
    vel_ff: float = 0.0
    torque_ff: float = 0.0
    pos: float = 0.0
    vel: float = 0.0
    torque: float = 0.0
    torque_target: float = 0.0
    vel_integrator_torque: float = 0.0
    procedure_result: int = 0
    dropped: bool = False
    load_torque: LoadTorque | None = None
    _next_hb: float | None = None
    _next_enc: float | None = None
    _last_t: float | None = None
    sent: dict[int, int] = field(default_factory=dict)

    def set_load_torque(self, fn: LoadTorque | None) -> None:
        """External load torque on the rotor (N m, opposing positive motion when positive)."""
        self.load_torque = fn

    @property
    def torque_limit(self) -> float:
        """Torque available at the current limit (N m)."""
        return self.torque_constant_nm_per_a * self.current_limit

    def step(self, now: float) -> None:
        """Integrate the dynamics up to ``now`` in steps of at most 1 ms (the remainder last).

        A ``now`` at or before the last one integrates nothing (time never runs backwards, so
        two threads advancing the axis cannot integrate an interval twice). Every step is
        :meth:`_substep`, a function of the state (``pos``, ``vel``, ``vel_integrator_torque``,
        ``torque``, ``torque_target``), the parameters, ``dt`` and the load hook's answer, which
        is asked with this call's ``now`` and the state. So once a full 1 ms step leaves that
        state unchanged bit for bit (an axis at rest: IDLE and still, or holding in closed loop
        at its fixed point), every further full step of this call would too, and they are
        skipped: the result is identical, not approximated. This assumes the hook answers the
        same for the same arguments within one call, as the rig's does (it reads the rig's
        state, which nothing on this thread changes).
        """
        last = self._last_t
        if last is None:
            self._last_t = now
            return
        if now <= last:
            return
        remaining = now - last
        self._last_t = now
        while remaining > 1e-9:
            dt = min(remaining, 0.001)
            remaining -= dt
            if dt != 0.001:
                self._substep(now, dt)
                continue
            before = (self.pos, self.vel, self.vel_integrator_torque, self.torque,
                      self.torque_target)
            self._substep(now, dt)
            if _same_bits(before, (self.pos, self.vel, self.vel_integrator_torque,
                                   self.torque, self.torque_target)):
                # a fixed point: the remaining full steps change nothing; keep the same
                # sequence of remainders so the last (partial) step is the one computed
                while remaining > 1e-9 and min(remaining, 0.001) == 0.001:
                    remaining -= 0.001

    def _substep(self, now: float, dt: float) -> None:
        limit = self.torque_limit
        if self.state == CLOSED_LOOP:
            if self.control_mode == POSITION_CONTROL:
                vel_cmd = self.pos_gain * (self.input_pos - self.pos) + self.vel_ff
            elif self.control_mode == VELOCITY_CONTROL:
                vel_cmd = self.input_vel
            else:
                vel_cmd = math.nan
            if math.isnan(vel_cmd):
                target = self.input_torque
                if self.vel > self.vel_limit:
                    target = min(target, self.vel_gain * (self.vel_limit - self.vel))
                elif self.vel < -self.vel_limit:
                    target = max(target, self.vel_gain * (-self.vel_limit - self.vel))
            else:
                vel_cmd = max(-self.vel_limit, min(self.vel_limit, vel_cmd))
                v_err = vel_cmd - self.vel
                target = self.vel_gain * v_err + self.torque_ff + self.vel_integrator_torque
                if abs(target) > limit:
                    self.vel_integrator_torque *= INTEGRATOR_DECAY ** (dt / CONTROL_PERIOD_S)
                else:
                    self.vel_integrator_torque += self.vel_integrator_gain * dt * v_err
                lim = self.vel_integrator_limit
                self.vel_integrator_torque = max(-lim, min(lim, self.vel_integrator_torque))
            if math.isnan(vel_cmd):
                self.vel_integrator_torque = 0.0  # torque control: the integrator is reset
            self.torque_target = target
            self.torque = max(-limit, min(limit, target))
        else:
            self.torque_target = 0.0
            self.torque = 0.0
            self.vel_integrator_torque = 0.0
        load = self.load_torque(now, self.pos, self.vel) if self.load_torque is not None else 0.0
        accel = (self.torque - load - self.damping_nm_per_rev_s * self.vel) / (
            self.inertia_kg_m2 * 2.0 * math.pi
        )
        self.vel += accel * dt
        self.pos += self.vel * dt

    def disarm(self, error_bits: int) -> None:
        """Go IDLE with ``error_bits`` set."""
        self.error |= error_bits
        self.disarm_reason = error_bits or self.disarm_reason
        self.state = IDLE

    @property
    def estop_bit(self) -> int:
        """ESTOP_REQUESTED in this axis's firmware generation."""
        return ESTOP_REQUESTED_0_5 if self.family == '0.5' else ESTOP_REQUESTED

    def heartbeat(self) -> bytes:
        """Heartbeat payload, 8 bytes.

        0.6 (DBC 0.6.10): u32 error, u8 state, u8 procedure result, bit 0 of byte 6 trajectory
        done, byte 7 reserved. 0.5 (0.5.6 ``send_heartbeat``): u32 error, u8 state, then motor,
        encoder and controller error flags, trajectory done in bit 7 of byte 7.
        """
        done = 1 if abs(self.input_pos - self.pos) < 0.01 else 0
        if self.family == '0.5':
            return struct.pack('<IBBBB', self.error, self.state, 0, 0, done << 7)
        return struct.pack('<IBBBx', self.error, self.state, self.procedure_result, done)

    def version(self) -> bytes:
        """Get_Version payload (DBC 0.6.10 layout): protocol, hardware and firmware bytes.

        The protocol byte (2) and the hardware bytes are made up: no source gives them.
        """
        return bytes((2, *self.hardware_version, *self.firmware_version, 0))

    def encoder(self) -> bytes:
        """Return the encoder estimates payload."""
        return struct.pack('<ff', self.pos, self.vel)


class ODriveEmulator:
    """Several axes on one bus.

    :param axes: node ids (default axes) or prepared :class:`AxisSim` objects.
    :raises EmulatorError: duplicate or out-of-range node ids.
    """

    def __init__(self, axes: Sequence[int | AxisSim] = (0,)) -> None:
        sims = [a if isinstance(a, AxisSim) else AxisSim(node_id=a) for a in axes]
        nodes = [s.node_id for s in sims]
        if not sims or len(set(nodes)) != len(nodes) or not all(0 <= n <= 63 for n in nodes):
            raise EmulatorError(f'odrive emulator needs unique node ids in [0, 63], got {nodes}')
        self._lock = threading.Lock()
        self.axes: dict[int, AxisSim] = {s.node_id: s for s in sims}
        self.frames_in = 0
        #: ``(node_id, cmd)`` of every data (non-RTR) frame an axis accepted, in order.
        self.log: list[tuple[int, int]] = []
        #: ``(node_id, cmd)`` of every request (RTR or empty data frame) an axis received.
        self.requests: list[tuple[int, int]] = []
        self._waker: Callable[[], None] | None = None

    def axis(self, node_id: int) -> AxisSim:
        """Return the axis with ``node_id``. :raises EmulatorError: no such node."""
        try:
            return self.axes[node_id]
        except KeyError:
            raise EmulatorError(f'odrive emulator has no node {node_id}') from None

    # ------------------------------------------------------------------ scheduling
    def set_waker(self, waker: Callable[[], None] | None) -> None:
        """Install ``waker``, called (from any thread) when the cyclic schedule changes.

        That is when :meth:`next_cyclic_s` may have moved earlier for a reason other than
        :meth:`tick` or :meth:`handle` (a node dropped or back), so a server sleeping until the
        old due time wakes up and asks again.
        """
        self._waker = waker

    def next_cyclic_s(self) -> float:
        """The time (``tick``'s clock) at which the next cyclic frame is due.

        The earliest heartbeat or encoder estimate of an axis on the bus; ``-inf`` when an axis
        has not started its schedule (the next :meth:`tick` starts it and sends its first
        frames); ``inf`` when no axis sends anything cyclically. A server that calls
        :meth:`tick` at this time sends the frames a server ticking on a fixed grid sends, each
        when it is due rather than at the next grid point, and sleeps in between: this is how
        the firmware's CAN thread waits too (fw-v0.5.6 ``odrive_can.cpp``
        ``can_server_thread``: ``osSemaphoreWait(sem_can, next_service_time)``, the time
        ``CANSimple::service_stack`` returns until the next cyclic message, or until a frame
        arrives).
        """
        due = math.inf
        with self._lock:
            for axis in self.axes.values():
                if axis.dropped:
                    continue
                for period, nxt in ((axis.heartbeat_period_s, axis._next_hb),
                                    (axis.encoder_period_s, axis._next_enc)):
                    if period > 0:
                        due = min(due, -math.inf if nxt is None else nxt)
        return due

    def advance(self, now: float) -> None:
        """Run every axis's dynamics up to ``now`` without sending anything.

        A reader of ``pos`` between events (the rig's physics) then sees the axis at ``now``.
        """
        with self._lock:
            for axis in self.axes.values():
                axis.step(now)

    # ------------------------------------------------------------------ faults / hooks
    def drop_node(self, node_id: int, dropped: bool = True) -> None:
        """Make a node vanish from the bus (no frames in or out) or come back."""
        with self._lock:
            axis = self.axis(node_id)
            axis.dropped = dropped
            axis._next_hb = axis._next_enc = None
        waker = self._waker
        if waker is not None:
            waker()

    def raise_axis_error(self, node_id: int, bits: int) -> None:
        """Set error bits on an axis; it disarms (IDLE) like a real fault."""
        with self._lock:
            self.axis(node_id).disarm(bits)

    def set_load_torque(self, node_id: int, fn: LoadTorque | None) -> None:
        """Install the sim's load-torque model on an axis."""
        with self._lock:
            self.axis(node_id).set_load_torque(fn)

    def sent_count(self, node_id: int, cmd: int) -> int:
        """How many frames with ``cmd`` the node has emitted."""
        with self._lock:
            return self.axis(node_id).sent.get(cmd, 0)

    # ------------------------------------------------------------------ traffic
    def tick(self, now: float) -> list[Frame]:
        """Advance the dynamics to ``now`` and return the cyclic frames due."""
        out: list[Frame] = []
        with self._lock:
            for axis in self.axes.values():
                axis.step(now)
                if axis.dropped:
                    continue
                if axis._next_hb is None:
                    axis._next_hb = now
                if axis._next_enc is None:
                    axis._next_enc = now
                if axis.heartbeat_period_s > 0:
                    while now >= axis._next_hb:
                        out.append(self._emit(axis, HEARTBEAT, axis.heartbeat()))
                        axis._next_hb += axis.heartbeat_period_s
                if axis.encoder_period_s > 0:
                    while now >= axis._next_enc:
                        out.append(self._emit(axis, GET_ENCODER_ESTIMATES, axis.encoder()))
                        axis._next_enc += axis.encoder_period_s
        return out

    def handle(
        self, arb_id: int, data: bytes, *, remote: bool, extended: bool, now: float
    ) -> list[Frame]:
        """Consume one frame from the bus; return the replies."""
        with self._lock:
            self.frames_in += 1
            if extended or arb_id > 0x7FF:
                return []
            axis = self.axes.get(arb_id >> 5)
            if axis is None or axis.dropped:
                return []
            axis.step(now)
            cmd = arb_id & 0x1F
            if remote or (not data and cmd in _REQUESTS):
                # an empty data frame is a request too (0.5.5 and later)
                append_bounded(self.requests, (axis.node_id, cmd))
                return self._answer_rtr(axis, cmd)
            append_bounded(self.log, (axis.node_id, cmd))
            self._command(axis, cmd, data)
            return []

    # ------------------------------------------------------------------ internals
    def _emit(self, axis: AxisSim, cmd: int, data: bytes) -> Frame:
        axis.sent[cmd] = axis.sent.get(cmd, 0) + 1
        return (axis.node_id << 5 | cmd, data)

    def _answer_rtr(self, axis: AxisSim, cmd: int) -> list[Frame]:
        payload: bytes | None = None
        if axis.family == '0.5' and cmd not in _REQUESTS_0_5:
            return []  # 0x00 is CANopen NMT, 0x1C Get_ADC_Voltage (needs a gpio byte) in 0.5
        if cmd == GET_VERSION:
            payload = axis.version()
        elif cmd == GET_ENCODER_ESTIMATES:
            payload = axis.encoder()
        elif cmd == GET_ERROR:
            payload = struct.pack('<II', axis.error, axis.disarm_reason)
        elif cmd == GET_IQ:
            iq = axis.torque / axis.torque_constant_nm_per_a
            iq_set = axis.torque_target / axis.torque_constant_nm_per_a
            payload = struct.pack('<ff', iq_set, iq)
        elif cmd == GET_TEMPERATURE:
            payload = struct.pack('<ff', 30.0, 32.0)
        elif cmd == GET_BUS_VOLTAGE_CURRENT:
            current = abs(axis.torque * axis.vel * 2.0 * math.pi) / axis.bus_voltage
            payload = struct.pack('<ff', axis.bus_voltage, current)
        elif cmd == GET_TORQUES:
            payload = struct.pack('<ff', axis.torque_target, axis.torque)
        if payload is None:
            return []
        return [self._emit(axis, cmd, payload)]

    def _command(self, axis: AxisSim, cmd: int, data: bytes) -> None:
        def floats(n: int) -> tuple[float, ...] | None:
            if len(data) < 4 * n:
                return None
            values = struct.unpack_from('<' + 'f' * n, data)
            return values if all(math.isfinite(v) for v in values) else None

        if cmd == ESTOP:
            axis.disarm(axis.estop_bit)
        elif cmd == SET_AXIS_STATE and len(data) >= 4:
            (requested,) = struct.unpack_from('<I', data)
            if requested == CLOSED_LOOP:
                if not axis.calibrated:
                    axis.procedure_result = PROCEDURE_NOT_CALIBRATED
                    axis.state = IDLE
                elif axis.error:
                    axis.procedure_result = PROCEDURE_DISARMED
                    axis.state = IDLE
                else:
                    axis.procedure_result = PROCEDURE_SUCCESS
                    axis.state = CLOSED_LOOP
                    axis.input_pos, axis.input_vel, axis.input_torque = axis.pos, 0.0, 0.0
                    axis.vel_ff = axis.torque_ff = 0.0
                    axis.vel_integrator_torque = 0.0
            elif requested == IDLE:
                axis.state = IDLE
        elif cmd == SET_CONTROLLER_MODE and len(data) >= 8:
            axis.control_mode, axis.input_mode = struct.unpack_from('<II', data)
        elif cmd == SET_INPUT_POS and len(data) >= 8:
            (pos,) = struct.unpack_from('<f', data)
            vel_ff, torque_ff = struct.unpack_from('<hh', data, 4)
            if math.isfinite(pos):
                axis.input_pos, axis.vel_ff, axis.torque_ff = pos, vel_ff * 1e-3, torque_ff * 1e-3
        elif cmd == SET_INPUT_VEL:
            values = floats(2)
            if values is not None:
                axis.input_vel, axis.torque_ff = values
        elif cmd == SET_INPUT_TORQUE:
            values = floats(1)
            if values is not None:
                axis.input_torque = values[0]
        elif cmd == SET_LIMITS:
            values = floats(2)
            if values is not None and values[0] > 0 and values[1] > 0:
                axis.vel_limit, axis.current_limit = values
        elif cmd == SET_POS_GAIN:
            values = floats(1)
            if values is not None:
                axis.pos_gain = values[0]
        elif cmd == SET_VEL_GAINS:
            values = floats(2)
            if values is not None:
                axis.vel_gain, axis.vel_integrator_gain = values
        elif cmd == CLEAR_ERRORS:
            axis.error = 0
            axis.disarm_reason = 0
            axis.procedure_result = 0
        elif cmd == SET_ABSOLUTE_POSITION:
            values = floats(1)
            if values is not None:
                axis.input_pos += values[0] - axis.pos
                axis.pos = values[0]
        elif cmd == REBOOT:
            axis.state, axis.error, axis.vel, axis.torque = IDLE, 0, 0.0, 0.0


class CanBusRunner:
    """Run an :class:`ODriveEmulator` on a python-can bus in a thread.

    :param bus: the bus the emulator sits on (e.g. ``can.Bus(interface="virtual", channel=x)``);
        with ``owns_bus`` it is shut down by :meth:`stop`.
    """

    def __init__(
        self,
        emulator: ODriveEmulator,
        bus: can.BusABC,
        *,
        owns_bus: bool = True,
        tick_s: float = 0.001,
    ) -> None:
        self.emulator = emulator
        self.bus = bus
        self.owns_bus = owns_bus
        self.tick_s = tick_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_out = 0
        self.send_errors = 0

    def start(self) -> CanBusRunner:
        """Start the thread (idempotent)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name='odrive-emu', daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and, if owned, shut the bus down (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.owns_bus:
            self.bus.shutdown()

    def __enter__(self) -> CanBusRunner:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _send(self, frames: list[Frame]) -> None:
        for arb_id, data in frames:
            try:
                self.bus.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False))
                self.frames_out += 1
            except can.CanError:
                self.send_errors += 1

    def _run(self) -> None:
        next_tick = time.monotonic()
        while not self._stop.is_set():
            timeout = max(0.0, next_tick - time.monotonic())
            try:
                msg = self.bus.recv(timeout=timeout)
            except can.CanError:
                return
            now = time.monotonic()
            if msg is not None and not msg.is_error_frame:
                self._send(
                    self.emulator.handle(
                        msg.arbitration_id,
                        bytes(msg.data),
                        remote=msg.is_remote_frame,
                        extended=msg.is_extended_id,
                        now=now,
                    )
                )
            if now >= next_tick:
                self._send(self.emulator.tick(now))
                next_tick += self.tick_s
                if next_tick < now - 0.1:
                    next_tick = now
