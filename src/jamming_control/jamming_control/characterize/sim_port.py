"""A :class:`~jamming_control.characterize.engine.RigPort` over the pure simulated rig.

For the tests and the bench: it steps :class:`jamming_sim.rig.rig.Rig` in virtual time (no ROS,
no ptys, no sleeping), and measures what the real devices would give the stack, nothing more:

* chamber pressure: the valve board's 10-bit ADC count of the ratiometric sensor (the same
  transfer function as the Numato emulator, :mod:`jamming_sim.rig.devices`), converted back with
  the stack's :class:`~jamming_control.devices.pressure_sensor.RatiometricSensor`, sampled at the
  valve board's ``poll_rate_hz``;
* regulator reading: the regulator's sensor (outlet pressure), sampled at the same instants;
* cable: the travel commanded and the tension the drive's torque gives
  (``tension_n`` plus optional Gaussian noise ``tension_noise_n``), ``cable_settle_s`` after
  the travel was set; or, with ``drive=True``, what the turnbuckle drive reports: the sim's
  ODrive axis (:class:`jamming_sim.emulators.odrive.AxisSim` with the simulated rig's
  turnbuckle gains, loaded by the finger's cable law) is moved as the turnbuckle node moves it
  (a setpoint every ``DRIVE_TICK_S``, ramped at the finger's ``max_speed_m_s`` with the ramp
  speed as velocity feed-forward; the move ends once the ramp is done and the travel is within
  ``DRIVE_TRAVEL_TOLERANCE_M``), and the point is read as the ROS port reads it: once the
  drive settled (:func:`~jamming_control.characterize.settle.settled_reading` on its (time,
  travel, torque x torque_to_tension) samples every ``DRIVE_TICK_S``).

The port moves the sim's object out of the fingers' reach at construction (the protocol is run
with the grasper empty). Not thread-safe.

:func:`randomized_description` draws a rig whose ``sim:`` truth differs from nominal (fixed
seed), :func:`finger_lines_description` one whose finger lines are faster or slower than
nominal; :func:`sim_truth` reads that truth back (closed forms of the chamber mass balance).
They are for tests and benchmarks, after a fit: the engine never calls them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from jamming_sim.emulators.odrive import CLOSED_LOOP, AxisSim
from jamming_sim.rig import devices
from jamming_sim.rig.fingers import FingerBody
from jamming_sim.rig.rig import Rig
from jamming_sim.rig_description import RigDescription, parse_rig_description

from jamming_control.characterize.engine import LineTrace
from jamming_control.characterize.errors import CharacterizeError
from jamming_control.characterize.settle import (
    CableSample,
    SettleSettings,
    newest_window,
    settled_reading,
    window_mean,
)
from jamming_control.devices.pressure_sensor import RatiometricSensor

_VALVES = {'PRESSURIZE': (True, False), 'HOLD': (False, False), 'VENT': (False, True)}
DRIVE_TICK_S = 0.02  # the turnbuckle node's poll and cable_states period (50 Hz)
DRIVE_TRAVEL_TOLERANCE_M = 2.0e-4  # the node's travel_tolerance_m: a move ends this close


def _cable_load(body: FingerBody) -> Callable[[float, float, float], float]:
    """The load-torque hook of ``body``'s axis: its cable law's tension at the axis position."""
    def load(_now: float, pos_rev: float, _vel_rev_s: float) -> float:
        return body.load_torque(pos_rev)
    return load


class SimRigPort:
    """Drives a pure :class:`Rig` (see the module docstring)."""

    def __init__(self, rig: Rig, tension_noise_n: float = 0.0, seed: int = 0,
                 cable_settle_s: float = 0.04, drive: bool = False,
                 settle: SettleSettings | None = None) -> None:
        self.rig = rig
        self.settle = settle or SettleSettings()
        self._axes: dict[str, AxisSim] = {}
        if drive:
            for body in rig.fingers:
                axis = AxisSim(node_id=body.spec.node_id,
                               inertia_kg_m2=devices.TURNBUCKLE_INERTIA_KG_M2,
                               damping_nm_per_rev_s=devices.TURNBUCKLE_DAMPING_NM_PER_REV_S,
                               vel_gain=devices.TURNBUCKLE_VEL_GAIN_NM_PER_REV_S,
                               vel_integrator_gain=(
                                   devices.TURNBUCKLE_VEL_INTEGRATOR_GAIN_NM_PER_REV),
                               pos_gain=devices.TURNBUCKLE_POS_GAIN_PER_S)
                axis.set_load_torque(_cable_load(body))
                axis.state = CLOSED_LOOP
                axis.pos = axis.input_pos = body.travel_m / body.spec.travel_per_motor_rev_m
                axis.step(rig.time_s)
                self._axes[body.name] = axis
        desc = rig.description
        self.period_s = 1.0 / desc.valve_board.poll_rate_hz
        self._next_sample = rig.time_s
        self._noise = tension_noise_n
        self._rng = np.random.default_rng(seed)
        self._settle_steps = max(1, round(cable_settle_s / rig.dt))
        self.sensors = {n: RatiometricSensor(*spec.sensor.range_pa)
                        for n, spec in desc.lines.items() if spec.sensor is not None}
        self.lost: set[str] = set()  # names made to fail (tests of a lost device)
        sim = desc.sim
        assert sim is not None
        rig.set_object(sim.object.shape, sim.object.diameter_m, (0.0, 0.5, 0.0),
                       sim.object.mass_kg)

    def now(self) -> float:
        """Sim time (s)."""
        return self.rig.time_s

    def _alive(self, name: str) -> None:
        if name in self.lost:
            raise CharacterizeError(f'{name}: device lost (no reply); the run stops')

    def set_line_pressure(self, line: str, setpoint_pa: float) -> None:
        """Command the regulator of ``line``."""
        reg = self.rig.description.lines[line].regulator
        self._alive(reg)
        self.rig.command_regulator(reg, setpoint_pa)

    def set_line_valve(self, line: str, state: str) -> None:
        """Command ``line``'s two relays."""
        self._alive('valve_board')
        inlet, exhaust = _VALVES[state]
        self.rig.command_line(line, inlet, exhaust)

    def _chamber(self, line: str) -> float:
        spec = self.rig.description.lines[line].sensor
        if spec is None:
            raise CharacterizeError(f'line {line} has no chamber sensor')
        low, high = spec.range_pa
        fraction = 0.1 + 0.8 * (self.rig.chamber_pressure(line) - low) / (high - low)
        counts = min(1023, max(0, round(1023.0 * fraction)))
        return self.sensors[line].counts_to_pa(counts)

    def record(self, lines: Sequence[str], duration_s: float) -> dict[str, LineTrace]:
        """Step the sim ``duration_s`` and sample every line at the poll rate."""
        out = {n: LineTrace() for n in lines}
        end = self.rig.time_s + duration_s
        while self.rig.time_s < end - 1e-9:
            self.rig.step()
            if self.rig.time_s >= self._next_sample - 1e-9:
                self._next_sample += self.period_s
                for n in lines:
                    self._alive(self.rig.description.lines[n].regulator)
                    self._alive('valve_board')
                    reg = self.rig.description.lines[n].regulator
                    out[n].t.append(self.rig.time_s)
                    out[n].chamber_pa.append(self._chamber(n))
                    out[n].regulator_pa.append(self.rig.regulator_reading(reg))
        return out

    def move_cable(self, finger: str, travel_m: float) -> tuple[float, float]:
        """Set the travel, let the drive settle, return (travel, tension)."""
        self._alive(finger)
        if finger in self._axes:
            return self._drive_move(finger, travel_m)
        spec = self.rig.description.fingers[finger]
        self.rig.set_cable_travel(finger, spec.home_travel_m + travel_m)
        self.rig.step(self._settle_steps)
        tension = self.rig.finger_by_name[finger].tension_n
        if self._noise > 0.0:
            tension += float(self._rng.normal(0.0, self._noise))
        return travel_m, tension

    def _drive_tick(self, finger: str) -> None:
        """Advance the rig and the finger's axis by one ``DRIVE_TICK_S``."""
        rig = self.rig
        axis = self._axes[finger]
        body = rig.finger_by_name[finger]
        end = rig.time_s + DRIVE_TICK_S
        while rig.time_s < end - 1e-9:
            rig.step()
            axis.step(rig.time_s)
            rig.set_cable_travel(finger, body.travel_from_motor(axis.pos))

    def _drive_move(self, finger: str, travel_m: float) -> tuple[float, float]:
        spec = self.rig.description.fingers[finger]
        axis = self._axes[finger]
        lead = spec.travel_per_motor_rev_m
        goal = spec.home_travel_m + travel_m
        axis.step(self.rig.time_s)  # it held its position while the port recorded
        setpoint = axis.pos * lead
        speed = spec.max_speed_m_s
        while True:  # the ramp, as the turnbuckle node runs it
            step = speed * DRIVE_TICK_S
            ramping = abs(goal - setpoint) > step
            setpoint = setpoint + math.copysign(step, goal - setpoint) if ramping else goal
            axis.input_pos = setpoint / lead
            axis.vel_ff = math.copysign(speed, goal - setpoint) / lead if ramping else 0.0
            self._drive_tick(finger)
            if not ramping and abs(axis.pos * lead - goal) <= DRIVE_TRAVEL_TOLERANCE_M:
                break
        samples: list[CableSample] = []
        waited = 0.0
        while True:
            self._drive_tick(finger)
            waited += DRIVE_TICK_S
            tension = axis.torque * spec.torque_to_tension_n_per_nm
            if self._noise > 0.0:
                tension += float(self._rng.normal(0.0, self._noise))
            samples.append((self.rig.time_s, axis.pos * lead - spec.home_travel_m, tension))
            reading = settled_reading(samples, self.settle)
            if reading is not None:
                return reading
            if waited >= self.settle.max_wait_s:
                return window_mean(newest_window(samples, self.settle.window_s) or samples)

    def make_safe(self, lines: Sequence[str], fingers: Sequence[str]) -> None:
        """Vent ``lines``, cables home, 5 s to settle (never raises)."""
        for n in lines:
            self.rig.command_line(n, False, True)
        for f in fingers:
            if f in self._axes:
                self._drive_move(f, 0.0)
            else:
                self.rig.set_cable_travel(f, self.rig.description.fingers[f].home_travel_m)
        self.rig.run_for(5.0)


