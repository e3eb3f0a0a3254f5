from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from jamming_control.errors import ConfigError, LimitError
from jamming_control.modes.behaviours import (
    FaultMonitor,
    JamBehaviour,
    PinchBehaviour,
    ReleaseBehaviour,
    ShapeLockBehaviour,
    Step,
    StiffnessBehaviour,
    WrapBehaviour,
    check_command,
    estop_commands,
    safe_state_commands,
)
from jamming_control.modes.machine import Event, GuardContext, Mode, ModeMachine
from jamming_control.modes.observation import (
    CableMode,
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
    valve_batch,
)
from jamming_sim.errors import ModelInputError
from jamming_sim.rig_description import RigDescription, parse_rig_description

_CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'rig_sim.yaml'


def _rig_with_fixed_goal_defaults() -> RigDescription:
    # The sequencers are tested against goal defaults fixed here, not against the simulator's
    # tuning in config/rig_sim.yaml: pinch 15 N, wrap 8 N, contact torque rise 3 mN m.
    data = yaml.safe_load(_CONFIG.read_text())
    data['behaviour'].update(pinch_target_tension_n=15.0, wrap_target_tension_n=8.0,
                             contact_torque_rise_nm=0.003)
    return parse_rig_description(data, str(_CONFIG))


RIG = _rig_with_fixed_goal_defaults()
P, H, V = ValveState.PRESSURIZE, ValveState.HOLD, ValveState.VENT
LINES = ('finger_left', 'finger_right', 'lock', 'actuator')


def obs(
    t: float,
    *,
    p: dict[str, float] | None = None,
    valves: dict[str, ValveState] | None = None,
    fingers: dict[str, tuple[float, float, float, bool]] | None = None,
    finger_links: dict[str, tuple[Link, str]] | None = None,
    line_links: dict[str, Link] | None = None,
    board: Link = Link.CONNECTED,
) -> Observation:
    """A snapshot: pressures in Pa (default 0), valves (default VENT), fingers as
    (travel m, tension N, torque N m, contact) (default all zero at home)."""
    p = p or {}
    valves = valves or {}
    fingers = fingers or {}
    finger_links = finger_links or {}
    line_links = line_links or {}
    lines = {name: LineObservation(p.get(name, 0.0), valves.get(name, V),
                                   line_links.get(name, Link.CONNECTED)) for name in LINES}
    drives = {}
    for name in ('left', 'right'):
        travel, tension, torque, contact = fingers.get(name, (0.0, 0.0, 0.0, False))
        link, detail = finger_links.get(name, (Link.CONNECTED, ''))
        drives[name] = FingerObservation(travel, tension, torque, contact, link, detail)
    return Observation(t, lines, drives, board)


def jammed_fingers(t: float, fingers: dict[str, tuple[float, float, float, bool]] | None = None,
                   vacuum: float = -84500.0) -> Observation:
    return obs(t, p={'finger_left': vacuum, 'finger_right': vacuum},
               valves={'finger_left': P, 'finger_right': P}, fingers=fingers)


# ------------------------------------------------------------------------------------------
# Jam / unjam


def test_jam_pumps_both_finger_lines_down_and_holds_them() -> None:
    jam = JamBehaviour(RIG)
    first = jam.step(obs(0.0))
    assert first.commands == (SetPressure('vacuum_regulator', -85000.0),
                              SetValve('finger_left', P), SetValve('finger_right', P))
    assert first.phase == 'pump_down'
    assert first.event is None
    assert first.outcome is None
    middle = jam.step(obs(0.5, p={'finger_left': -50000.0, 'finger_right': -52000.0}))
    assert middle.commands == ()
    assert middle.outcome is None
    assert middle.feedback.elapsed_s == 0.5
    done = jam.step(obs(1.0, p={'finger_left': -84000.0, 'finger_right': -82500.0}))
    assert done.event is Event.BEHAVIOUR_SUCCEEDED
    assert done.outcome is not None
    assert done.outcome.success
    assert done.outcome.final_mode is Mode.JAMMED
    assert done.outcome.message == 'jammed finger_left, finger_right at -85.0 kPa in 1.00 s'
    assert dict(done.outcome.holds) == {'finger_left': -85000.0, 'finger_right': -85000.0}
    assert dict(done.holds) == {'finger_left': -85000.0, 'finger_right': -85000.0}
    assert done.outcome.values['vacuum_pa'] == -82500.0
    again = jam.step(obs(1.1))
    assert again.commands == ()
    assert again.event is None
    assert again.outcome == done.outcome


def test_jam_first_isolates_another_line_that_follows_the_shared_regulator() -> None:
    jam = JamBehaviour(RIG, ['left'], vacuum_pa=-70000.0)
    first = jam.step(obs(0.0, valves={'lock': P, 'finger_right': P}))
    assert first.commands == (SetValve('finger_right', H), SetValve('lock', H),
                              SetPressure('vacuum_regulator', -70000.0),
                              SetValve('finger_left', P))


def test_a_jam_timeout_names_the_measured_vacuum_and_holds_the_lines() -> None:
    jam = JamBehaviour(RIG)
    jam.step(obs(0.0))
    jam.step(obs(4.9, p={'finger_left': -41000.0, 'finger_right': -84000.0}))
    step = jam.step(obs(5.0, p={'finger_left': -41200.0, 'finger_right': -84000.0}))
    assert step.event is Event.BEHAVIOUR_FAILED
    assert step.outcome is not None
    assert step.outcome.message == ('vacuum on finger_left reached -41.2 kPa of -85.0 kPa target '
                                    'within 5.0 s timeout (check the envelope and tubing for '
                                    'leaks)')
    assert step.outcome.final_mode is Mode.HOLD
    assert step.commands == (SetValve('finger_left', H), SetValve('finger_right', H))
    assert dict(step.holds) == {}


def test_unjam_vents_and_ends_soft() -> None:
    unjam = JamBehaviour(RIG, unjam=True)
    first = unjam.step(jammed_fingers(0.0))
    assert first.commands == (SetValve('finger_left', V), SetValve('finger_right', V))
    assert first.phase == 'vent'
    done = unjam.step(obs(0.8, p={'finger_left': -1500.0, 'finger_right': 1900.0}))
    assert done.outcome is not None
    assert (done.outcome.success, done.outcome.final_mode) == (True, Mode.SOFT)


def test_an_unjam_timeout_names_the_line_still_under_vacuum() -> None:
    unjam = JamBehaviour(RIG, ['right'], unjam=True, timeout_s=2.0)
    unjam.step(jammed_fingers(0.0))
    step = unjam.step(obs(2.0, p={'finger_right': -30200.0}))
    assert step.outcome is not None
    assert step.outcome.message == ('finger_right still at -30.2 kPa after the 2.0 s timeout '
                                    '(vented means within 2.0 kPa of ambient) (check the exhaust '
                                    'valve)')


