"""The hold monitor's leak watch on synthetic traces (pure, fast), and its /diagnostics entries.

Traces: the sim's own chamber physics (``jamming_sim.rig.pneumatics.Line``, integrated exactly)
fed by a regulator at the setpoint, sampled at the valve board's 20 Hz with Gaussian noise on
both sensors and the chamber sensor's 10-bit quantization. The calibration given to the monitor
is the one that chamber has (V / (G_in + G_leak), G_leak / G_in, G_leak |p| / V), computed here.
"""

from __future__ import annotations

import numpy as np
import pytest
from calibration_helpers import calibration, line_entry, sim_rig
from diagnostic_msgs.msg import DiagnosticStatus
from jamming_control.characterize.leak import OK, WARN
from jamming_control.devices.pressure_sensor import RatiometricSensor
from jamming_control.modes.behaviours import FaultMonitor
from jamming_control.modes.calibrated_timing import with_calibration
from jamming_control.modes.observation import LineObservation, Observation, ValveState
from jamming_control.nodes.mode_manager_calibration import leak_diagnostics
from jamming_sim.rig.pneumatics import Line, Valve
from jamming_sim.rig_description import RigDescription

SENSOR = RatiometricSensor(-100_000.0, 0.0)
VOLUME, G_IN, G_LEAK = 2.0e-5, 3.0e-5, 2.0e-5 / 2000.0  # nominal chamber, tau_leak 2000 s
TARGET = -85_000.0
LINES = ('finger_left', 'finger_right')


def _counts(p: float) -> float:
    counts = min(1023, max(0, round(1023.0 * (0.1 + 0.8 * (p + 100_000.0) / 100_000.0))))
    return SENSOR.counts_to_pa(counts)


def _calibrated(rig: RigDescription) -> RigDescription:
    settled = TARGET * G_IN / (G_IN + G_LEAK)
    entries = {n: line_entry(rig, n, VOLUME / (G_IN + G_LEAK), 0.4, offset_pa=TARGET - settled,
                             leak_pa_s=85_000.0 * G_LEAK / VOLUME, leak_ratio=G_LEAK / G_IN)
               for n in LINES}
    return with_calibration(rig, calibration(rig, entries))


class _Trace:
    """Two held finger lines fed at TARGET, sampled with noise (see the module docstring)."""

    def __init__(self, seed: int, chamber_noise_pa: float, regulator_noise_pa: float) -> None:
        self.lines = {n: Line(n, 'vacuum', 'r', VOLUME, G_IN, 5e-5, G_LEAK, Valve(0.01),
                              Valve(0.01), 101_325.0) for n in LINES}
        for line in self.lines.values():
            line.inlet.is_open = True
            line.pressure_pa = TARGET * G_IN / (G_IN + G_LEAK)
        self.rng = np.random.default_rng(seed)
        self.noise = (chamber_noise_pa, regulator_noise_pa)
        self.t = 0.0

    def tick(self, dt: float = 0.05) -> tuple[Observation, dict[str, float]]:
        self.t += dt
        obs, regulators = {}, {}
        for name, line in self.lines.items():
            line.step(dt, TARGET)
            chamber = line.pressure_pa + self.rng.normal(0.0, self.noise[0])
            obs[name] = LineObservation(_counts(chamber), ValveState.PRESSURIZE)
            regulators[name] = TARGET + float(self.rng.normal(0.0, self.noise[1]))
        return Observation(self.t, obs, {}), regulators


@pytest.mark.parametrize('calibrated', [True, False], ids=['calibrated', 'nominal'])
def test_a_noisy_10_minute_hold_without_a_leak_raises_no_alarm(calibrated: bool) -> None:
    rig = sim_rig()
    stack = _calibrated(rig) if calibrated else rig
    monitor = FaultMonitor(stack)
    trace = _Trace(seed=7, chamber_noise_pa=150.0, regulator_noise_pa=50.0)
    holds = dict.fromkeys(LINES, TARGET)
    worst = 0.0
    for _ in range(20 * 600):  # 10 min at the board's 20 Hz
        obs, regulators = trace.tick()
        fault = monitor.check(obs, holds, regulators)
        assert fault is None, fault.reason
        assert {a.level for a in monitor.leaks.values()} <= {OK}, monitor.leaks
        worst = max([worst, *(a.rate_pa_s for a in monitor.leaks.values())])
    assert set(monitor.leaks) == set(LINES)
    if calibrated:  # the estimate stays near the 42.5 Pa/s baseline, well under the floor
        floor = 3.0 * SENSOR.resolution_pa / (VOLUME / G_IN)
        assert worst < floor


def test_the_diagnostics_show_each_lines_rate_against_its_calibrated_baseline() -> None:
    rig = sim_rig()
    stack = _calibrated(rig)
    monitor = FaultMonitor(stack)
    trace = _Trace(seed=1, chamber_noise_pa=0.0, regulator_noise_pa=0.0)
    holds = {'finger_left': TARGET}  # the right finger line does not hold
    for _ in range(100):
        obs, regulators = trace.tick()
        monitor.check(obs, holds, regulators)
    trace.lines['finger_left'].extra_leak_m3_s = VOLUME / 20.0  # tau_leak 20 s: 4.2 kPa/s
    for _ in range(100):
        obs, regulators = trace.tick()
        monitor.check(obs, holds, regulators)
    statuses = {s.name: s for s in leak_diagnostics('mode_manager', monitor, stack)}
    assert set(statuses) == {f'mode_manager: leak {name}' for name, spec in rig.lines.items()
                             if spec.sensor is not None}  # every line with a chamber sensor
    left = statuses['mode_manager: leak finger_left']
    assert left.level == DiagnosticStatus.WARN and monitor.leaks['finger_left'].level == WARN
    values = {kv.key: kv.value for kv in left.values}
    true_rate = abs(trace.lines['finger_left'].pressure_pa) * (G_LEAK + VOLUME / 20.0) / VOLUME
    assert float(values['leak_rate_pa_s']) == pytest.approx(true_rate, rel=0.20)
    assert values['calibrated_baseline'] == '42.5 Pa/s at -85.0 kPa'
    assert values['cause'] == 'leak' and values['time_to_lose_hold_s'] == 'inf'
    right = statuses['mode_manager: leak finger_right']
    assert (right.level, right.message) == (DiagnosticStatus.OK, 'not holding')
    nominal = leak_diagnostics('mode_manager', FaultMonitor(rig), rig)
    assert {kv.value for s in nominal for kv in s.values} == {'unknown (no calibration)'}
