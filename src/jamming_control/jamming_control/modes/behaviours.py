"""Step-wise behaviour sequencers, the interlocks and the fault monitor of the mode manager.

A sequencer is built from a goal (its constructor validates every goal value against the rig
description and raises before anything is sent) and then fed one :class:`Observation` per tick
through :meth:`Behaviour.step`. Each step returns a :class:`Step`: the commands to execute now
(in order), the phase, feedback, the lines that must hold their pressure from now on, and, once
the behaviour ended, its :class:`Outcome` (success, message, final mode). Time comes only from
``Observation.t_s`` (steady clock, s): no threads, no sleeping, no I/O, so a scripted sequence of
observations replays a run exactly.

Intended use by the node (about 50 Hz)::

    behaviour = PinchBehaviour(rig, ...)            # may raise LimitError / ConfigError
    result = machine.apply(Event.PINCH_REQUESTED, ctx)  # may be Rejected
    ...every tick:
    fault = monitor.check(obs, holds)                # FaultMonitor; holds = last step.holds
    step = behaviour.step(obs); execute(step.commands)
    if step.event is not None: machine.apply(step.event, ctx,
                                             final_mode=step.outcome and step.outcome.final_mode)

A command the node could not execute is reported with :meth:`Behaviour.notify_command_failed`;
the next step fails the behaviour with that reason and puts its lines on HOLD.

Interlocks: goal values are checked against the configured limits when a sequencer is built
(:class:`~jamming_control.errors.LimitError` / :class:`~jamming_control.errors.ConfigError`), and
every command again by :func:`check_command` (regulator range, safety limits, travel, tension and
speed limits, known names) before a step returns it; a refused command is never emitted, the
behaviour fails and puts its lines on HOLD instead.

Messages: timeouts name the measured value, e.g. ``vacuum on finger_left reached -41.2 kPa of
-85.0 kPa target within 5.0 s timeout``. Thread-safety: none; use one thread per object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from jamming_sim.errors import JammingSimError
from jamming_sim.rig_description import RigDescription

from jamming_control.errors import ConfigError, JammingControlError, LimitError
from jamming_control.modes.machine import Event, Mode
from jamming_control.modes.observation import (
    CableMode,
    Command,
    FingerObservation,
    IdleCable,
    LineObservation,
    Link,
    MoveCable,
    Observation,
    SetPressure,
    SetValve,
    StopCable,
    ValveState,
)

__all__ = [
    'Behaviour',
    'Fault',
    'FaultMonitor',
    'Feedback',
    'JamBehaviour',
    'Outcome',
    'PinchBehaviour',
    'ReleaseBehaviour',
    'ShapeLockBehaviour',
    'Step',
    'StiffnessBehaviour',
    'WrapBehaviour',
    'check_command',
    'estop_commands',
    'safe_state_commands',
]

_NO_HOLDS: Mapping[str, float] = MappingProxyType({})


@dataclass(frozen=True)
class Feedback:
    """Progress of a running behaviour: its phase, the time since it started (s), a note."""

    phase: str
    elapsed_s: float
    note: str = ''


@dataclass(frozen=True)
class Outcome:
    """How a behaviour ended.

    ``final_mode`` is the mode the rig was left in; ``contact`` is true when contact was
    detected on every grasping finger; ``values`` carries action-specific results (e.g.
    ``vacuum_pa``); ``holds`` maps the lines that must keep a gauge pressure (Pa) afterwards.
    """

    success: bool
    message: str
    final_mode: Mode
    contact: bool = False
    values: Mapping[str, float] = field(default_factory=lambda: _NO_HOLDS)
    holds: Mapping[str, float] = field(default_factory=lambda: _NO_HOLDS)


@dataclass(frozen=True)
class Step:
    """The result of one :meth:`Behaviour.step`.

    ``event`` is what to feed the mode machine now: PHASE_COMPLETE when the phase changed,
    BEHAVIOUR_SUCCEEDED / BEHAVIOUR_FAILED when the outcome arrived, else None. ``holds`` maps the
    lines the fault monitor must keep within the hold band from now on (gauge Pa).
    """

    commands: tuple[Command, ...]
    phase: str
    feedback: Feedback
    holds: Mapping[str, float]
    outcome: Outcome | None = None
    event: Event | None = None


# --------------------------------------------------------------------------------------------
# Interlocks and safe states


def check_command(rig: RigDescription, command: Command) -> None:
    """Refuse a command outside the rig's configured limits.

    :raises ConfigError: the command names an unconfigured regulator, line or finger.
    :raises LimitError: a value is not finite or outside its range/limit.
    """
    safety = rig.safety
    if isinstance(command, SetPressure):
        regulator = rig.regulators.get(command.regulator)
        if regulator is None:
            raise ConfigError(f'unknown regulator {command.regulator!r} '
                              f'(configured: {", ".join(rig.regulators)})')
        value = command.setpoint_pa
        lo = max(regulator.range_pa[0], safety.vacuum_limit_pa)
        hi = min(regulator.range_pa[1], safety.pressure_limit_pa)
        if not math.isfinite(value) or not lo <= value <= hi:
            raise LimitError(f'setpoint {_kpa(value)} for {command.regulator} is outside its '
                             f'allowed range {_kpa(lo)} .. {_kpa(hi)}')
    elif isinstance(command, SetValve):
        if command.line not in rig.lines:
            known = ', '.join(rig.lines)
            raise ConfigError(f'unknown line {command.line!r} (configured: {known})')
        if command.state is ValveState.UNKNOWN:
            raise LimitError(f'valve state UNKNOWN cannot be commanded on {command.line}')
    else:
        spec = rig.fingers.get(command.finger)
        if spec is None:
            raise ConfigError(f'unknown finger {command.finger!r} '
                              f'(configured: {", ".join(rig.fingers)})')
        if isinstance(command, MoveCable):
            lo, hi = spec.travel_limits_m
            travel = command.target_travel_m
            if not math.isfinite(travel) or not lo <= travel <= hi:
                raise LimitError(f'cable travel {travel * 1000.0:.1f} mm for finger '
                                 f'{command.finger} is outside its limits {lo * 1000.0:.1f} .. '
                                 f'{hi * 1000.0:.1f} mm')
            tension = command.target_tension_n
            if not math.isfinite(tension) or not 0.0 <= tension <= spec.max_tension_n:
                raise LimitError(f'cable tension {tension:.1f} N for finger {command.finger} is '
                                 f'outside 0 .. {spec.max_tension_n:.1f} N')
            top = min(spec.max_speed_m_s, safety.max_cable_speed_m_s)
            speed = command.max_speed_m_s
            if not math.isfinite(speed) or not 0.0 < speed <= top:
                raise LimitError(f'cable speed {speed * 1000.0:.1f} mm/s for finger '
                                 f'{command.finger} is outside (0, {top * 1000.0:.1f}] mm/s')


def safe_state_commands(rig: RigDescription) -> tuple[Command, ...]:
    """Return the commands that take the rig to its configured safe state after a fault.

    Cables stop at once (holding their travel), every line goes to its ``safe_state``, and every
    regulator none of whose lines is safe in PRESSURIZE goes to 0 Pa.
    """
    commands: list[Command] = [StopCable(name) for name in rig.fingers]
    commands += [SetValve(name, spec.safe_state) for name, spec in rig.lines.items()]
    for regulator in rig.regulators:
        states = [rig.lines[line].safe_state for line in rig.lines_of_regulator(regulator)]
        if ValveState.PRESSURIZE not in states:
            commands.append(SetPressure(regulator, 0.0))
    return tuple(commands)


def estop_commands(rig: RigDescription) -> tuple[Command, ...]:
    """Return the emergency-stop commands: drives idle, lines safe, every regulator at 0 Pa."""
    commands: list[Command] = [IdleCable(name) for name in rig.fingers]
    commands += [SetValve(name, spec.safe_state) for name, spec in rig.lines.items()]
    commands += [SetPressure(name, 0.0) for name in rig.regulators]
    return tuple(commands)


# --------------------------------------------------------------------------------------------
# Fault monitor


@dataclass(frozen=True)
class Fault:
    """A detected fault: its cause for the user and the safe-state commands to execute."""

    reason: str
    commands: tuple[Command, ...]


class FaultMonitor:
    """Watches observations for driver errors, limit violations and held lines drifting.

    Driver errors (a device in ``Link.FAULT``) fault at once; a pressure beyond a safety limit by
    more than ``pressure_fault_margin_pa``, a cable tension above ``max_tension_n +
    tension_fault_margin_n``, and a held line outside ``hold_band_pa`` of its target fault once
    they persisted ``watchdog.fault_debounce_s``. Disconnections are not faults here: the node
    feeds them to the machine as DRIVER_DISCONNECTED.
    """

    def __init__(self, rig: RigDescription) -> None:
        self._rig = rig
        self._since: dict[str, float] = {}

    def check(self, obs: Observation, holds: Mapping[str, float] = _NO_HOLDS) -> Fault | None:
        """Return the first fault found in ``obs`` (``holds``: line -> gauge Pa), or None."""
        rig = self._rig
        immediate: list[str] = []
        if obs.valve_board is Link.FAULT:
            immediate.append(_with_detail('driver error on valve_board', obs.valve_board_detail))
        for name, spec in rig.lines.items():
            line = obs.lines.get(name)
            if line is not None and line.link is Link.FAULT:
                immediate.append(_with_detail(f'driver error on {spec.regulator} (line {name})',
                                              line.detail))
        for name in rig.fingers:
            finger = obs.fingers.get(name)
            if finger is not None and finger.link is Link.FAULT:
                immediate.append(_with_detail(f'driver error on finger {name} drive',
                                              finger.detail))
        if immediate:
            return Fault('; '.join(dict.fromkeys(immediate)), safe_state_commands(rig))

        found: dict[str, str] = {}
        safety = rig.safety
        for name in rig.lines:
            line = obs.lines.get(name)
            reading = None if line is None else line.reading
            if reading is None:
                continue
            if reading < safety.vacuum_limit_pa - safety.pressure_fault_margin_pa:
                found[f'limit:{name}'] = (f'{name} at {_kpa(reading)} is beyond the vacuum limit '
                                          f'{_kpa(safety.vacuum_limit_pa)}')
            elif reading > safety.pressure_limit_pa + safety.pressure_fault_margin_pa:
                found[f'limit:{name}'] = (f'{name} at {_kpa(reading)} is above the pressure '
                                          f'limit {_kpa(safety.pressure_limit_pa)}')
            target = holds.get(name)
            if target is not None and abs(reading - target) > rig.behaviour.hold_band_pa:
                word = 'vacuum' if target < 0.0 else 'pressure'
                found[f'hold:{name}'] = (
                    f'{word} on {name} drifted to {_kpa(reading)}, outside the '
                    f'{rig.behaviour.hold_band_pa / 1000.0:.1f} kPa hold band around '
                    f'{_kpa(target)}: check the line for a leak')
        for name, finger_spec in rig.fingers.items():
            finger = obs.fingers.get(name)
            limit = finger_spec.max_tension_n + safety.tension_fault_margin_n
            if finger is not None and finger.tension_n > limit:
                found[f'tension:{name}'] = (f'finger {name} cable tension '
                                            f'{finger.tension_n:.1f} N is over its {limit:.1f} N '
                                            'fault limit')
        for key in list(self._since):
            if key not in found:
                del self._since[key]
        due = []
        for key, reason in found.items():
            since = self._since.setdefault(key, obs.t_s)
            if obs.t_s - since >= rig.watchdog.fault_debounce_s:
                due.append(reason)
        if due:
            return Fault('; '.join(due), safe_state_commands(rig))
        return None


# --------------------------------------------------------------------------------------------
# Sequencer base


_Script = Generator[None, None, Outcome]


class Behaviour:
    """Base of the sequencers: timing, command checking, cancel and abort.

    Subclasses implement :meth:`_script`, a generator that emits commands with :meth:`_emit`,
    sets the phase with :meth:`_enter`, yields to wait for the next observation (read from
    ``self.obs``) and returns the :class:`Outcome`.
    """

    name = 'behaviour'

    def __init__(self, rig: RigDescription, lines: Sequence[str], fingers: Sequence[str]) -> None:
        self.rig = rig
        self._lines = tuple(lines)
        self._fingers = tuple(fingers)
        self._phase = 'start'
        self._t0: float | None = None
        self._phase_t0 = 0.0
        self._last_t: float | None = None
        self._obs: Observation | None = None
        self._pending: list[Command] = []
        self._holds: Mapping[str, float] = _NO_HOLDS
        self._outcome: Outcome | None = None
        self._script_gen: _Script | None = None
        self._failed_command: str | None = None

    # -- public ------------------------------------------------------------------------------

    @property
    def phase(self) -> str:
        """Return the present phase name (``'start'`` before the first step)."""
        return self._phase

    @property
    def outcome(self) -> Outcome | None:
        """Return the outcome once the behaviour ended, else None."""
        return self._outcome

    @property
    def obs(self) -> Observation:
        """Return the observation of the present step (valid inside a step)."""
        if self._obs is None:
            raise RuntimeError('no observation yet: call step() first')
        return self._obs

    def step(self, obs: Observation) -> Step:
        """Advance with the observation ``obs``; return the commands to execute now.

        After the outcome every call returns it again with no commands. A command that the
        interlock (:func:`check_command`) refuses is not emitted: the behaviour fails at once
        ("interlock refused a command: ...") and the step carries its hold commands instead.

        :raises LimitError: ``obs.t_s`` is not finite or earlier than the previous step's.
        """
        self._accept_time(obs)
        self._obs = obs
        if self._outcome is not None:
            return self._make_step((), self._phase)
        before = self._phase
        if self._script_gen is None:
            self._t0 = obs.t_s
            self._phase_t0 = obs.t_s
            self._script_gen = self._script()
        if self._failed_command is not None:
            self._script_gen.close()
            self._pending.clear()
            self._hold_all()
            self._outcome = self._failure(self._failed_command)
        else:
            try:
                next(self._script_gen)
            except StopIteration as stop:
                self._outcome = stop.value
        commands = tuple(self._pending)
        self._pending.clear()
        try:
            for command in commands:
                check_command(self.rig, command)
        except (LimitError, ConfigError) as exc:
            self._script_gen.close()
            self._hold_all()
            commands = tuple(self._pending)
            self._pending.clear()
            self._outcome = self._failure(f'interlock refused a command: {exc}')
        if self._outcome is not None:
            self._holds = self._outcome.holds
        return self._make_step(commands, before, ended_now=self._outcome is not None)

    def cancel(self, obs: Observation) -> Step:
        """Stop motion at once and leave the hold state: cables stopped, own valves on HOLD.

        The step carries no event: the node has applied CANCEL to the machine already.
        """
        self._accept_time(obs)
        self._obs = obs
        if self._outcome is not None:
            return self._make_step((), self._phase)
        if self._script_gen is not None:
            self._script_gen.close()
        if self._t0 is None:
            self._t0 = obs.t_s
        self._pending.clear()
        self._hold_all()
        stopped = ', '.join(self._fingers) or 'none'
        held = ', '.join(self._lines) or 'none'
        self._outcome = Outcome(
            False,
            f"{self.name} cancelled during phase '{self._phase}': cables stopped ({stopped}), "
            f'valves on HOLD ({held}); mode HOLD',
            Mode.HOLD,
            values=self._values(),
        )
        self._holds = _NO_HOLDS
        commands = tuple(self._pending)
        self._pending.clear()
        return self._make_step(commands, self._phase)

    def abort(self, reason: str, final_mode: Mode = Mode.FAULT) -> Step:
        """End at once without touching the valves (a fault or a preempting Release).

        Returns the cable stops of the fingers this behaviour moves and a failed outcome; the
        step carries no event (the node applied FAULT, ESTOP or RELEASE_REQUESTED already).
        """
        if self._outcome is not None:
            return self._make_step((), self._phase)
        if self._script_gen is not None:
            self._script_gen.close()
        self._pending.clear()
        commands = tuple(StopCable(f) for f in self._fingers)
        self._outcome = Outcome(False, f"{self.name} aborted during phase '{self._phase}': "
                                f'{reason}', final_mode, values=self._values())
        self._holds = _NO_HOLDS
        return self._make_step(commands, self._phase)

    def notify_command_failed(self, command: Command, message: str) -> None:
        """Report that ``command`` could not be executed; the next step fails the behaviour."""
        if self._failed_command is None:
            self._failed_command = f'{_describe(command)} failed: {message}'

    # -- for subclasses ----------------------------------------------------------------------

    def _script(self) -> _Script:
        raise NotImplementedError

    def _values(self) -> Mapping[str, float]:
        return _NO_HOLDS

    def _emit(self, *commands: Command) -> None:
        self._pending.extend(commands)

    def _enter(self, phase: str) -> None:
        self._phase = phase
        self._phase_t0 = self.obs.t_s

    @property
    def _elapsed(self) -> float:
        assert self._t0 is not None
        return self.obs.t_s - self._t0

    @property
    def _phase_elapsed(self) -> float:
        return self.obs.t_s - self._phase_t0

    def _set_holds(self, holds: Mapping[str, float]) -> None:
        self._holds = MappingProxyType(dict(holds))

    def _hold_all(self) -> None:
        self._emit(*(StopCable(f) for f in self._fingers))
        self._emit(*(SetValve(line, ValveState.HOLD) for line in self._lines))

    def _failure(self, message: str, *, hold: bool = False) -> Outcome:
        """Return a failed outcome (final mode HOLD); with ``hold`` also emit the hold commands."""
        if hold:
            self._hold_all()
        self._holds = _NO_HOLDS
        return Outcome(False, message, Mode.HOLD, values=self._values())

    def _reading(self, line: str) -> float | None:
        observed: LineObservation | None = self.obs.lines.get(line)
        return None if observed is None else observed.reading

    def _finger(self, name: str) -> FingerObservation | None:
        return self.obs.fingers.get(name)

    def _pump(self, lines: Sequence[str], target_pa: float) -> None:
        """Drive ``lines`` to ``target_pa``: isolate, set the regulators, open the inlets."""
        regulators = dict.fromkeys(self.rig.lines[line].regulator for line in lines)
        for regulator in regulators:
            self._isolate(regulator, lines)
            self._emit(SetPressure(regulator, target_pa))
        self._emit(*(SetValve(line, ValveState.PRESSURIZE) for line in lines))

    def _vent(self, lines: Sequence[str]) -> None:
        self._emit(*(SetValve(line, ValveState.VENT) for line in lines))

    def _isolate(self, regulator: str, keep: Sequence[str]) -> None:
        """HOLD the other lines of ``regulator`` that follow it, before its setpoint changes."""
        for other in self.rig.lines_of_regulator(regulator):
            observed = self.obs.lines.get(other)
            if other not in keep and observed is not None \
                    and observed.valve is ValveState.PRESSURIZE:
                self._emit(SetValve(other, ValveState.HOLD))

    def _reached(self, lines: Sequence[str], target_pa: float, tolerance_pa: float) -> bool:
        for line in lines:
            reading = self._reading(line)
            if reading is None or abs(reading - target_pa) > tolerance_pa:
                return False
        return True

    def _vented(self, lines: Sequence[str]) -> bool:
        return self._reached(lines, 0.0, self.rig.behaviour.vent_threshold_pa)

    def _pressure_timeout(
        self, lines: Sequence[str], target_pa: float, tolerance_pa: float, timeout_s: float
    ) -> str:
        parts = []
        for line in lines:
            reading = self._reading(line)
            if reading is not None and abs(reading - target_pa) <= tolerance_pa:
                continue
            word = 'vacuum' if target_pa < 0.0 else 'pressure'
            shown = 'no reading' if reading is None else _kpa(reading)
            parts.append(f'{word} on {line} reached {shown} of {_kpa(target_pa)} target within '
                         f'{timeout_s:.1f} s timeout')
        hint = ('check the envelope and tubing for leaks' if target_pa < 0.0 else
                'check the regulator supply and the line')
        return '; '.join(parts) + f' ({hint})'

    def _vent_timeout(self, lines: Sequence[str], timeout_s: float) -> str:
        threshold = self.rig.behaviour.vent_threshold_pa
        parts = []
        for line in lines:
            reading = self._reading(line)
            if reading is not None and abs(reading) <= threshold:
                continue
            shown = 'no reading' if reading is None else _kpa(reading)
            parts.append(f'{line} still at {shown} after the {timeout_s:.1f} s timeout (vented '
                         f'means within {threshold / 1000.0:.1f} kPa of ambient)')
        return '; '.join(parts) + ' (check the exhaust valve)'

    # -- internals ---------------------------------------------------------------------------

    def _accept_time(self, obs: Observation) -> None:
        if not math.isfinite(obs.t_s):
            raise LimitError(f'observation time {obs.t_s} is not finite')
        if self._last_t is not None and obs.t_s < self._last_t:
            raise LimitError(f'observation time {obs.t_s:.3f} s is before the previous '
                             f'{self._last_t:.3f} s: feed a steady clock')
        self._last_t = obs.t_s

    def _make_step(
        self, commands: tuple[Command, ...], phase_before: str, *, ended_now: bool = False
    ) -> Step:
        elapsed = 0.0 if self._t0 is None or self._obs is None else self._obs.t_s - self._t0
        event: Event | None = None
        if ended_now and self._outcome is not None:
            event = (Event.BEHAVIOUR_SUCCEEDED if self._outcome.success
                     else Event.BEHAVIOUR_FAILED)
        elif self._outcome is None and phase_before not in (self._phase, 'start'):
            event = Event.PHASE_COMPLETE
        return Step(commands, self._phase, Feedback(self._phase, elapsed), self._holds,
                    self._outcome, event)


# --------------------------------------------------------------------------------------------
# Goal validation helpers


def _select_fingers(rig: RigDescription, fingers: Sequence[str]) -> tuple[str, ...]:
    if not fingers:
        return tuple(rig.fingers)
    for name in fingers:
        if name not in rig.fingers:
            raise ConfigError(f'unknown finger {name!r} (configured: {", ".join(rig.fingers)})')
    if len(set(fingers)) != len(fingers):
        raise ConfigError(f'fingers named twice: {", ".join(fingers)}')
    return tuple(fingers)


def _or_default(value: float, default: float, name: str) -> float:
    if not math.isfinite(value):
        raise LimitError(f'{name} {value} is not finite')
    return default if value == 0.0 else value


def _positive(value: float, name: str, unit: str = 's') -> float:
    if not value > 0.0:
        raise LimitError(f'{name} must be positive, got {value:g} {unit}')
    return value


def _vacuum_for_lines(rig: RigDescription, lines: Sequence[str], value: float, name: str) -> float:
    if not value < 0.0:
        raise LimitError(f'{name} must be a vacuum (negative gauge Pa), got {_kpa(value)}')
    for line in lines:
        regulator = rig.regulator_of(line)
        lo = max(regulator.range_pa[0], rig.safety.vacuum_limit_pa)
        if value < lo:
            raise LimitError(f'{name} {_kpa(value)} for {line} is beyond its limit {_kpa(lo)}')
    return value


# --------------------------------------------------------------------------------------------
# Jam / unjam


class JamBehaviour(Behaviour):
    """Jam (pump down) or unjam (vent) fingers' jamming lines and wait until reached.

    Phases: ``pump_down`` (or ``vent``). Success leaves JAMMED with the lines held at the target
    (or SOFT). Failure (timeout) puts the lines on HOLD and leaves HOLD.
    """

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str] = (),
        *,
        unjam: bool = False,
        vacuum_pa: float = 0.0,
        tolerance_pa: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        names = _select_fingers(rig, fingers)
        lines = [rig.fingers[f].line for f in names]
        super().__init__(rig, lines, ())
        defaults = rig.behaviour
        self.name = 'unjam' if unjam else 'jam'
        self.unjam = unjam
        self.finger_names = names
        self.vacuum_pa = 0.0 if unjam else _vacuum_for_lines(
            rig, lines, _or_default(vacuum_pa, defaults.jam_vacuum_pa, 'vacuum_pa'), 'vacuum_pa')
        self.tolerance_pa = _positive(
            _or_default(tolerance_pa, defaults.jam_tolerance_pa, 'tolerance_pa'),
            'tolerance_pa', 'Pa')
        default_timeout = defaults.vent_timeout_s if unjam else defaults.jam_timeout_s
        self.timeout_s = _positive(_or_default(timeout_s, default_timeout, 'timeout_s'),
                                   'timeout_s')

    def _script(self) -> _Script:
        lines = self._lines
        if self.unjam or abs(self.vacuum_pa) <= self.rig.behaviour.vent_threshold_pa:
            self._enter('vent')
            self._vent(lines)
            while not self._vented(lines):
                if self._elapsed >= self.timeout_s:
                    return self._failure(self._vent_timeout(lines, self.timeout_s), hold=True)
                yield
            return Outcome(True, f'vented {", ".join(lines)}', Mode.SOFT, values=self._values())
        self._enter('pump_down')
        self._pump(lines, self.vacuum_pa)
        while not self._reached(lines, self.vacuum_pa, self.tolerance_pa):
            if self._elapsed >= self.timeout_s:
                return self._failure(self._pressure_timeout(
                    lines, self.vacuum_pa, self.tolerance_pa, self.timeout_s), hold=True)
            yield
        holds = dict.fromkeys(lines, self.vacuum_pa)
        return Outcome(True, f'jammed {", ".join(lines)} at {_kpa(self.vacuum_pa)} in '
                       f'{self._elapsed:.2f} s', Mode.JAMMED, values=self._values(),
                       holds=MappingProxyType(holds))

    def _values(self) -> Mapping[str, float]:
        if self._obs is None:
            return _NO_HOLDS
        readings = [self._reading(line) for line in self._lines]
        known = [r for r in readings if r is not None]
        # The least evacuated line is the one that limits the stiffness.
        return MappingProxyType({'vacuum_pa': max(known)} if known else {})


class StiffnessBehaviour(JamBehaviour):
    """Set fingers' bending stiffness by the vacuum a model chooses, then jam to it.

    ``vacuum_for_stiffness(E I in N m^2) -> gauge Pa`` is injected (e.g. from the jamming model);
    it raises ``ValueError``/``JammingSimError`` for an unreachable request. ``reachable_nm2``
    (min, max), when given, is checked first and reported. The constructor raises
    :class:`LimitError` saying the request is outside the reachable range; nothing is sent then.
    """

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str],
        bending_stiffness_nm2: float,
        vacuum_for_stiffness: Callable[[float], float],
        *,
        reachable_nm2: tuple[float, float] | None = None,
        tolerance_pa: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        self.bending_stiffness_nm2 = bending_stiffness_nm2
        self.reachable_nm2 = reachable_nm2
        if not math.isfinite(bending_stiffness_nm2) or bending_stiffness_nm2 <= 0.0:
            raise LimitError(f'bending stiffness must be positive and finite, got '
                             f'{bending_stiffness_nm2:g} N m^2')
        span = ''
        if reachable_nm2 is not None:
            span = f' {reachable_nm2[0]:.4g} .. {reachable_nm2[1]:.4g} N m^2'
            if not reachable_nm2[0] <= bending_stiffness_nm2 <= reachable_nm2[1]:
                raise LimitError(f'bending stiffness {bending_stiffness_nm2:.4g} N m^2 is outside '
                                 f'the reachable range{span}: choose a value inside it')
        try:
            vacuum = float(vacuum_for_stiffness(bending_stiffness_nm2))
        except (ValueError, ArithmeticError, JammingSimError) as exc:
            if isinstance(exc, JammingControlError):
                raise
            raise LimitError(f'bending stiffness {bending_stiffness_nm2:.4g} N m^2 is outside the '
                             f'reachable range{span}: {exc}') from exc
        if not math.isfinite(vacuum) or vacuum > 0.0:
            raise LimitError(f'the stiffness model chose {vacuum:g} Pa for '
                             f'{bending_stiffness_nm2:.4g} N m^2: not a vacuum')
        defaults = rig.behaviour
        timeout = _or_default(timeout_s, defaults.stiffness_timeout_s, 'timeout_s')
        if abs(vacuum) <= defaults.vent_threshold_pa:
            super().__init__(rig, fingers, unjam=True, tolerance_pa=tolerance_pa,
                             timeout_s=timeout)
        else:
            names = _select_fingers(rig, fingers)
            lines = [rig.fingers[f].line for f in names]
            try:
                _vacuum_for_lines(rig, lines, vacuum, 'the vacuum the model chose')
            except LimitError as exc:
                raise LimitError(f'bending stiffness {bending_stiffness_nm2:.4g} N m^2 is outside '
                                 f'the reachable range{span}: {exc}') from exc
            super().__init__(rig, fingers, vacuum_pa=vacuum, tolerance_pa=tolerance_pa,
                             timeout_s=timeout)
        self.name = 'stiffness'
        self.vacuum_pa = vacuum

    def _values(self) -> Mapping[str, float]:
        values = dict(super()._values())
        values['chosen_vacuum_pa'] = self.vacuum_pa
        values['predicted_bending_stiffness_nm2'] = self.bending_stiffness_nm2
        if self.reachable_nm2 is not None:
            values['min_reachable_nm2'], values['max_reachable_nm2'] = self.reachable_nm2
        return MappingProxyType(values)


# --------------------------------------------------------------------------------------------
# Shape lock


class ShapeLockBehaviour(Behaviour):
    """Shape lock: pressurize the actuator, settle, jam its structure, vent the actuator.

    Phases: ``pressurize``, ``settle``, ``jam``, ``vent_actuator`` (lock) or ``release``
    (unlock). Success leaves LOCKED with the jamming line held (or SOFT). ``timeout_s`` applies to
    each phase.
    """

    def __init__(
        self,
        rig: RigDescription,
        *,
        unlock: bool = False,
        actuator_pressure_pa: float = 0.0,
        vacuum_pa: float = 0.0,
        settle_time_s: float = 0.0,
        tolerance_pa: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        lock = rig.shape_lock
        super().__init__(rig, (lock.pressure_line, lock.jamming_line), ())
        defaults = rig.behaviour
        self.name = 'shape_unlock' if unlock else 'shape_lock'
        self.unlock = unlock
        self.actuator_line = lock.pressure_line
        self.jamming_line = lock.jamming_line
        pressure = _or_default(actuator_pressure_pa, defaults.lock_actuator_pressure_pa,
                               'actuator_pressure_pa')
        regulator = rig.regulator_of(lock.pressure_line)
        top = min(regulator.range_pa[1], rig.safety.pressure_limit_pa)
        if not 0.0 < pressure <= top:
            raise LimitError(f'actuator_pressure_pa {_kpa(pressure)} is outside 0 .. {_kpa(top)}')
        self.actuator_pressure_pa = pressure
        self.vacuum_pa = _vacuum_for_lines(
            rig, (lock.jamming_line,),
            _or_default(vacuum_pa, defaults.lock_vacuum_pa, 'vacuum_pa'), 'vacuum_pa')
        threshold = defaults.jammed_threshold_pa
        if not unlock and self.vacuum_pa > threshold:
            raise LimitError(f'vacuum_pa {_kpa(self.vacuum_pa)} does not jam the structure '
                             f'(jammed means at most {_kpa(threshold)}): a shape lock needs a '
                             'vacuum that jams')
        settle = _or_default(settle_time_s, defaults.lock_settle_time_s, 'settle_time_s')
        if settle < 0.0:
            raise LimitError(f'settle_time_s must not be negative, got {settle:g} s')
        self.settle_time_s = settle
        self.tolerance_pa = _positive(
            _or_default(tolerance_pa, defaults.lock_tolerance_pa, 'tolerance_pa'),
            'tolerance_pa', 'Pa')
        self.timeout_s = _positive(_or_default(timeout_s, defaults.lock_timeout_s, 'timeout_s'),
                                   'timeout_s')

    def _script(self) -> _Script:
        act, jam = self.actuator_line, self.jamming_line
        if self.unlock:
            self._enter('release')
            self._vent((jam, act))
            while not self._vented((jam, act)):
                if self._phase_elapsed >= self.timeout_s:
                    return self._failure(self._vent_timeout((jam, act), self.timeout_s),
                                         hold=True)
                yield
            return Outcome(True, f'shape unlocked: {jam} and {act} vented', Mode.SOFT,
                           values=self._values())
        self._enter('pressurize')
        self._vent((jam,))
        self._pump((act,), self.actuator_pressure_pa)
        while not self._reached((act,), self.actuator_pressure_pa, self.tolerance_pa):
            if self._phase_elapsed >= self.timeout_s:
                return self._failure(self._pressure_timeout(
                    (act,), self.actuator_pressure_pa, self.tolerance_pa, self.timeout_s),
                    hold=True)
            yield
        self._enter('settle')
        while self._phase_elapsed < self.settle_time_s:
            yield
        self._enter('jam')
        self._pump((jam,), self.vacuum_pa)
        while not self._reached((jam,), self.vacuum_pa, self.tolerance_pa):
            if self._phase_elapsed >= self.timeout_s:
                return self._failure(self._pressure_timeout(
                    (jam,), self.vacuum_pa, self.tolerance_pa, self.timeout_s), hold=True)
            yield
        self._enter('vent_actuator')
        self._set_holds({jam: self.vacuum_pa})
        self._vent((act,))
        while not self._vented((act,)):
            if self._phase_elapsed >= self.timeout_s:
                return self._failure(self._vent_timeout((act,), self.timeout_s), hold=True)
            yield
        return Outcome(True, f'shape locked: {jam} at {_kpa(self.vacuum_pa)}, {act} vented',
                       Mode.LOCKED, values=self._values(),
                       holds=MappingProxyType({jam: self.vacuum_pa}))

    def _values(self) -> Mapping[str, float]:
        if self._obs is None:
            return _NO_HOLDS
        values = {}
        act = self._reading(self.actuator_line)
        jam = self._reading(self.jamming_line)
        if act is not None:
            values['actuator_pressure_pa'] = act
        if jam is not None:
            values['vacuum_pa'] = jam
        return MappingProxyType(values)


# --------------------------------------------------------------------------------------------
# Grasps


class _CableWatch:
    """Contact detection of one finger while its cable is tensioned.

    The drive's tension and torque are estimated from motor current, which also carries the
    torque that accelerates the rotor: the first samples of a move can read tens of newtons
    with the cable slack. Until the cable has moved ``confirm_travel_m``
    (``behaviour.tension_confirm_travel_m``) since the watch began, a tension at the target or
    a torque rise therefore counts only once it has lasted ``confirm_s``
    (``behaviour.tension_confirm_time_s``) without a break; once the cable has moved that far
    the rotor is at speed and a reading counts at once.
    """

    def __init__(self, t_s: float, finger: FingerObservation, confirm_s: float,
                 confirm_travel_m: float = 0.0) -> None:
        self.baseline_torque_nm = finger.torque_nm
        self.start_travel_m = finger.travel_m
        self.progress_t_s = t_s
        self.progress_travel_m = finger.travel_m
        self.confirm_s = confirm_s
        self.confirm_travel_m = confirm_travel_m
        self.done = False
        self.contact = False
        self.cause = ''
        self.moved = False
        self._since: dict[str, float] = {}

    def lasting(self, what: str, now: bool, t_s: float, travel_m: float) -> bool:
        """Whether condition ``what`` counts (``now``: it holds in the sample at ``t_s``).

        It counts at once when the cable (now at ``travel_m``) has moved ``confirm_travel_m``
        since the watch began, else once it has held since ``confirm_s`` ago.
        """
        if not now:
            self._since.pop(what, None)
            return False
        since = self._since.setdefault(what, t_s)
        if self.confirm_travel_m > 0.0 and (
                travel_m - self.start_travel_m >= self.confirm_travel_m):
            return True
        return t_s - since >= self.confirm_s - 1e-9  # sample times are floats: 1.2 - 1.1 < 0.1

    def update(
        self,
        t_s: float,
        finger: FingerObservation,
        rise_nm: float,
        stall_travel_m: float,
        stall_time_s: float,
    ) -> str | None:
        """Return the contact cause if contact shows now, else None."""
        if finger.contact:
            return 'drive reported contact'
        rise = finger.torque_nm - self.baseline_torque_nm
        if self.lasting('rise', rise >= rise_nm, t_s, finger.travel_m):
            return f'motor torque rose {rise * 1000.0:.1f} mN m'
        if finger.travel_m - self.progress_travel_m >= stall_travel_m:
            self.progress_t_s = t_s
            self.progress_travel_m = finger.travel_m
            self.moved = True
        elif t_s - self.progress_t_s >= stall_time_s * (1.0 if self.moved else 3.0):
            # Before the cable first moves the drive may still be arming (a heartbeat or
            # two): only a longer standstill then counts as a stall.
            return f'cable stalled at {finger.travel_m * 1000.0:.1f} mm'
        return None


class _GraspBehaviour(Behaviour):
    """Shared parts of pinch and wrap: goal defaults and the tensioning loop."""

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str],
        *,
        target_tension_n: float,
        default_tension_n: float,
        max_travel_m: float,
        timeout_s: float,
    ) -> None:
        names = _select_fingers(rig, fingers)
        super().__init__(rig, [rig.fingers[f].line for f in names], names)
        defaults = rig.behaviour
        self.finger_names = names
        tension = _or_default(target_tension_n, default_tension_n, 'target_tension_n')
        travel = _or_default(max_travel_m, defaults.grasp_max_travel_m, 'max_travel_m')
        for name in names:
            spec = rig.fingers[name]
            if not 0.0 < tension <= spec.max_tension_n:
                raise LimitError(f'target_tension_n {tension:.1f} N for finger {name} is '
                                 f'outside (0, {spec.max_tension_n:.1f}] N')
            room = spec.travel_limits_m[1] - spec.home_travel_m
            if not 0.0 < travel <= room:
                raise LimitError(f'max_travel_m {travel * 1000.0:.1f} mm for finger {name} is '
                                 f'outside (0, {room * 1000.0:.1f}] mm from home')
        self.target_tension_n = tension
        self.max_travel_m = travel
        self.speed_m_s = defaults.grasp_speed_m_s
        self.timeout_s = _positive(_or_default(timeout_s, defaults.grasp_timeout_s, 'timeout_s'),
                                   'timeout_s')
        self._watch: dict[str, _CableWatch] = {}

    def _timeout_message(self, phase: str) -> str | None:
        if self._elapsed < self.timeout_s:
            return None
        return f'{self.name} timed out after {self.timeout_s:.1f} s in phase {phase!r}'

    def _tension(self, holds: Mapping[str, float]) -> Generator[None, None, str | None]:
        """Tension every finger until contact or target tension; None on success, else why."""
        self._enter('tension')
        self._set_holds(holds)
        defaults = self.rig.behaviour
        for name in self.finger_names:
            finger = self._finger(name)
            if finger is None:
                return f'no reading from finger {name} drive'
            self._watch[name] = _CableWatch(self.obs.t_s, finger,
                                            defaults.tension_confirm_time_s,
                                            defaults.tension_confirm_travel_m)
            cap = self.rig.fingers[name].home_travel_m + self.max_travel_m
            self._emit(MoveCable(name, CableMode.TENSION, cap, self.target_tension_n,
                                 self.speed_m_s))
        while True:
            yield
            for name in self.finger_names:
                watch = self._watch[name]
                finger = self._finger(name)
                if watch.done or finger is None:
                    continue
                at_target = (finger.tension_n
                             >= self.target_tension_n - defaults.tension_tolerance_n)
                if watch.lasting('target', at_target, self.obs.t_s, finger.travel_m):
                    watch.done = True
                    watch.cause = f'target tension {self.target_tension_n:.1f} N reached'
                    watch.contact = finger.contact
                    continue
                cause = watch.update(self.obs.t_s, finger, defaults.contact_torque_rise_nm,
                                     defaults.contact_stall_travel_m,
                                     defaults.contact_stall_time_s)
                if cause is not None:
                    watch.done = watch.contact = True
                    watch.cause = cause
                    self._emit(StopCable(name))
                    continue
                home = self.rig.fingers[name].home_travel_m
                if finger.travel_m - home >= self.max_travel_m:
                    return (f'finger {name} pulled {self.max_travel_m * 1000.0:.1f} mm of cable '
                            f'(the maximum travel) at {finger.tension_n:.1f} N without contact; '
                            'check the object position')
            if all(w.done for w in self._watch.values()):
                return None
            if self._elapsed >= self.timeout_s:
                parts = []
                for name in self.finger_names:
                    finger = self._finger(name)
                    if self._watch[name].done or finger is None:
                        continue
                    parts.append(f'cable tension on {name} reached {finger.tension_n:.1f} N of '
                                 f'{self.target_tension_n:.1f} N target within '
                                 f'{self.timeout_s:.1f} s timeout, no contact detected')
                return '; '.join(parts)

    def _grasp_outcome(self, holds: Mapping[str, float]) -> Outcome:
        contact = all(w.contact for w in self._watch.values())
        parts = []
        for name in self.finger_names:
            finger = self._finger(name)
            tension = float('nan') if finger is None else finger.tension_n
            parts.append(f'{name}: {self._watch[name].cause} ({tension:.1f} N)')
        message = f'{self.name} grasp holds; ' + '; '.join(parts)
        if not contact:
            message += ('; the drives did not confirm contact on every finger (the grasp ended on '
                        'its target tension): check that the object is there')
        return Outcome(True, message, Mode.GRASP_HOLD, contact=contact, values=self._values(),
                       holds=MappingProxyType(dict(holds)))

    def _values(self) -> Mapping[str, float]:
        if self._obs is None:
            return _NO_HOLDS
        values: dict[str, float] = {}
        for name in self.finger_names:
            finger = self._finger(name)
            if finger is not None:
                values[f'{name}.tension_n'] = finger.tension_n
                values[f'{name}.travel_m'] = finger.travel_m
        return MappingProxyType(values)


class PinchBehaviour(_GraspBehaviour):
    """Pinch grasp: jam the fingers first, then tension the cables until contact or target.

    Phases: ``jam``, ``tension``, ``hold``. Refuses to tension a finger whose line is not at or
    below the jammed threshold. Success leaves GRASP_HOLD with the finger lines held.
    ``timeout_s`` covers the whole goal.
    """

    name = 'pinch'

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str] = (),
        *,
        vacuum_pa: float = 0.0,
        target_tension_n: float = 0.0,
        max_travel_m: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        super().__init__(rig, fingers, target_tension_n=target_tension_n,
                         default_tension_n=rig.behaviour.pinch_target_tension_n,
                         max_travel_m=max_travel_m, timeout_s=timeout_s)
        vacuum = _vacuum_for_lines(
            rig, self._lines, _or_default(vacuum_pa, rig.behaviour.jam_vacuum_pa, 'vacuum_pa'),
            'vacuum_pa')
        threshold = rig.behaviour.jammed_threshold_pa
        if vacuum > threshold:
            raise LimitError(f'vacuum_pa {_kpa(vacuum)} does not jam the fingers (jammed means at '
                             f'most {_kpa(threshold)}): a pinch needs jammed fingers')
        self.vacuum_pa = vacuum

    def _script(self) -> _Script:
        lines = self._lines
        defaults = self.rig.behaviour
        self._enter('jam')
        self._pump(lines, self.vacuum_pa)
        self._hold_cables_where_they_are()
        while not self._reached(lines, self.vacuum_pa, defaults.jam_tolerance_pa):
            if self._elapsed >= self.timeout_s:
                return self._failure(self._pressure_timeout(
                    lines, self.vacuum_pa, defaults.jam_tolerance_pa, self.timeout_s), hold=True)
            yield
        unjammed = []
        for finger, line in zip(self.finger_names, lines, strict=True):
            reading = self._reading(line)
            if reading is None or reading > defaults.jammed_threshold_pa:
                shown = 'no reading' if reading is None else _kpa(reading)
                unjammed.append(f'finger {finger} ({line} at {shown})')
        if unjammed:
            return self._failure(
                f'pinch refuses to tension unjammed fingers: {", ".join(unjammed)}; jammed '
                f'means at most {_kpa(defaults.jammed_threshold_pa)}', hold=True)
        holds = dict.fromkeys(lines, self.vacuum_pa)
        why = yield from self._tension(holds)
        if why is not None:
            return self._failure(why, hold=True)
        self._enter('hold')
        return self._grasp_outcome(holds)


    def _hold_cables_where_they_are(self) -> None:
        """Arm the drives during the pump-down: a travel target where each cable is now.

        An idle ODrive arms only on a heartbeat that confirms closed loop (one per drive, up to
        100 ms each, one drive after the other); done while the fingers pump down, the tension
        phase starts at once. Nothing moves: the target is the present travel (within limits).
        """
        for name in self.finger_names:
            finger = self._finger(name)
            if finger is None:
                continue  # no reading yet: the tension phase arms it (or reports it missing)
            low, high = self.rig.fingers[name].travel_limits_m
            self._emit(MoveCable(name, CableMode.TRAVEL, min(max(finger.travel_m, low), high),
                                 0.0, self.speed_m_s))


class WrapBehaviour(_GraspBehaviour):
    """Wrap grasp: vent the fingers, tension until contact or target, optionally jam after.

    Phases: ``vent``, ``tension``, ``lock`` (with ``jam_after``), ``hold``. Success leaves
    GRASP_HOLD (finger lines held when jammed after). ``timeout_s`` covers the whole goal.
    """

    name = 'wrap'

    def __init__(
        self,
        rig: RigDescription,
        fingers: Sequence[str] = (),
        *,
        target_tension_n: float = 0.0,
        max_travel_m: float = 0.0,
        jam_after: bool = False,
        vacuum_pa: float = 0.0,
        timeout_s: float = 0.0,
    ) -> None:
        super().__init__(rig, fingers, target_tension_n=target_tension_n,
                         default_tension_n=rig.behaviour.wrap_target_tension_n,
                         max_travel_m=max_travel_m, timeout_s=timeout_s)
        self.jam_after = jam_after
        self.vacuum_pa = _vacuum_for_lines(
            rig, self._lines, _or_default(vacuum_pa, rig.behaviour.jam_vacuum_pa, 'vacuum_pa'),
            'vacuum_pa')

    def _script(self) -> _Script:
        lines = self._lines
        defaults = self.rig.behaviour
        self._enter('vent')
        self._vent(lines)
        while not self._vented(lines):
            if self._elapsed >= self.timeout_s:
                return self._failure(self._vent_timeout(lines, self.timeout_s), hold=True)
            yield
        why = yield from self._tension(_NO_HOLDS)
        if why is not None:
            return self._failure(why, hold=True)
        holds: Mapping[str, float] = _NO_HOLDS
        if self.jam_after:
            self._enter('lock')
            self._pump(lines, self.vacuum_pa)
            while not self._reached(lines, self.vacuum_pa, defaults.jam_tolerance_pa):
                if self._elapsed >= self.timeout_s:
                    return self._failure(self._pressure_timeout(
                        lines, self.vacuum_pa, defaults.jam_tolerance_pa, self.timeout_s),
                        hold=True)
                yield
            holds = dict.fromkeys(lines, self.vacuum_pa)
        self._enter('hold')
        return self._grasp_outcome(holds)


# --------------------------------------------------------------------------------------------
# Release


class ReleaseBehaviour(Behaviour):
    """Release: relax every cable to home, then vent every line and zero the regulators.

    Phases: ``relax``, ``vent`` (skipped with ``keep_vacuum``). Devices that are not connected
    are skipped and named; the release then fails ("release incomplete: ...") so the machine
    latches a FAULT. With ``keep_vacuum`` the final mode keeps a jammed state (LOCKED when the
    shape-lock line is jammed, JAMMED when a finger line is), else SOFT.
    """

    name = 'release'

    def __init__(self, rig: RigDescription, *, keep_vacuum: bool = False,
                 timeout_s: float = 0.0) -> None:
        super().__init__(rig, tuple(rig.lines), tuple(rig.fingers))
        self.keep_vacuum = keep_vacuum
        self.timeout_s = _positive(
            _or_default(timeout_s, rig.behaviour.release_timeout_s, 'timeout_s'), 'timeout_s')
        self._skipped: list[str] = []

    def _script(self) -> _Script:
        rig = self.rig
        defaults = rig.behaviour
        final = self._keep_mode() if self.keep_vacuum else Mode.SOFT
        self._enter('relax')
        # Right after a (re)start the drives may not have reported yet: give them the
        # observation timeout before a finger counts as unreadable and is skipped.
        while (any(self._finger(name) is None for name in rig.fingers)
               and self._elapsed < rig.watchdog.observation_timeout_s):
            yield
        moving = []
        for name, spec in rig.fingers.items():
            finger = self._finger(name)
            if finger is None or finger.link is not Link.CONNECTED:
                state = 'no reading' if finger is None else finger.link.name
                self._skipped.append(f'finger {name} cable not relaxed (drive {state})')
                continue
            moving.append(name)
            self._emit(MoveCable(name, CableMode.TRAVEL, spec.home_travel_m, 0.0,
                                 defaults.release_speed_m_s))
        while not all(self._at_home(name) for name in moving):
            for name in list(moving):  # a drive lost while relaxing: skip it, say why, go on
                finger = self._finger(name)
                if finger is None or finger.link is not Link.CONNECTED:
                    state = 'no reading' if finger is None else finger.link.name
                    detail = f': {finger.detail}' if finger is not None and finger.detail else ''
                    self._skipped.append(f'finger {name} drive {state}{detail}: cable not '
                                         'relaxed')
                    moving.remove(name)
            if self._elapsed >= self.timeout_s:
                parts = []
                for name in moving:
                    finger = self._finger(name)
                    if finger is not None and not self._at_home(name):
                        away = abs(finger.travel_m - rig.fingers[name].home_travel_m)
                        parts.append(f'cable on {name} is {away * 1000.0:.1f} mm from home '
                                     f'after the {self.timeout_s:.1f} s timeout')
                return self._release_failure('; '.join(parts) + ' (check the turnbuckle)')
            yield
        if not self.keep_vacuum:
            self._enter('vent')
            lines = list(rig.lines)
            if self.obs.valve_board is not Link.CONNECTED:
                self._skipped.append(f'lines not vented (valve_board {self.obs.valve_board.name})')
            else:
                self._vent(lines)
            for regulator in rig.regulators:
                first = rig.lines_of_regulator(regulator)
                observed = self.obs.lines.get(first[0]) if first else None
                if observed is not None and observed.link is Link.CONNECTED:
                    self._emit(SetPressure(regulator, 0.0))
            checkable = [line for line in lines if self._reading(line) is not None]
            for line in lines:
                if line not in checkable:
                    self._skipped.append(f'{line} venting not verified (no reading)')
            while not self._vented(checkable):
                if self._elapsed >= self.timeout_s:
                    return self._release_failure(self._vent_timeout(checkable, self.timeout_s))
                yield
        if self._skipped:
            return self._release_failure('')
        what = 'cables relaxed' if self.keep_vacuum else 'cables relaxed, lines vented'
        return Outcome(True, f'released: {what}', final, values=self._values())

    def _keep_mode(self) -> Mode:
        threshold = self.rig.behaviour.jammed_threshold_pa

        def jammed(line: str) -> bool:
            reading = self._reading(line)
            return reading is not None and reading <= threshold

        if jammed(self.rig.shape_lock.jamming_line):
            return Mode.LOCKED
        if any(jammed(spec.line) for spec in self.rig.fingers.values()):
            return Mode.JAMMED
        return Mode.SOFT

    def _at_home(self, name: str) -> bool:
        finger = self._finger(name)
        home = self.rig.fingers[name].home_travel_m
        return finger is not None and \
            abs(finger.travel_m - home) <= self.rig.behaviour.home_tolerance_m

    def _release_failure(self, message: str) -> Outcome:
        parts = [p for p in (message, *self._skipped) if p]
        self._emit(*(StopCable(f) for f in self._fingers
                     if (o := self._finger(f)) is not None and o.link is Link.CONNECTED))
        return Outcome(False, 'release incomplete: ' + '; '.join(parts), Mode.FAULT,
                       values=self._values())


# --------------------------------------------------------------------------------------------
# Text helpers


def _kpa(value: float) -> str:
    return f'{value / 1000.0:.1f} kPa'


def _with_detail(text: str, detail: str) -> str:
    return f'{text} ({detail})' if detail else text


def _describe(command: Command) -> str:
    if isinstance(command, SetPressure):
        return f'setting {command.regulator} to {_kpa(command.setpoint_pa)}'
    if isinstance(command, SetValve):
        return f'setting {command.line} valves to {command.state.name}'
    if isinstance(command, MoveCable):
        return f'moving finger {command.finger} cable'
    if isinstance(command, StopCable):
        return f'stopping finger {command.finger} cable'
    return f'idling finger {command.finger} drive'