@pytest.mark.parametrize(('kwargs', 'error', 'message'), [
    ({'vacuum_pa': -99000.0}, LimitError,
     'vacuum_pa -99.0 kPa for finger_left is beyond its limit -95.0 kPa'),
    ({'vacuum_pa': 5000.0}, LimitError,
     'vacuum_pa must be a vacuum (negative gauge Pa), got 5.0 kPa'),
    ({'vacuum_pa': float('nan')}, LimitError, 'vacuum_pa nan is not finite'),
    ({'timeout_s': -1.0}, LimitError, 'timeout_s must be positive, got -1 s'),
    ({'fingers': ['middle']}, ConfigError,
     "unknown finger 'middle' (configured: left, right)"),
])
def test_a_bad_jam_goal_is_refused_before_anything_is_sent(
    kwargs: dict[str, object], error: type[Exception], message: str
) -> None:
    with pytest.raises(error, match='^' + re.escape(message) + '$'):
        JamBehaviour(RIG, **kwargs)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------
# Shape lock (paper: actuator 16 kPa, vacuum 85 kPa)


def test_shape_lock_runs_the_papers_sequence() -> None:
    lock = ShapeLockBehaviour(RIG)
    s = lock.step(obs(0.0))
    assert s.phase == 'pressurize'
    assert s.commands == (SetValve('lock', V), SetPressure('pressure_regulator', 16000.0),
                          SetValve('actuator', P))
    s = lock.step(obs(0.5, p={'actuator': 12000.0}, valves={'actuator': P}))
    assert (s.commands, s.phase, s.event) == ((), 'pressurize', None)
    s = lock.step(obs(1.0, p={'actuator': 15200.0}, valves={'actuator': P}))
    assert (s.commands, s.phase, s.event) == ((), 'settle', Event.PHASE_COMPLETE)
    s = lock.step(obs(1.9, p={'actuator': 16000.0}, valves={'actuator': P}))
    assert (s.phase, s.event) == ('settle', None)
    s = lock.step(obs(2.0, p={'actuator': 16000.0}, valves={'actuator': P}))
    assert s.phase == 'jam'
    assert s.commands == (SetPressure('vacuum_regulator', -85000.0), SetValve('lock', P))
    assert dict(s.holds) == {}
    s = lock.step(obs(3.0, p={'actuator': 16000.0, 'lock': -84000.0},
                      valves={'actuator': P, 'lock': P}))
    assert s.phase == 'vent_actuator'
    assert s.commands == (SetValve('actuator', V),)
    assert dict(s.holds) == {'lock': -85000.0}
    s = lock.step(obs(3.5, p={'actuator': 800.0, 'lock': -84500.0}, valves={'lock': P}))
    assert s.outcome is not None
    assert s.event is Event.BEHAVIOUR_SUCCEEDED
    assert s.outcome.final_mode is Mode.LOCKED
    assert s.outcome.message == 'shape locked: lock at -85.0 kPa, actuator vented'
    assert dict(s.outcome.values) == {'actuator_pressure_pa': 800.0, 'vacuum_pa': -84500.0}
    assert dict(s.outcome.holds) == {'lock': -85000.0}


def test_a_shape_lock_that_cannot_reach_the_actuator_pressure_times_out_per_phase() -> None:
    lock = ShapeLockBehaviour(RIG, timeout_s=3.0)
    lock.step(obs(10.0))
    s = lock.step(obs(13.0, p={'actuator': 9000.0}, valves={'actuator': P}))
    assert s.outcome is not None
    assert s.outcome.message == ('pressure on actuator reached 9.0 kPa of 16.0 kPa target within '
                                 '3.0 s timeout (check the regulator supply and the line)')
    assert s.commands == (SetValve('actuator', H), SetValve('lock', H))


def test_shape_unlock_vents_both_lines() -> None:
    unlock = ShapeLockBehaviour(RIG, unlock=True)
    s = unlock.step(obs(0.0, p={'lock': -85000.0}, valves={'lock': P}))
    assert s.commands == (SetValve('lock', V), SetValve('actuator', V))
    s = unlock.step(obs(1.0))
    assert s.outcome is not None
    assert (s.outcome.final_mode, s.outcome.message) == (
        Mode.SOFT, 'shape unlocked: lock and actuator vented')


def test_a_shape_lock_above_the_pressure_limit_is_refused() -> None:
    with pytest.raises(LimitError, match=re.escape(
            'actuator_pressure_pa 40.0 kPa is outside 0 .. 30.0 kPa')):
        ShapeLockBehaviour(RIG, actuator_pressure_pa=40000.0)


def test_a_shape_lock_with_a_vacuum_too_weak_to_jam_is_refused() -> None:
    # -1 Pa used to be accepted and reported LOCKED, with nothing jammed (-60 kPa threshold).
    with pytest.raises(LimitError, match=re.escape(
            'vacuum_pa -0.0 kPa does not jam the structure (jammed means at most -60.0 kPa): '
            'a shape lock needs a vacuum that jams')):
        ShapeLockBehaviour(RIG, vacuum_pa=-1.0)
    with pytest.raises(LimitError, match=re.escape('vacuum_pa -59.0 kPa does not jam')):
        ShapeLockBehaviour(RIG, vacuum_pa=-59000.0)
    assert ShapeLockBehaviour(RIG, vacuum_pa=-60000.0).vacuum_pa == -60000.0
    assert ShapeLockBehaviour(RIG, unlock=True, vacuum_pa=-1.0).unlock  # unlock ignores it


# ------------------------------------------------------------------------------------------
# Pinch


def run_pinch_to_tension(pinch: PinchBehaviour) -> Step:
    s = pinch.step(obs(0.0))
    assert s.phase == 'jam'
    # The drives are armed during the pump-down, holding the cables where they are (home).
    assert s.commands == (SetPressure('vacuum_regulator', -85000.0),
                          SetValve('finger_left', P), SetValve('finger_right', P),
                          MoveCable('left', CableMode.TRAVEL, 0.0, 0.0, 0.005),
                          MoveCable('right', CableMode.TRAVEL, 0.0, 0.0, 0.005))
    s = pinch.step(jammed_fingers(1.0, {'left': (0.0, 0.2, 0.001, False),
                                        'right': (0.0, 0.2, 0.001, False)}))
    assert s.phase == 'tension'
    assert s.event is Event.PHASE_COMPLETE
    return s


