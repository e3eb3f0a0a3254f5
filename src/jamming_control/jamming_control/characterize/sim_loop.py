"""The mode manager's control loop over the pure simulated rig, in virtual time (tests, bench).

:class:`SimLoop` does for a behaviour and the fault monitor what the mode manager node does
(observe, monitor, step, execute) at ``rate_hz``, against :class:`jamming_sim.rig.rig.Rig`
instead of the driver nodes, and sees what the drivers would report, nothing more:

* a line's pressure: its chamber sensor's 10-bit ADC count (the valve board's transfer function,
  as :class:`~jamming_control.characterize.sim_port.SimRigPort`), plus optional Gaussian noise
  ``chamber_noise_pa`` before the quantization; a line without a sensor reads its regulator
  while its inlet is open (as ``mode_manager_topics``);
* the regulators' own readings (:meth:`SimLoop.regulator_readings`, line -> Pa);
* each valve state as commanded (the board reads back what it was told);
* a cable drive: TRAVEL moves at the command's speed to the target, TENSION pulls at that speed
  until the tension reaches the target (or the travel cap), Stop / Idle hold the travel; the
  tension is the sim finger's, the torque ``tension / torque_to_tension_n_per_nm``.

The stack's view of the rig (``stack``: the description, or a calibrated one) is what the
behaviours get; the sim keeps its own (true) description. Not thread-safe.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from jamming_sim.rig.rig import Rig

from jamming_control.devices.pressure_sensor import RatiometricSensor
from jamming_control.modes.behaviours import Behaviour, Fault, FaultMonitor, Outcome
from jamming_control.modes.observation import (
    CableMode,
    Command,
    FingerObservation,
    IdleCable,
    LineObservation,
    MoveCable,
    Observation,
    SetPressure,
    SetValve,
    StopCable,
    ValveState,
)

_RELAYS = {ValveState.PRESSURIZE: (True, False), ValveState.HOLD: (False, False),
           ValveState.VENT: (False, True)}


@dataclass
class _Drive:
    mode: CableMode | None = None
    target_travel_m: float = 0.0
    target_tension_n: float = 0.0
    speed_m_s: float = 0.0


class SimLoop:
    """Runs behaviours and the fault monitor on a pure :class:`Rig` (see the module docstring)."""

    def __init__(self, rig: Rig, rate_hz: float = 50.0, chamber_noise_pa: float = 0.0,
                 seed: int = 0) -> None:
        self.rig = rig
        self.period_s = 1.0 / rate_hz
        self._steps = max(1, round(self.period_s / rig.dt))
        desc = rig.description
        self.sensors = {n: RatiometricSensor(*spec.sensor.range_pa)
                        for n, spec in desc.lines.items() if spec.sensor is not None}
        self.valves = dict.fromkeys(desc.lines, ValveState.VENT)
        for name in desc.lines:
            rig.command_line(name, False, True)
        self.travel = {name: spec.home_travel_m for name, spec in desc.fingers.items()}
        self.drives = {name: _Drive() for name in desc.fingers}
        self._noise = chamber_noise_pa
        self._rng = np.random.default_rng(seed)

    @property
    def t_s(self) -> float:
        """Sim time, s."""
        return self.rig.time_s

    def _chamber(self, line: str) -> float:
        low, high = self.rig.description.lines[line].sensor.range_pa  # type: ignore[union-attr]
        p = self.rig.chamber_pressure(line)
        if self._noise > 0.0:
            p += float(self._rng.normal(0.0, self._noise))
        counts = min(1023, max(0, round(1023.0 * (0.1 + 0.8 * (p - low) / (high - low)))))
        return self.sensors[line].counts_to_pa(counts)

    def regulator_readings(self) -> dict[str, float]:
        """Each line's regulator reading (gauge Pa)."""
        desc = self.rig.description
        return {n: self.rig.regulator_reading(spec.regulator) for n, spec in desc.lines.items()}

    def observe(self) -> Observation:
        """What the mode manager would observe now."""
        desc = self.rig.description
        lines = {}
        for name, spec in desc.lines.items():
            valve = self.valves[name]
            if name in self.sensors:
                lines[name] = LineObservation(self._chamber(name), valve)
            else:
                fed = valve is ValveState.PRESSURIZE
                lines[name] = LineObservation(
                    self.rig.regulator_reading(spec.regulator) if fed else 0.0, valve, valid=fed)
        fingers = {}
        for name, finger in desc.fingers.items():
            tension = self.rig.finger_by_name[name].tension_n
            fingers[name] = FingerObservation(self.travel[name], tension,
                                              tension / finger.torque_to_tension_n_per_nm,
                                              received_t_s=self.t_s)
        return Observation(self.t_s, lines, fingers, discovered=('sim',))

    def execute(self, commands: Iterable[Command]) -> None:
        """Carry the commands out on the sim."""
        desc = self.rig.description
        for command in commands:
            if isinstance(command, SetPressure):
                self.rig.command_regulator(command.regulator, command.setpoint_pa)
            elif isinstance(command, SetValve):
                self.valves[command.line] = command.state
                self.rig.command_line(command.line, *_RELAYS[command.state])
            elif isinstance(command, MoveCable):
                self.drives[command.finger] = _Drive(command.mode, command.target_travel_m,
                                                     command.target_tension_n,
                                                     command.max_speed_m_s)
            elif isinstance(command, (StopCable, IdleCable)):
                self.drives[command.finger] = _Drive()
            else:  # pragma: no cover - every Command is handled above
                raise TypeError(f'unknown command {command!r} for {desc.name}')

    def advance(self) -> None:
        """One control period: the drives move, the sim steps."""
        for name, drive in self.drives.items():
            if drive.mode is None:
                continue
            step = drive.speed_m_s * self.period_s
            now = self.travel[name]
            if drive.mode is CableMode.TENSION and \
                    self.rig.finger_by_name[name].tension_n >= drive.target_tension_n:
                continue
            target = drive.target_travel_m
            self.travel[name] = now + max(-step, min(step, target - now))
            self.rig.set_cable_travel(name, self.travel[name])
        self.rig.step(self._steps)

    def run(self, behaviour: Behaviour, monitor: FaultMonitor | None = None,
            max_s: float = 60.0) -> tuple[Outcome | None, Fault | None, float]:
        """Step ``behaviour`` until it ends (or a fault, or ``max_s``); (outcome, fault, s)."""
        t0 = self.t_s
        holds: dict[str, float] = {}
        while self.t_s - t0 < max_s:
            obs = self.observe()
            if monitor is not None:
                fault = monitor.check(obs, holds, self.regulator_readings())
                if fault is not None:
                    self.execute(behaviour.abort(fault.reason).commands)
                    self.execute(fault.commands)
                    return behaviour.outcome, fault, self.t_s - t0
            step = behaviour.step(obs)
            holds = dict(step.holds)
            self.execute(step.commands)
            if step.outcome is not None:
                return step.outcome, None, self.t_s - t0
            self.advance()
        return None, None, self.t_s - t0

    def hold(self, monitor: FaultMonitor, holds: dict[str, float], seconds: float,
             until: str | None = None) -> tuple[Fault | None, float]:
        """Watch ``holds`` for ``seconds`` (or until a leak assessment reaches ``until``).

        Returns (the fault, or None; the time watched, s).
        """
        t0 = self.t_s
        while self.t_s - t0 < seconds - 1e-9:
            fault = monitor.check(self.observe(), holds, self.regulator_readings())
            if fault is not None:
                self.execute(fault.commands)
                return fault, self.t_s - t0
            if until is not None and any(a.level == until for a in monitor.leaks.values()):
                return None, self.t_s - t0
            self.advance()
        return None, self.t_s - t0

