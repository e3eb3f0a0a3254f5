"""The calibration in the mode manager's loop, on the pure simulated rig (virtual time).

Each rig here has finger lines faster or slower than the nominal 20 mL through 3e-5 m^3/s (0.67 s):
it is characterized first (:func:`calibration_helpers.characterized`, the real protocol on the
pure sim), and the stack then runs with that calibration (``with_calibration``) or with nominal
values, through :class:`jamming_control.characterize.sim_loop.SimLoop` (what the mode manager
does each tick, against the sim). Leak references: a held chamber loses ``G |p| / V`` Pa/s
through a leak of conductance G, with V, G from the sim's truth, read only after the estimate.
"""

from __future__ import annotations

import math
import re

import pytest
from calibration_helpers import characterized, rig_with_finger_lines
from jamming_control.characterize.leak import FAULT, OK, WARN
from jamming_control.characterize.sim_loop import SimLoop
from jamming_control.modes.behaviours import (
    FaultMonitor,
    JamBehaviour,
    PinchBehaviour,
    safe_state_commands,
)
from jamming_control.modes.calibrated_timing import CalibratedRig, with_calibration
from jamming_control.modes.machine import Mode
from jamming_control.modes.observation import SetValve, ValveState
from jamming_sim.rig.faults import FaultInjector
from jamming_sim.rig.rig import Rig
from jamming_sim.rig_description import RigDescription

RATE_HZ = 250.0  # physics rate of the loops (the pneumatics are integrated exactly)
#: A leak opened mid-hold is flagged within this long (about one estimator window of 3 s) ...
DETECT_WITHIN_S = 3.0
#: ... and one that loses the hold within the fault horizon faults after one more window.
FAULT_WITHIN_S = 6.0

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def fast() -> tuple[RigDescription, CalibratedRig]:
    """Finger lines of 12 mL through 5e-5 m^3/s: 0.24 s, 2.8 x faster than nominal."""
    desc = rig_with_finger_lines(0.6, 5.0e-5)
    return desc, with_calibration(desc, characterized(desc))


@pytest.fixture(scope='module')
def slow() -> tuple[RigDescription, CalibratedRig]:
    """Finger lines of 30 mL through 2e-5 m^3/s: 1.5 s, 2.25 x slower than nominal."""
    desc = rig_with_finger_lines(1.5, 2.0e-5)
    return desc, with_calibration(desc, characterized(desc))


def _loop(desc: RigDescription, noise_pa: float = 0.0) -> SimLoop:
    return SimLoop(Rig(desc, rate_hz=RATE_HZ), chamber_noise_pa=noise_pa, seed=3)