def test_pinch_jams_first_then_tensions_until_contact() -> None:
    pinch = PinchBehaviour(RIG)
    s = run_pinch_to_tension(pinch)
    assert s.commands == (MoveCable('left', CableMode.TENSION, 0.035, 15.0, 0.005),
                          MoveCable('right', CableMode.TENSION, 0.035, 15.0, 0.005))
    assert dict(s.holds) == {'finger_left': -85000.0, 'finger_right': -85000.0}
    s = pinch.step(jammed_fingers(1.2, {'left': (0.0005, 1.0, 0.0015, False),
                                        'right': (0.0005, 1.0, 0.0015, False)}))
    assert s.commands == ()
    # Left: torque 4.0 mN m above its 1.0 mN m start (threshold 3 mN m), which must last the
    # 0.1 s confirm time (the cable moved less than the 1 mm after which it counts at once).
    # Right: the same from 1.3 s, so it counts 0.1 s earlier.
    s = pinch.step(jammed_fingers(1.3, {'left': (0.0007, 4.0, 0.003, False),
                                        'right': (0.0008, 2.0, 0.0045, False)}))
    assert s.commands == ()
    s = pinch.step(jammed_fingers(1.4, {'left': (0.0008, 5.4, 0.005, False),
                                        'right': (0.0008, 2.0, 0.0045, False)}))
    assert s.commands == (StopCable('right'),)
    s = pinch.step(jammed_fingers(1.45, {'left': (0.0008, 5.4, 0.005, False),
                                         'right': (0.0008, 2.0, 0.0045, False)}))
    assert s.commands == ()
    s = pinch.step(jammed_fingers(1.5, {'left': (0.0008, 5.4, 0.005, False),
                                        'right': (0.0008, 2.0, 0.0045, False)}))
    assert s.commands == (StopCable('left'),)
    assert s.outcome is not None
    assert s.event is Event.BEHAVIOUR_SUCCEEDED
    assert s.phase == 'hold'
    assert s.outcome.final_mode is Mode.GRASP_HOLD
    assert s.outcome.contact
    assert s.outcome.message == ('pinch grasp holds; left: motor torque rose 4.0 mN m (5.4 N); '
                                 'right: motor torque rose 3.5 mN m (2.0 N)')
    assert dict(s.outcome.holds) == {'finger_left': -85000.0, 'finger_right': -85000.0}


def test_the_drives_contact_flag_short_of_the_target_is_a_stall_not_a_hold() -> None:
    # The drive raises it when its travel falls behind its ramp: the motor cannot pull.
    pinch = PinchBehaviour(RIG)
    run_pinch_to_tension(pinch)
    s = pinch.step(jammed_fingers(1.2, {'left': (0.0019, 6.9, 0.0015, True),
                                        'right': (0.0019, 6.9, 0.0015, False)}))
    assert s.outcome is not None
    assert not s.outcome.success
    assert s.outcome.final_mode is Mode.HOLD
    assert s.outcome.message == (
        'finger left cable stalled at 1.9 mm (the drive flagged its travel stuck behind its '
        'ramp) at 6.9 N, short of the 15.0 N target: the cable or the turnbuckle is blocked '
        '(check them); the grasp does not hold')
    assert StopCable('left') in s.commands


def test_pinch_stops_at_the_target_tension_and_says_no_contact_was_seen() -> None:
    pinch = PinchBehaviour(RIG, target_tension_n=10.0)
    run_pinch_to_tension(pinch)
    s = pinch.step(jammed_fingers(1.1, {'left': (0.0005, 9.6, 0.0015, False),
                                        'right': (0.0005, 9.5, 0.0015, False)}))
    assert s.outcome is None  # within 0.5 N of 10 N, but not yet for the 0.1 s confirm time
    s = pinch.step(jammed_fingers(1.2, {'left': (0.0005, 9.6, 0.0015, False),
                                        'right': (0.0005, 9.5, 0.0015, False)}))
    assert s.commands == ()
    assert s.outcome is not None
    assert s.outcome.success
    assert not s.outcome.contact
    assert s.outcome.message.endswith('the drives did not confirm contact on every finger '
                                      '(the grasp ended on its target tension): check '
                                      'that the object is there')


def test_a_tension_spike_as_the_cable_starts_does_not_end_the_grasp() -> None:
    # The drive's tension comes from motor current, which also accelerates the rotor: the
    # sim's drive read 22.8 N for 40 ms with the cable slack as a wrap started (soak, cycle 87).
    pinch = PinchBehaviour(RIG, ['left'], target_tension_n=10.0)
    pinch.step(obs(0.0))
    pinch.step(jammed_fingers(1.0, {'left': (0.0, 0.2, 0.001, False)}))
    s = pinch.step(jammed_fingers(1.02, {'left': (0.00005, 22.8, 0.0169, False)}))
    assert (s.outcome, s.commands) == (None, ())
    s = pinch.step(jammed_fingers(1.06, {'left': (0.00005, 22.8, 0.0169, False)}))
    assert (s.outcome, s.commands) == (None, ())
    s = pinch.step(jammed_fingers(1.08, {'left': (0.00024, -2.0, 0.0, False)}))
    assert (s.outcome, s.commands) == (None, ())
    # A real torque rise (below the target tension) counts once it has lasted 0.1 s.
    for t in (1.10, 1.14, 1.18):
        s = pinch.step(jammed_fingers(t, {'left': (0.0003, 9.0, 0.0085, False)}))
        assert (s.outcome, s.commands) == (None, ())
    s = pinch.step(jammed_fingers(1.20, {'left': (0.0003, 9.0, 0.0085, False)}))
    assert s.commands == (StopCable('left'),)
    assert s.outcome is not None
    assert s.outcome.message == 'pinch grasp holds; left: motor torque rose 7.5 mN m (9.0 N)'


def test_a_target_tension_counts_at_once_once_the_cable_has_moved_a_millimetre() -> None:
    # rig_sim.yaml: tension_confirm_travel_m 0.001 (the rotor is at speed by then), 0.5 N
    # tolerance: 9.6 N reaches a 10 N target.
    pinch = PinchBehaviour(RIG, ['left'], target_tension_n=10.0)
    pinch.step(obs(0.0))
    pinch.step(jammed_fingers(1.0, {'left': (0.002, 0.2, 0.001, False)}))
    # 0.9 mm moved: the target must still last 0.1 s.
    s = pinch.step(jammed_fingers(1.5, {'left': (0.0029, 9.6, 0.001, False)}))
    assert (s.outcome, s.commands) == (None, ())
    # 1.0 mm moved: the next sample at the target ends the tensioning, 20 ms later.
    s = pinch.step(jammed_fingers(1.52, {'left': (0.0030, 9.7, 0.001, False)}))
    assert s.outcome is not None
    assert s.outcome.message.startswith(
        'pinch grasp holds; left: target tension 10.0 N reached (9.7 N)')


