"""The device side of the simulated rig: emulators on pseudo-terminals, wired to the physics.

From the rig description :class:`DeviceBridge` creates

* one :class:`~jamming_sim.emulators.alicat.AlicatEmulator` per regulator (unit id, device units
  and range from the description), served by a :class:`PtyServer` paced at the regulator's baud
  rate, symlinked at ``run_dir/<port>``;
* one :class:`~jamming_sim.emulators.numato.NumatoEmulator` (``valve_board.channels`` relays) at
  ``run_dir/<valve_board.port>``;
* one :class:`~jamming_sim.emulators.odrive.ODriveEmulator` with an axis per finger (node ids
  from the description) behind an :class:`~jamming_sim.emulators.slcan.SlcanAdapter` at
  ``run_dir/<can.channel>`` (``can.interface`` must be ``slcan``); the drives' bus runs at
  ``can.bitrate``, and the adapter enforces it and the bus capacity.

Ports under the description's ``run_dir`` (the parser resolves relative ones against it) and
relative ports are placed under the bridge's ``run_dir`` (so a test can use its own directory);
any other absolute port is used as the symlink path itself.

Wiring (the emulators run on their server threads in wall-clock time; the physics in sim time):

* chamber physics -> Alicat: ``set_pressure_source`` returns :meth:`Rig.regulator_reading`, the
  regulator's outlet (manifold) pressure plus injected noise;
* Alicat -> physics: before each step :meth:`sync` copies every emulator's setpoint and hold into
  :meth:`Rig.command_regulator`;
* Numato -> valves: :meth:`sync` copies ``relay_mask`` into :meth:`Rig.command_relays` (the
  valve switching delay then runs in sim time);
* chamber physics -> Numato analog inputs: a line with a ``sensor`` in the description reads its
  chamber pressure on ``adc_channel`` through the ratiometric transfer function of the real
  sensor, ``counts = round(1023 (0.1 + 0.8 (p - p_min) / (p_max - p_min)))``, clipped to the
  ADC's 0..1023 (written here independently of the driver's inverse);
* ODrive -> cable: :meth:`sync` runs the axes up to the present (the CAN emulator's thread
  sleeps between frames and cyclic messages, see :class:`PtyServer`) and turns each axis
  position into cable travel (:meth:`Rig.set_cable_travel`); the axis's ``set_load_torque``
  hook returns the cable tension as load torque (:meth:`FingerBody.load_torque`, from an
  immutable law snapshot), plus a stall torque and torque noise when those faults are active.

Thread-safety: :meth:`sync` runs on the stepping thread; the hooks only read floats and
immutable snapshots. :meth:`start` / :meth:`stop` are idempotent; :meth:`stop` removes every
symlink.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from jamming_sim.emulators.alicat import UNITS, AlicatEmulator, AlicatState
from jamming_sim.emulators.numato import NumatoEmulator
from jamming_sim.emulators.odrive import AxisSim, ODriveEmulator
from jamming_sim.emulators.pty_server import PtyServer
from jamming_sim.emulators.slcan import SlcanAdapter
from jamming_sim.errors import EmulatorError
from jamming_sim.rig.fingers import FingerBody
from jamming_sim.rig.rig import Rig

STOP_DAMPING_NM_PER_REV_S = 0.05
"""Viscous term of a stalled drive train (N m per rev/s): stops the rotor without chatter."""

# ESTIMATES for a small BLDC turnbuckle motor (2208-class gimbal motor): rotor inertia
# 5e-6 kg m^2, viscous friction 1e-4 N m/(rev/s), and a velocity gain tuned to it
# (velocity-loop bandwidth vel_gain / (2 pi J) = 95 rad/s, stable at the emulator's 1 ms step),
# under the ODrive's default position gain, and the velocity integrator at ODrive's default
# ratio to the velocity gain (fw-v0.5.6 controller.hpp: vel_gain 1/6, vel_integrator_gain 2/6,
# i.e. 2 /s). The drive's torque estimate while moving at grasp speed is then the cable's
# torque within about 1 N of tension. Following a ramp at w rev/s against a load torque tau,
# the proportional part of this cascade lags its setpoint by (tau + damping w) /
# (vel_gain pos_gain) rev; the integrator then winds that lag down with a time constant of
# about vel_gain / vel_integrator_gain = 0.5 s (bench/bench_mode_manager.py counts the lag as
# physical).
TURNBUCKLE_INERTIA_KG_M2 = 5.0e-6
TURNBUCKLE_DAMPING_NM_PER_REV_S = 1.0e-4
TURNBUCKLE_VEL_GAIN_NM_PER_REV_S = 3.0e-3
TURNBUCKLE_VEL_INTEGRATOR_GAIN_NM_PER_REV = 2.0 * TURNBUCKLE_VEL_GAIN_NM_PER_REV_S
TURNBUCKLE_POS_GAIN_PER_S = 20.0


@dataclass
class AxisFaults:
    """Fault state of one axis's load (read by the load-torque hook)."""

    stall_torque_nm: float = 0.0
    noise_std_nm: float = 0.0
    noise_now_nm: float = 0.0