def randomized_description(base: str | Path, seed: int) -> RigDescription:
    """``base`` with every characterized ``sim:`` value drawn away from nominal (fixed seed).

    Per line: volume 12..40 mL, inlet 2..5e-5 and exhaust 3..8e-5 m^3/s, a leak of time constant
    100..400 s; per finger: cable stiffness 3..8 kN/m, slack 0..3 mm, mu 0.4..0.9.
    """
    rng = np.random.default_rng(seed)
    data: dict[str, Any] = yaml.safe_load(Path(base).read_text(encoding='utf-8'))
    for chamber in data['sim']['pneumatics']['lines'].values():
        volume = float(rng.uniform(1.2e-5, 4.0e-5))
        chamber['volume_m3'] = volume
        chamber['inlet_conductance_m3_s'] = float(rng.uniform(2.0e-5, 5.0e-5))
        chamber['exhaust_conductance_m3_s'] = float(rng.uniform(3.0e-5, 8.0e-5))
        chamber['leak_conductance_m3_s'] = volume / float(rng.uniform(100.0, 400.0))
    data['sim']['fingers'] = {
        name: {'cable_stiffness_n_m': float(rng.uniform(3000.0, 8000.0)),
               'cable_slack_m': float(rng.uniform(0.0, 3.0e-3)),
               'friction_coefficient': float(rng.uniform(0.4, 0.9))}
        for name in data['fingers']}
    return parse_rig_description(data, f'<{base} randomized, seed {seed}>')