def test_a_stalled_cable_is_a_failure_not_a_hold() -> None:
    pinch = PinchBehaviour(RIG, ['left'])
    pinch.step(obs(0.0))
    pinch.step(jammed_fingers(1.0, {'left': (0.010, 0.5, 0.001, False)}))
    s = pinch.step(jammed_fingers(1.2, {'left': (0.0121, 0.6, 0.001, False)}))
    assert s.commands == ()
    s = pinch.step(jammed_fingers(1.4, {'left': (0.0122, 0.6, 0.001, False)}))
    assert s.commands == ()
    # 0.12 mm in the 0.3 s since the last 0.2 mm of progress: stalled, at 0.6 N of 15 N.
    s = pinch.step(jammed_fingers(1.5, {'left': (0.01222, 0.6, 0.001, False)}))
    assert s.outcome is not None
    assert not s.outcome.success
    assert s.event is Event.BEHAVIOUR_FAILED
    assert s.outcome.final_mode is Mode.HOLD
    assert s.outcome.message == ('finger left cable stalled at 12.2 mm at 0.6 N, short of the '
                                 '15.0 N target: the cable or the turnbuckle is blocked (check '
                                 'them); the grasp does not hold')
    assert StopCable('left') in s.commands
    assert SetValve('finger_left', H) in s.commands


def test_a_drive_whose_readings_stop_coming_is_not_taken_for_a_stalled_cable() -> None:
    # The last reading arrived at 1.0 s; the loop keeps stepping with it (a CAN hiccup). The
    # silence is the link check's (SILENT after 1.5 s), not a stall of the cable.
    pinch = PinchBehaviour(RIG, ['left'])
    pinch.step(obs(0.0))
    pinch.step(jammed_fingers(1.0, {'left': (0.004, 6.6, 0.005, False)}))

    def stale(t: float) -> Observation:
        base = jammed_fingers(t, {'left': (0.004, 6.6, 0.005, False)})
        fingers = {name: dataclasses.replace(f, received_t_s=1.0)
                   for name, f in base.fingers.items()}
        return dataclasses.replace(base, fingers=fingers)

    for t in (1.2, 1.6, 2.0, 2.4):
        s = pinch.step(stale(t))
        assert (s.outcome, s.commands) == (None, ()), s.outcome
    # Fresh readings that show no progress are a stall again, 0.3 s of them: the stall window
    # starts again with the first fresh one (the quiet time does not count).
    # (The cable has not moved in this watch, so 3 x 0.3 s.)
    s = pinch.step(jammed_fingers(2.5, {'left': (0.004, 6.6, 0.005, False)}))
    assert (s.outcome, s.commands) == (None, ())
    s = pinch.step(jammed_fingers(3.2, {'left': (0.004, 6.6, 0.005, False)}))
    assert (s.outcome, s.commands) == (None, ())
    s = pinch.step(jammed_fingers(3.3, {'left': (0.004, 6.6, 0.005, False)}))
    assert s.outcome is not None
    assert s.outcome.message.startswith('finger left cable stalled at 4.0 mm at 6.6 N')


def _arrived(base: Observation, at: float, velocity_m_s: float | None = None) -> Observation:
    """``base`` with every finger's reading arrived at ``at`` (and a drive velocity)."""
    fingers = {name: dataclasses.replace(f, received_t_s=at, velocity_m_s=velocity_m_s)
               for name, f in base.fingers.items()}
    return dataclasses.replace(base, fingers=fingers)


def test_a_drive_node_republishing_its_last_frames_is_not_taken_for_a_stalled_cable() -> None:
    # A starved simulator (or CAN adapter) sends no encoder or torque frame; the drive node
    # keeps publishing the last ones: new messages, identical readings. Measured on the sim
    # stack: a 0.3 s freeze at 1.5 mm ended the pinch "stalled at 1.7 mm at 7.4 N".
    pinch = PinchBehaviour(RIG, ['left'])
    pinch.step(obs(0.0))
    pinch.step(_arrived(jammed_fingers(1.0, {'left': (0.0015, 6.0, 0.0044, False)}), 1.0))
    for t in (1.1, 1.2, 1.3, 1.4, 1.5, 1.6):
        s = pinch.step(_arrived(jammed_fingers(t, {'left': (0.0015, 6.0, 0.0044, False)}), t))
        assert (s.outcome, s.commands) == (None, ()), s.outcome
    # The frames come again and the cable moves on.
    s = pinch.step(_arrived(jammed_fingers(1.7, {'left': (0.0018, 7.0, 0.0052, False)}), 1.7))
    assert (s.outcome, s.commands) == (None, ())


def test_a_reading_that_says_the_drive_moves_while_its_travel_stands_is_not_a_stall() -> None:
    pinch = PinchBehaviour(RIG, ['left'])
    pinch.step(obs(0.0))
    pinch.step(_arrived(jammed_fingers(1.0, {'left': (0.0015, 6.0, 0.0044, False)}), 1.0, 0.005))
    for i, t in enumerate((1.1, 1.2, 1.3, 1.4, 1.5)):
        reading = (0.0015, 6.0 + 0.01 * i, 0.0044, False)  # a torque that still changes
        s = pinch.step(_arrived(jammed_fingers(t, {'left': reading}), t, 0.005))
        assert (s.outcome, s.commands) == (None, ()), s.outcome


def test_a_drive_that_reports_itself_stopped_short_of_the_target_is_a_stall() -> None:
    # Fresh, changing readings, the drive's velocity 0: the cable is blocked.
    pinch = PinchBehaviour(RIG, ['left'])
    pinch.step(obs(0.0))
    pinch.step(_arrived(jammed_fingers(1.0, {'left': (0.0015, 5.0, 0.0037, False)}), 1.0, 0.005))
    pinch.step(_arrived(jammed_fingers(1.1, {'left': (0.0019, 6.6, 0.0049, False)}), 1.1, 0.0))
    step = None
    for i, t in enumerate((1.2, 1.3, 1.45)):
        reading = (0.0019 + 1e-7 * i, 6.6 + 0.01 * i, 0.0049, False)
        step = pinch.step(_arrived(jammed_fingers(t, {'left': reading}), t, 0.0))
    assert step is not None and step.outcome is not None
    assert not step.outcome.success
    assert step.outcome.message == ('finger left cable stalled at 1.9 mm at 6.6 N, short of the '
                                    '15.0 N target: the cable or the turnbuckle is blocked (check '
                                    'them); the grasp does not hold')


# The free-bending curve of a model ramp: the rig's finger of the model library (its bending
# takes arm x tip rotation of cable) in series with a cable of 0.2 mm/N (a hand figure); past a
# knee at KNEE_N the touching finger takes TOUCH_SAVES_MM_N less cable per newton (the sim's
# 25 mm ball: 0.137 -> 0.071 mm/N).
CABLE_MM_N = 0.2
KNEE_N = 10.5
TOUCH_SAVES_MM_N = 0.066


def _model_travel_m(tension_n: float, knee_n: float | None, vacuum_pa: float) -> float:
    from jamming_sim.rig_models import finger_model

    model = finger_model(RIG.fingers['left'])
    bend = float(model.tip_rotation(tension_n * model.cable_arm, vacuum_pa)) * model.cable_arm
    saved = 0.0 if knee_n is None else max(0.0, tension_n - knee_n) * TOUCH_SAVES_MM_N
    return (CABLE_MM_N * tension_n - saved) / 1000.0 + bend