# ------------------------------------------------------------------ timeouts and the pinch
def test_on_a_slower_rig_the_nominal_jam_times_out_and_the_calibrated_jam_succeeds(
        slow: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = slow
    nominal, _, _ = _loop(desc).run(JamBehaviour(desc), FaultMonitor(desc))
    assert nominal is not None and not nominal.success
    assert re.search(r'vacuum on finger_left reached -\d+\.\d kPa of -85\.0 kPa target within '
                     r'5\.0 s timeout', nominal.message)
    jam = JamBehaviour(calibrated)
    outcome, fault, seconds = _loop(desc).run(jam, FaultMonitor(calibrated))
    assert fault is None and outcome is not None and outcome.success, outcome
    assert outcome.final_mode is Mode.JAMMED
    assert 5.0 < seconds < jam.timeout_s


def test_on_a_faster_rig_the_calibrated_jam_timeout_is_shorter_than_nominal_and_holds(
        fast: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = fast
    jam = JamBehaviour(calibrated)
    assert jam.timeout_s < desc.behaviour.jam_timeout_s
    outcome, _, seconds = _loop(desc).run(jam, FaultMonitor(calibrated))
    assert outcome is not None and outcome.success and seconds < jam.timeout_s / 2.0


def _pinch_seconds(desc: RigDescription, stack: RigDescription) -> float:
    outcome, fault, seconds = _loop(desc).run(PinchBehaviour(stack), FaultMonitor(stack))
    assert fault is None, fault
    assert outcome is not None and outcome.success, outcome
    assert outcome.final_mode is Mode.GRASP_HOLD
    return seconds


def test_the_calibrated_pinch_never_fails_on_the_slower_rig(
        slow: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = slow
    _pinch_seconds(desc, calibrated)


def test_with_the_calibration_the_pinch_is_faster_on_a_faster_rig(
        fast: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = fast
    nominal = _pinch_seconds(desc, desc)
    assert _pinch_seconds(desc, calibrated) < nominal - 0.1


# ------------------------------------------------------------------ leaks
def _jammed(desc: RigDescription, stack: RigDescription, monitor: FaultMonitor,
            noise_pa: float = 0.0) -> tuple[SimLoop, dict[str, float]]:
    loop = _loop(desc, noise_pa)
    outcome, fault, _ = loop.run(JamBehaviour(stack), monitor)
    assert fault is None and outcome is not None and outcome.success, outcome
    return loop, dict(outcome.holds)


def _true_rate(loop: SimLoop, line: str) -> float:
    chamber = loop.rig.pneumatics.lines[line]  # the sim's truth, read after the estimate
    g = chamber.leak_conductance_m3_s + chamber.extra_leak_m3_s
    return abs(chamber.pressure_pa) * g / chamber.volume_m3


def test_a_leak_opened_mid_hold_is_flagged_within_3_s_with_its_rate_within_20_percent(
        fast: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = fast
    monitor = FaultMonitor(calibrated)
    loop, holds = _jammed(desc, calibrated, monitor)
    fault, _ = loop.hold(monitor, holds, 10.0, until=WARN)
    assert fault is None and monitor.leaks['finger_left'].level == OK
    volume = loop.rig.pneumatics.lines['finger_left'].volume_m3
    FaultInjector(loop.rig).apply('finger_left', 'leak', volume / 20.0)  # tau_leak 20 s
    fault, flagged_after = loop.hold(monitor, holds, 10.0, until=WARN)
    assert fault is None and flagged_after <= DETECT_WITHIN_S
    got = monitor.leaks['finger_left']
    assert got.level == WARN and got.cause == 'leak', got.message
    assert monitor.leaks['finger_right'].level == OK
    loop.hold(monitor, holds, 3.0)  # a whole window after the leak opened
    got = monitor.leaks['finger_left']
    assert got.rate_pa_s == pytest.approx(_true_rate(loop, 'finger_left'), rel=0.20)
    # The open inlet feeds it: the line settles short of the target but stays jammed.
    assert math.isinf(got.time_to_lose_s)
    assert 'the regulator keeps it above the lose level' in got.message


def test_a_leak_that_loses_a_line_held_on_closed_valves_faults_with_its_rate_and_time(
        fast: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = fast
    monitor = FaultMonitor(calibrated)
    loop, holds = _jammed(desc, calibrated, monitor)
    loop.execute([SetValve('finger_left', ValveState.HOLD)])  # a direct HOLD keeps the target
    loop.hold(monitor, holds, 4.0)
    assert monitor.leaks['finger_left'].level == OK, monitor.leaks['finger_left'].message
    volume = loop.rig.pneumatics.lines['finger_left'].volume_m3
    # 850 Pa/s at 85 kPa: the line would be unjammed (60 kPa) in about 30 s.
    FaultInjector(loop.rig).apply('finger_left', 'leak', volume / 100.0)
    _, flagged = loop.hold(monitor, holds, 20.0, until=FAULT)
    assert flagged <= DETECT_WITHIN_S
    fault, after = loop.hold(monitor, holds, 20.0)
    assert fault is not None and flagged + after <= FAULT_WITHIN_S
    assert 'hold band' not in fault.reason  # found before the line left its hold band
    found = re.search(r'finger_left: leak of (\S+) Pa/s \(\S+ x baseline \S+ Pa/s\) loses the '
                      r'hold \(\|p\| < 60000 Pa\) in (\d+) s', fault.reason)
    assert found, fault.reason
    assert float(found.group(1)) == pytest.approx(_true_rate(loop, 'finger_left'), rel=0.20)
    assert fault.commands == safe_state_commands(calibrated)


def test_a_regulator_that_stopped_is_named_and_not_taken_for_a_leak(
        fast: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = fast
    monitor = FaultMonitor(calibrated)
    loop, holds = _jammed(desc, calibrated, monitor)
    loop.hold(monitor, holds, 4.0)
    regulator = desc.lines['finger_left'].regulator
    loop.rig.pneumatics.regulators[regulator].supply_limit_pa = -40_000.0  # the pump weakens
    fault, _ = loop.hold(monitor, holds, 10.0)
    assert fault is not None
    # The chamber leaves its hold band within the fault debounce: the band check names the
    # regulator (its own sensor is off its setpoint), not a leak.
    assert re.fullmatch(
        r'vacuum on finger_left drifted to -\d+\.\d kPa, outside the 10\.0 kPa hold band around '
        r'-85\.0 kPa: its regulator reads -\d+\.\d kPa: the regulator stopped regulating \(the '
        r'chamber follows it\), not a leak: check the regulator and its supply; vacuum on '
        r'finger_right .*not a leak: check the regulator and its supply', fault.reason)
    assert all(a.cause == 'regulator' for a in monitor.leaks.values()), monitor.leaks


def test_a_noisy_jammed_hold_without_a_leak_raises_no_alarm_for_a_minute(
        fast: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = fast
    monitor = FaultMonitor(calibrated)
    loop, holds = _jammed(desc, calibrated, monitor, noise_pa=150.0)
    levels: set[str] = set()
    t0 = loop.t_s
    while loop.t_s - t0 < 60.0:
        fault, _ = loop.hold(monitor, holds, 1.0)
        assert fault is None, fault.reason
        levels |= {a.level for a in monitor.leaks.values()}
    assert levels == {OK}
    assert FAULT not in levels


def test_a_calibrated_pinch_that_lifts_before_its_lines_settled_raises_no_leak_alarm(
        fast: tuple[RigDescription, CalibratedRig]) -> None:
    desc, calibrated = fast
    monitor = FaultMonitor(calibrated)
    loop = _loop(desc, noise_pa=150.0)
    outcome, fault, _ = loop.run(PinchBehaviour(calibrated), monitor)
    assert fault is None and outcome is not None and outcome.success, outcome
    levels: set[str] = set()
    for _ in range(30):  # the holds began while the lines still settled onto the target
        fault, _ = loop.hold(monitor, dict(outcome.holds), 1.0)
        assert fault is None, fault.reason
        levels |= {a.level for a in monitor.leaks.values()}
    assert levels == {OK}, {n: a.message for n, a in monitor.leaks.items()}