def finger_lines_description(base: str | Path, volume_scale: float, inlet_m3_s: float,
                             slack_m: float = 0.002, mu: float = 0.8) -> RigDescription:
    """``base`` with finger lines of ``volume_scale`` x 20 mL fed through ``inlet_m3_s``.

    Its fingers get cable slack ``slack_m`` and friction ``mu``. The nominal finger line
    (20 mL through 3e-5 m^3/s) fills with a time constant of 0.67 s.
    """
    data: dict[str, Any] = yaml.safe_load(Path(base).read_text(encoding='utf-8'))
    for finger in data['fingers'].values():
        chamber = data['sim']['pneumatics']['lines'][finger['line']]
        chamber['volume_m3'] = 2.0e-5 * volume_scale
        chamber['inlet_conductance_m3_s'] = inlet_m3_s
    data['sim']['fingers'] = {name: {'cable_slack_m': slack_m, 'friction_coefficient': mu}
                              for name in data['fingers']}
    return parse_rig_description(data, f'<{Path(base).name}: finger lines x{volume_scale:g} '
                                       f'volume, inlet {inlet_m3_s:g} m^3/s>')


def sim_truth(rig: RigDescription) -> dict[str, dict[str, float]]:
    """The sim's true values (defaults of the simulator where the section is silent).

    Per line the fill, exhaust and leak time constants (V / sum G); per finger the cable
    stiffness, slack and mu.
    """
    sim = rig.sim
    if sim is None:
        raise CharacterizeError(f'{rig.source} has no sim section: no truth to compare with')
    pn = sim.pneumatics
    out: dict[str, dict[str, float]] = {}
    for name, ch in pn.lines.items():
        g_in = ch.inlet_conductance_m3_s or pn.supply_conductance_m3_s
        g_ex = ch.exhaust_conductance_m3_s or pn.exhaust_conductance_m3_s
        g_l = ch.leak_conductance_m3_s
        out[name] = {'fill_tau_s': ch.volume_m3 / (g_in + g_l),
                     'exhaust_tau_s': ch.volume_m3 / (g_ex + g_l),
                     'leak_tau_s': ch.volume_m3 / g_l if g_l > 0 else math.inf}
    for name, spec in rig.fingers.items():
        f = sim.fingers.get(name)
        out[name] = {
            'cable_stiffness_n_m': (f.cable_stiffness_n_m if f and f.cable_stiffness_n_m
                                    else 5.0e3),
            'cable_slack_m': f.cable_slack_m if f and f.cable_slack_m is not None else 0.0,
            'mu': (f.friction_coefficient if f and f.friction_coefficient
                   else spec.jamming.friction_coefficient)}
    return out