def _ramp(pinch: PinchBehaviour, knee_n: float | None, noise_n: float,
          vacuum_pa: float = 84_500.0) -> Step:
    """Tension the left finger at 0.1 mm per 20 ms sample along the model ramp (knee at
    ``knee_n``, None: none), each tension off by +-``noise_n`` in turn; until an outcome."""
    tensions = [0.05 * i for i in range(1, 1200)]
    travels = [_model_travel_m(t, knee_n, vacuum_pa) for t in tensions]
    pinch.step(obs(0.0))
    pinch.step(jammed_fingers(1.0, {'left': (0.0, 0.0, 0.0, False)}, -vacuum_pa))
    t, step = 1.0, None
    for i in range(1, 400):
        x = 0.0001 * i
        tension = float(np.interp(x, travels, tensions)) + (noise_n if i % 2 else -noise_n)
        t = round(t + 0.02, 3)
        step = pinch.step(jammed_fingers(t, {'left': (x, tension, 0.0, False)}, -vacuum_pa))
        if step.outcome is not None:
            return step
    assert step is not None
    return step


def test_a_pinch_confirms_contact_where_the_tension_leaves_the_free_bending_curve() -> None:
    s = _ramp(PinchBehaviour(RIG, ['left'], target_tension_n=30.0), KNEE_N, noise_n=0.3)
    assert s.outcome is not None and s.outcome.success, s.outcome
    assert s.outcome.contact
    found = re.fullmatch(
        r'pinch grasp holds; left: target tension 30\.0 N reached, contact at (\S+) mm of cable '
        r'\((\S+) mm past the slack\), (\S+) N \(the tension ran (\S+) N above the free-bending '
        r'curve at (\S+) mm, (\S+) N\) \(\S+ N\)', s.outcome.message)
    assert found, s.outcome.message
    # The knee of a calibration over 1.1 mm of 0.1 mm samples with +-0.3 N: within 0.5 mm.
    knee_mm = _model_travel_m(KNEE_N, None, 84_500.0) * 1000.0  # 2.37 mm
    assert abs(float(found.group(1)) - knee_mm) <= 0.5
    assert abs(float(found.group(3)) - KNEE_N) <= 1.5  # 0.5 mm at ~3 N/mm
    assert float(found.group(4)) >= 1.0
    assert float(found.group(5)) > float(found.group(1))


def test_a_jammed_finger_bending_freely_to_the_target_is_not_taken_for_contact() -> None:
    # Its slope falls from 4.8 to 3.0 N/mm as the stacks slip at 8.8 N: not a contact.
    s = _ramp(PinchBehaviour(RIG, ['left'], target_tension_n=30.0), None, noise_n=0.5)
    assert s.outcome is not None and s.outcome.success
    assert not s.outcome.contact
    assert 'did not confirm contact' in s.outcome.message


def test_pinch_refuses_to_tension_fingers_that_are_not_jammed() -> None:
    # A -61 kPa goal is accepted, but -58.5 kPa is "reached" within the 3 kPa tolerance while
    # still above the -60 kPa jammed threshold.
    pinch = PinchBehaviour(RIG, vacuum_pa=-61000.0)
    pinch.step(obs(0.0))
    s = pinch.step(jammed_fingers(1.0, vacuum=-58500.0))
    assert s.outcome is not None
    assert s.outcome.message == ('pinch refuses to tension unjammed fingers: finger left '
                                 '(finger_left at -58.5 kPa), finger right (finger_right at '
                                 '-58.5 kPa); jammed means at most -60.0 kPa')
    assert not any(isinstance(c, MoveCable) for c in s.commands)
    assert s.commands == (StopCable('left'), StopCable('right'),
                          SetValve('finger_left', H), SetValve('finger_right', H))


def test_a_pinch_vacuum_that_cannot_jam_is_refused_up_front() -> None:
    with pytest.raises(LimitError, match=re.escape(
            'vacuum_pa -30.0 kPa does not jam the fingers (jammed means at most -60.0 kPa): a '
            'pinch needs jammed fingers')):
        PinchBehaviour(RIG, vacuum_pa=-30000.0)


def test_a_pinch_tension_timeout_names_the_tension_reached() -> None:
    pinch = PinchBehaviour(RIG, timeout_s=8.0)
    run_pinch_to_tension(pinch)
    t, travel = 1.0, 0.0
    step = None
    while t < 8.0:
        t = round(t + 0.25, 2)
        travel += 0.0005  # keeps moving: no stall
        step = pinch.step(jammed_fingers(t, {'left': (travel, 3.2, 0.0012, False),
                                             'right': (travel, 15.0, 0.0012, False)}))
        if step.outcome is not None:
            break
    assert step is not None
    assert step.outcome is not None
    assert step.feedback.elapsed_s == 8.0
    assert step.outcome.message == ('cable tension on left reached 3.2 N of 15.0 N target within '
                                    '8.0 s timeout, no contact detected')
    assert step.outcome.final_mode is Mode.HOLD


def test_a_pinch_that_runs_out_of_cable_fails() -> None:
    pinch = PinchBehaviour(RIG, ['right'], max_travel_m=0.02)
    pinch.step(obs(0.0))
    pinch.step(jammed_fingers(1.0, {'right': (0.0, 0.1, 0.001, False)}))
    pinch.step(jammed_fingers(1.1, {'right': (0.01, 0.5, 0.001, False)}))
    s = pinch.step(jammed_fingers(1.2, {'right': (0.02, 0.6, 0.001, False)}))
    assert s.outcome is not None
    assert s.outcome.message == ('finger right pulled 20.0 mm of cable (the maximum travel) at '
                                 '0.6 N without contact; check the object position')
    assert StopCable('right') in s.commands


def test_cancel_mid_pinch_stops_the_cables_and_holds_the_valves() -> None:
    pinch = PinchBehaviour(RIG)
    run_pinch_to_tension(pinch)
    s = pinch.cancel(jammed_fingers(1.3, {'left': (0.003, 4.0, 0.002, False)}))
    assert s.commands == (StopCable('left'), StopCable('right'),
                          SetValve('finger_left', H), SetValve('finger_right', H))
    assert s.event is None
    assert s.outcome is not None
    assert s.outcome.final_mode is Mode.HOLD
    assert s.outcome.message == ("pinch cancelled during phase 'tension': cables stopped (left, "
                                 'right), valves on HOLD (finger_left, finger_right); mode HOLD')
    later = pinch.step(jammed_fingers(1.4))
    assert later.commands == ()
    assert later.outcome == s.outcome