@dataclass
class DeviceBridge:
    """Emulators + pty servers for one :class:`Rig` (see the module docstring).

    :param rig: the physics.
    :param run_dir: directory of the device symlinks (created if missing).
    :raises EmulatorError: a device cannot be emulated as described.
    """

    rig: Rig
    run_dir: str
    alicats: dict[str, AlicatEmulator] = field(default_factory=dict)
    servers: dict[str, PtyServer] = field(default_factory=dict)
    numato: NumatoEmulator | None = None
    odrive: ODriveEmulator | None = None
    slcan: SlcanAdapter | None = None
    axis_faults: dict[str, AxisFaults] = field(default_factory=dict)
    _axes: dict[str, AxisSim] = field(default_factory=dict)
    _started: bool = False

    def __post_init__(self) -> None:
        d = self.rig.description
        for name, reg in d.regulators.items():
            label = reg.device_units.upper()
            if label not in UNITS:
                raise EmulatorError(f'regulator {name}: device_units {reg.device_units!r} cannot '
                                    f'be emulated; use one of {sorted(UNITS)}')
            per_unit, absolute = UNITS[label]
            offset = self.rig.ambient_pa if absolute else 0.0
            emu = AlicatEmulator(
                reg.unit_id, unit_label=reg.device_units,
                range_low=(reg.range_pa[0] + offset) / per_unit,
                range_high=(reg.range_pa[1] + offset) / per_unit,
                ambient_pa=self.rig.ambient_pa)
            emu.set_pressure_source(self._source(name))
            self.alicats[name] = emu
            self.servers[name] = PtyServer(emu, link=self._path(reg.port), baud=reg.baud,
                                           tick_s=0.02, name=name)
        vb = d.valve_board
        self.numato = NumatoEmulator(board=vb.model, adc_source=self._adc())
        self.servers['valve_board'] = PtyServer(self.numato, link=self._path(vb.port),
                                                tick_s=0.02, name='valve_board')
        if d.can.interface != 'slcan':
            raise EmulatorError(f'can.interface is {d.can.interface!r}: the simulated rig '
                                'serves its ODrive axes behind an SLCAN adapter; use slcan')
        self._axes = {f.name: AxisSim(node_id=f.spec.node_id,
                                      inertia_kg_m2=TURNBUCKLE_INERTIA_KG_M2,
                                      damping_nm_per_rev_s=TURNBUCKLE_DAMPING_NM_PER_REV_S,
                                      vel_gain=TURNBUCKLE_VEL_GAIN_NM_PER_REV_S,
                                      vel_integrator_gain=(
                                          TURNBUCKLE_VEL_INTEGRATOR_GAIN_NM_PER_REV),
                                      pos_gain=TURNBUCKLE_POS_GAIN_PER_S)
                      for f in self.rig.fingers}
        self.odrive = ODriveEmulator(list(self._axes.values()))
        for f in self.rig.fingers:
            self.axis_faults[f.name] = AxisFaults()
            self._axes[f.name].set_load_torque(self._load(f, self._axes[f.name]))
        # The drives run at the description's bitrate: a host opening the adapter at another
        # one hears nothing, as on the rig.
        self.slcan = SlcanAdapter(self.odrive, bus_bitrate=d.can.bitrate)
        # Event-driven: the adapter's next_due (a cyclic frame due, or frames through the
        # bus) says when its thread wakes; tick_s is unused for it.
        self.servers['can'] = PtyServer(self.slcan, link=self._path(d.can.channel),
                                        name='can')

    # ------------------------------------------------------------------ paths
    def _path(self, port: str) -> str:
        if '://' in port:
            raise EmulatorError(f'port {port!r} is a URL; the simulated rig needs a path')
        base = self.rig.description.run_dir
        if base and os.path.isabs(port) and os.path.commonpath([base, port]) == base:
            port = os.path.relpath(port, base)  # the description resolved it against its run_dir
        return port if os.path.isabs(port) else os.path.join(self.run_dir, port)

    def paths(self) -> dict[str, str]:
        """Device name -> the path a driver opens (the symlink)."""
        return {name: server.path for name, server in self.servers.items()}

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> DeviceBridge:
        """Create the run directory, the ptys and symlinks; start the server threads."""
        if self._started:
            return self
        os.makedirs(self.run_dir, exist_ok=True)
        started: list[PtyServer] = []
        try:
            for server in self.servers.values():
                server.start()
                started.append(server)
        except EmulatorError:
            for server in started:
                server.stop()
            raise
        self._started = True
        return self

    def stop(self) -> None:
        """Stop every server and remove every symlink (idempotent)."""
        for server in self.servers.values():
            server.stop()
        self._started = False

    def __enter__(self) -> DeviceBridge:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ wiring
    def _source(self, name: str) -> Callable[[float, AlicatState], float]:
        rig = self.rig

        def source(now: float, state: AlicatState) -> float:
            return rig.regulator_reading(name)

        return source

    def _adc(self) -> Callable[[int, float], int]:
        rig = self.rig
        sensors = {line.sensor.adc_channel: (name, line.sensor.range_pa)
                   for name, line in rig.description.lines.items() if line.sensor is not None}

        def adc(channel: int, now: float) -> int:
            if channel not in sensors:
                return 0  # nothing wired: the input is pulled low
            line, (low, high) = sensors[channel]
            fraction = 0.1 + 0.8 * (rig.chamber_pressure(line) - low) / (high - low)
            return min(1023, max(0, round(1023.0 * fraction)))

        return adc

    def _load(self, finger: FingerBody, axis: AxisSim) -> Callable[[float, float, float], float]:
        faults = self.axis_faults

        def load(now: float, pos_rev: float, vel_rev_s: float) -> float:
            tau = finger.load_torque(pos_rev)
            fault = faults[finger.name]
            if fault.stall_torque_nm > 0.0:
                limit = fault.stall_torque_nm
                tau += max(-limit, min(limit, axis.torque - tau))
                tau += STOP_DAMPING_NM_PER_REV_S * vel_rev_s
            return tau + fault.noise_now_nm

        return load

    def sync(self) -> None:
        """Copy device commands into the rig (call before each :meth:`Rig.step`)."""
        rig = self.rig
        for name, emu in self.alicats.items():
            st = emu.state()
            rig.command_regulator(name, st.setpoint_gauge_pa, hold=bool(st.hold))
        if self.numato is not None:
            rig.command_relays(self.numato.relay_mask)
        if self.odrive is not None:
            self.odrive.advance(time.monotonic())  # the emulators' clock (their server threads)
        for f in rig.fingers:
            axis = self._axes[f.name]
            rig.set_cable_travel(f.name, f.travel_from_motor(axis.pos))
            fault = self.axis_faults[f.name]
            if fault.noise_std_nm > 0.0:
                fault.noise_now_nm = float(rig.rng.normal(0.0, fault.noise_std_nm))
            else:
                fault.noise_now_nm = 0.0

    def axis(self, finger: str) -> AxisSim:
        """The emulated axis of ``finger``. :raises EmulatorError: unknown finger."""
        try:
            return self._axes[finger]
        except KeyError:
            raise EmulatorError(f'unknown finger {finger!r}; fingers: '
                                f'{", ".join(self._axes)}') from None