def test_a_vacuum_leak_mid_pinch_faults_to_the_safe_state() -> None:
    machine = ModeMachine(Mode.SOFT)
    monitor = FaultMonitor(RIG)
    pinch = PinchBehaviour(RIG)
    ctx = GuardContext(RIG, obs(0.0))
    assert machine.apply(Event.PINCH_REQUESTED, ctx).mode is Mode.PINCHING
    s = run_pinch_to_tension(pinch)
    assert monitor.check(jammed_fingers(1.0), s.holds) is None
    fingers = {'left': (0.002, 3.0, 0.001, False), 'right': (0.002, 3.0, 0.001, False)}
    leaking = obs(1.1, p={'finger_left': -60000.0, 'finger_right': -84500.0},
                  valves={'finger_left': P, 'finger_right': P}, fingers=fingers)
    s = pinch.step(leaking)
    assert s.outcome is None
    assert monitor.check(leaking, s.holds) is None  # debounced for 0.2 s
    still = obs(1.35, p={'finger_left': -60000.0, 'finger_right': -84500.0},
                valves={'finger_left': P, 'finger_right': P}, fingers=fingers)
    fault = monitor.check(still, s.holds)
    assert fault is not None
    assert fault.reason == ('vacuum on finger_left drifted to -60.0 kPa, outside the 10.0 kPa '
                            'hold band around -85.0 kPa: check the line for a leak')
    assert fault.commands == (
        StopCable('left'), StopCable('right'), SetValve('finger_left', H),
        SetValve('finger_right', H), SetValve('lock', H), SetValve('actuator', V),
        SetPressure('vacuum_regulator', 0.0), SetPressure('pressure_regulator', 0.0))
    result = machine.apply(Event.FAULT, GuardContext(RIG, still), detail=fault.reason)
    assert result.mode is Mode.FAULT
    assert machine.fault == fault.reason
    aborted = pinch.abort(fault.reason)
    assert aborted.commands == (StopCable('left'), StopCable('right'))
    assert aborted.outcome is not None
    assert aborted.outcome.final_mode is Mode.FAULT
    assert aborted.outcome.message.startswith("pinch aborted during phase 'tension': vacuum on")


def test_a_short_pressure_dip_below_the_debounce_time_is_no_fault() -> None:
    monitor = FaultMonitor(RIG)
    holds = {'finger_left': -85000.0}
    assert monitor.check(obs(0.0, p={'finger_left': -70000.0}), holds) is None
    assert monitor.check(obs(0.1, p={'finger_left': -84000.0}), holds) is None
    assert monitor.check(obs(0.25, p={'finger_left': -70000.0}), holds) is None
    assert monitor.check(obs(0.4, p={'finger_left': -70000.0}), holds) is None
    assert monitor.check(obs(0.45, p={'finger_left': -70000.0}), holds) is not None


def test_a_drive_error_faults_at_once_naming_the_error() -> None:
    monitor = FaultMonitor(RIG)
    fault = monitor.check(obs(0.0, finger_links={'left': (Link.FAULT,
                                                          'CURRENT_LIMIT_VIOLATION')}))
    assert fault is not None
    assert fault.reason == 'driver error on finger left drive (CURRENT_LIMIT_VIOLATION)'


def test_a_cable_tension_over_its_limit_faults() -> None:
    monitor = FaultMonitor(RIG)
    over = {'right': (0.01, 45.5, 0.03, True)}
    assert monitor.check(obs(0.0, fingers=over)) is None
    fault = monitor.check(obs(0.2, fingers=over))
    assert fault is not None
    assert fault.reason == 'finger right cable tension 45.5 N is over its 45.0 N fault limit'


def test_an_overpressure_on_the_actuator_faults() -> None:
    monitor = FaultMonitor(RIG)
    assert monitor.check(obs(0.0, p={'actuator': 35500.0})) is None
    fault = monitor.check(obs(0.3, p={'actuator': 35500.0}))
    assert fault is not None
    assert fault.reason == 'actuator at 35.5 kPa is above the pressure limit 30.0 kPa'


# ------------------------------------------------------------------------------------------
# Wrap


def test_wrap_vents_tensions_and_jams_after() -> None:
    wrap = WrapBehaviour(RIG, jam_after=True)
    s = wrap.step(obs(0.0, p={'finger_left': -5000.0}))
    assert s.phase == 'vent'
    assert s.commands == (SetValve('finger_left', V), SetValve('finger_right', V))
    s = wrap.step(obs(0.5, fingers={'left': (0.0, 0.1, 0.0005, False),
                                    'right': (0.0, 0.1, 0.0005, False)}))
    assert s.phase == 'tension'
    assert s.commands == (MoveCable('left', CableMode.TENSION, 0.035, 8.0, 0.005),
                          MoveCable('right', CableMode.TENSION, 0.035, 8.0, 0.005))
    assert dict(s.holds) == {}
    s = wrap.step(obs(1.0, fingers={'left': (0.0008, 3.0, 0.004, False),
                                    'right': (0.0008, 3.0, 0.004, False)}))
    # Under 1 mm moved: the 3.5 mN m rise must last 0.1 s.
    assert (s.phase, s.commands) == ('tension', ())
    s = wrap.step(obs(1.1, fingers={'left': (0.0008, 3.0, 0.004, False),
                                    'right': (0.0008, 3.0, 0.004, False)}))
    assert s.phase == 'lock'
    assert s.commands == (StopCable('left'), StopCable('right'),
                          SetPressure('vacuum_regulator', -85000.0),
                          SetValve('finger_left', P), SetValve('finger_right', P))
    s = wrap.step(jammed_fingers(2.0, {'left': (0.0008, 3.0, 0.004, False),
                                       'right': (0.0008, 3.0, 0.004, False)}))
    assert s.outcome is not None
    assert s.outcome.final_mode is Mode.GRASP_HOLD
    assert s.outcome.contact
    assert dict(s.outcome.holds) == {'finger_left': -85000.0, 'finger_right': -85000.0}


def test_a_wrap_without_jamming_holds_no_line() -> None:
    wrap = WrapBehaviour(RIG, ['left'])
    wrap.step(obs(0.0))
    wrap.step(obs(0.1))
    s = wrap.step(obs(0.2, fingers={'left': (0.0006, 8.0, 0.006, False)}))
    assert s.outcome is None  # at the 8 N target after 0.6 mm: not yet for the 0.1 s
    s = wrap.step(obs(0.3, fingers={'left': (0.0006, 8.0, 0.006, False)}))
    assert s.outcome is not None
    assert s.outcome.success
    assert s.commands == ()
    assert dict(s.outcome.holds) == {}


def test_a_wrap_whose_fingers_will_not_vent_times_out() -> None:
    wrap = WrapBehaviour(RIG, timeout_s=4.0)
    wrap.step(obs(0.0, p={'finger_left': -80000.0}))
    s = wrap.step(obs(4.0, p={'finger_left': -77000.0}))
    assert s.outcome is not None
    assert s.outcome.message == ('finger_left still at -77.0 kPa after the 4.0 s timeout (vented '
                                 'means within 2.0 kPa of ambient) (check the exhaust valve)')


# ------------------------------------------------------------------------------------------
# Release


def test_release_relaxes_the_cables_then_vents_every_line() -> None:
    release = ReleaseBehaviour(RIG)
    held = jammed_fingers(0.0, {'left': (0.02, 10.0, 0.007, True),
                                'right': (0.02, 10.0, 0.007, True)})
    s = release.step(held)
    assert s.phase == 'relax'
    assert s.commands == (MoveCable('left', CableMode.TRAVEL, 0.0, 0.0, 0.01),
                          MoveCable('right', CableMode.TRAVEL, 0.0, 0.0, 0.01))
    s = release.step(jammed_fingers(1.0, {'left': (0.008, 1.0, 0.001, False),
                                          'right': (0.0004, 0.1, 0.0, False)}))
    assert (s.phase, s.commands) == ('relax', ())
    s = release.step(jammed_fingers(2.0))
    assert s.phase == 'vent'
    assert s.commands == (SetValve('finger_left', V), SetValve('finger_right', V),
                          SetValve('lock', V), SetValve('actuator', V),
                          SetPressure('vacuum_regulator', 0.0),
                          SetPressure('pressure_regulator', 0.0))
    s = release.step(obs(3.0))
    assert s.outcome is not None
    assert (s.outcome.success, s.outcome.final_mode) == (True, Mode.SOFT)
    assert s.outcome.message == 'released: cables relaxed, lines vented'


def test_release_with_a_disconnected_drive_does_what_it_can_and_reports_it() -> None:
    release = ReleaseBehaviour(RIG)
    links = {'right': (Link.DISCONNECTED, 'no heartbeat')}
    s = release.step(obs(0.0, fingers={'left': (0.01, 5.0, 0.004, True)}, finger_links=links))
    assert s.commands == (MoveCable('left', CableMode.TRAVEL, 0.0, 0.0, 0.01),)
    s = release.step(obs(1.0, finger_links=links))
    assert s.phase == 'vent'
    s = release.step(obs(2.0, finger_links=links))
    assert s.outcome is not None
    assert not s.outcome.success
    assert s.outcome.final_mode is Mode.FAULT
    assert s.outcome.message == ('release incomplete: finger right cable not relaxed (drive '
                                 'DISCONNECTED)')


def test_release_keeping_the_vacuum_only_relaxes_and_stays_jammed() -> None:
    release = ReleaseBehaviour(RIG, keep_vacuum=True)
    s = release.step(jammed_fingers(0.0, {'left': (0.01, 5.0, 0.004, True)}))
    assert all(isinstance(c, MoveCable) for c in s.commands)
    s = release.step(jammed_fingers(1.0))
    assert s.outcome is not None
    assert (s.outcome.final_mode, s.outcome.message) == (Mode.JAMMED, 'released: cables relaxed')


def test_a_release_timeout_says_how_far_the_cable_is_from_home() -> None:
    release = ReleaseBehaviour(RIG, timeout_s=2.0)
    release.step(obs(0.0, fingers={'left': (0.02, 5.0, 0.004, True)}))
    s = release.step(obs(2.0, fingers={'left': (0.012, 5.0, 0.004, True)}))
    assert s.outcome is not None
    assert s.outcome.message == ('release incomplete: cable on left is 12.0 mm from home after '
                                 'the 2.0 s timeout (check the turnbuckle)')


# ------------------------------------------------------------------------------------------
# Stiffness


def linear_model(stiffness_nm2: float) -> float:
    """A stand-in model: 1 mN m^2 at 0 Pa up to 32 mN m^2 at -85 kPa, linear in between."""
    if not 0.001 <= stiffness_nm2 <= 0.032:
        raise ModelInputError(f'{stiffness_nm2} N m^2 is not between 0.001 and 0.032 N m^2')
    return -85000.0 * (stiffness_nm2 - 0.001) / 0.031


def test_stiffness_jams_to_the_vacuum_the_model_chooses() -> None:
    behaviour = StiffnessBehaviour(RIG, ['left'], 0.0165, linear_model,
                                   reachable_nm2=(0.001, 0.032))
    s = behaviour.step(obs(0.0))
    assert s.commands == (SetPressure('vacuum_regulator', -42500.0), SetValve('finger_left', P))
    s = behaviour.step(obs(1.0, p={'finger_left': -42000.0}))
    assert s.outcome is not None
    assert s.outcome.final_mode is Mode.JAMMED
    assert s.outcome.values['chosen_vacuum_pa'] == -42500.0
    assert s.outcome.values['min_reachable_nm2'] == 0.001
    assert s.outcome.values['max_reachable_nm2'] == 0.032


def test_the_softest_stiffness_vents_instead_and_ends_soft() -> None:
    behaviour = StiffnessBehaviour(RIG, (), 0.001, linear_model)
    s = behaviour.step(obs(0.0))
    assert s.commands == (SetValve('finger_left', V), SetValve('finger_right', V))
    s = behaviour.step(obs(0.5))
    assert s.outcome is not None
    assert s.outcome.final_mode is Mode.SOFT


def test_a_stiffness_outside_the_reachable_range_says_so() -> None:
    with pytest.raises(LimitError, match='^' + re.escape(
            'bending stiffness 0.05 N m^2 is outside the reachable range 0.001 .. 0.032 N m^2: '
            'choose a value inside it') + '$'):
        StiffnessBehaviour(RIG, (), 0.05, linear_model, reachable_nm2=(0.001, 0.032))


def test_a_stiffness_the_model_refuses_carries_the_models_reason() -> None:
    with pytest.raises(LimitError, match='^' + re.escape(
            'bending stiffness 0.04 N m^2 is outside the reachable range: 0.04 N m^2 is not '
            'between 0.001 and 0.032 N m^2') + '$'):
        StiffnessBehaviour(RIG, (), 0.04, linear_model)


def test_a_stiffness_needing_more_vacuum_than_allowed_is_refused() -> None:
    with pytest.raises(LimitError, match=re.escape(
            'bending stiffness 0.5 N m^2 is outside the reachable range: the vacuum the model '
            'chose -100.0 kPa for finger_left is beyond its limit -95.0 kPa')):
        StiffnessBehaviour(RIG, (), 0.5, lambda _: -100000.0)


# ------------------------------------------------------------------------------------------
# Interlocks, command failures, time


@pytest.mark.parametrize(('command', 'error', 'message'), [
    (SetPressure('vacuum_regulator', -99000.0), LimitError,
     'setpoint -99.0 kPa for vacuum_regulator is outside its allowed range -95.0 kPa .. 0.0 kPa'),
    (SetPressure('pressure_regulator', 31000.0), LimitError,
     'setpoint 31.0 kPa for pressure_regulator is outside its allowed range 0.0 kPa .. 30.0 kPa'),
    (SetPressure('pressure_regulator', float('inf')), LimitError,
     'setpoint inf kPa for pressure_regulator is outside its allowed range 0.0 kPa .. 30.0 kPa'),
    (SetPressure('pump', 0.0), ConfigError,
     "unknown regulator 'pump' (configured: vacuum_regulator, pressure_regulator)"),
    (SetValve('spare', V), ConfigError,
     "unknown line 'spare' (configured: finger_left, finger_right, lock, actuator)"),
    (SetValve('lock', ValveState.UNKNOWN), LimitError,
     'valve state UNKNOWN cannot be commanded on lock'),
    (MoveCable('left', CableMode.TRAVEL, 0.05, 0.0, 0.01), LimitError,
     'cable travel 50.0 mm for finger left is outside its limits 0.0 .. 40.0 mm'),
    (MoveCable('left', CableMode.TENSION, 0.03, 41.0, 0.01), LimitError,
     'cable tension 41.0 N for finger left is outside 0 .. 40.0 N'),
    (MoveCable('right', CableMode.TRAVEL, 0.01, 0.0, 0.015), LimitError,
     'cable speed 15.0 mm/s for finger right is outside (0, 10.0] mm/s'),
    (StopCable('thumb'), ConfigError, "unknown finger 'thumb' (configured: left, right)"),
])
def test_the_interlock_refuses_commands_beyond_the_limits(
    command: SetPressure | SetValve | MoveCable | StopCable, error: type[Exception], message: str
) -> None:
    with pytest.raises(error, match='^' + re.escape(message) + '$'):
        check_command(RIG, command)


def test_the_interlock_passes_commands_within_the_limits() -> None:
    for command in (SetPressure('vacuum_regulator', -95000.0), SetValve('lock', H),
                    MoveCable('left', CableMode.TENSION, 0.04, 40.0, 0.01), IdleCable('right')):
        check_command(RIG, command)


def test_a_failed_command_fails_the_behaviour_on_the_next_step() -> None:
    jam = JamBehaviour(RIG, ['left'])
    s = jam.step(obs(0.0))
    jam.notify_command_failed(s.commands[1], 'valve_board did not answer within 0.2 s')
    s = jam.step(obs(0.1))
    assert s.outcome is not None
    assert s.outcome.message == ('setting finger_left valves to PRESSURIZE failed: valve_board '
                                 'did not answer within 0.2 s')
    assert s.commands == (SetValve('finger_left', H),)
    assert s.event is Event.BEHAVIOUR_FAILED


def test_time_running_backwards_is_refused() -> None:
    jam = JamBehaviour(RIG)
    jam.step(obs(5.0))
    with pytest.raises(LimitError, match=re.escape(
            'observation time 4.000 s is before the previous 5.000 s: feed a steady clock')):
        jam.step(obs(4.0))


def test_the_estop_idles_the_drives_and_zeroes_every_regulator() -> None:
    assert estop_commands(RIG) == (
        IdleCable('left'), IdleCable('right'), SetValve('finger_left', H),
        SetValve('finger_right', H), SetValve('lock', H), SetValve('actuator', V),
        SetPressure('vacuum_regulator', 0.0), SetPressure('pressure_regulator', 0.0))


def test_a_line_safe_in_pressurize_keeps_its_regulator_setpoint() -> None:
    import dataclasses
    lines = dict(RIG.lines)
    lines['lock'] = dataclasses.replace(lines['lock'], safe_state=P)
    rig = dataclasses.replace(RIG, lines=lines)
    commands = safe_state_commands(rig)
    assert SetValve('lock', P) in commands
    assert SetPressure('vacuum_regulator', 0.0) not in commands
    assert SetPressure('pressure_regulator', 0.0) in commands


def test_queued_valve_commands_merge_into_one_request_each_line_with_its_last_state() -> None:
    # The safe state after a pinch's VENT of the left finger was still queued: one call, left
    # once (where it was first named) with its later HOLD.
    merged = valve_batch([SetValve('finger_left', V), SetValve('finger_right', H),
                          SetValve('finger_left', H), SetValve('actuator', V)])
    assert list(merged.items()) == [('finger_left', H), ('finger_right', H), ('actuator', V)]
    assert valve_batch([]) == {}


def test_a_command_the_interlock_refuses_is_never_emitted_and_the_behaviour_holds() -> None:
    import dataclasses
    slow = dataclasses.replace(RIG, safety=dataclasses.replace(RIG.safety,
                                                               max_cable_speed_m_s=0.001))
    pinch = PinchBehaviour(slow)
    # The first step already streams cable targets (the drives are armed during the pump-down):
    # refused there, none of that step's commands goes out, not even the vacuum setpoint.
    s = pinch.step(obs(0.0))
    assert not any(isinstance(c, MoveCable | SetPressure) for c in s.commands)
    assert s.commands == (StopCable('left'), StopCable('right'),
                          SetValve('finger_left', H), SetValve('finger_right', H))
    assert s.outcome is not None
    assert s.outcome.message == ('interlock refused a command: cable speed 5.0 mm/s for finger '
                                 'left is outside (0, 1.0] mm/s')
    assert s.event is Event.BEHAVIOUR_FAILED


def test_a_drive_lost_while_relaxing_is_skipped_at_once_and_named() -> None:
    release = ReleaseBehaviour(RIG)
    tensed = {'left': (0.01, 5.0, 0.004, False), 'right': (0.01, 5.0, 0.004, False)}
    release.step(obs(0.0, fingers=tensed))
    release.step(obs(0.1, fingers=tensed,
                     finger_links={'right': (Link.CONNECTING, 'receive failed')}))
    # The left cable gets home and the lines vent long before the 10 s relax timeout: the lost
    # right drive is no longer waited for, and the release fails naming it.
    s = release.step(obs(0.2, fingers={'left': (0.0, 0.0, 0.0, False),
                                       'right': (0.01, 5.0, 0.004, False)},
                         finger_links={'right': (Link.CONNECTING, 'receive failed')}))
    for step in range(3, 20):  # 0.3 .. 1.9 s: far inside the 10 s relax timeout
        if s.outcome is not None:
            break
        s = release.step(obs(step / 10.0,
                             finger_links={'right': (Link.CONNECTING, 'receive failed')}))
    assert s.outcome is not None
    assert not s.outcome.success
    assert 'finger right drive CONNECTING: receive failed: cable not relaxed' in (
        s.outcome.message)


def test_a_release_right_after_a_restart_waits_for_the_drives_first_readings() -> None:
    release = ReleaseBehaviour(RIG)
    no_drives = dataclasses.replace(obs(0.0), fingers={})
    assert release.step(no_drives).outcome is None
    assert release.step(dataclasses.replace(obs(0.2), fingers={})).outcome is None
    # The readings arrive within the observation timeout: the release relaxes both cables.
    s = release.step(obs(0.4, fingers={'left': (0.01, 5.0, 0.004, False),
                                       'right': (0.01, 5.0, 0.004, False)}))
    assert [c.finger for c in s.commands if isinstance(c, MoveCable)] == ['left', 'right']
