"""Characterization: fits against the sim's pure physics, whole runs on randomized rigs, bad input.

The randomized rigs' true values live in their ``sim:`` section; each test reads them only after
the fit (``_truth`` is called last). The reference values are the chamber mass balance's own
closed forms (tau = V / sum G, leak rate = |p0| G_leak / V), computed from the sim's inputs, not
from anything the engine produced.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from jamming_control.characterize.calibration import (
    calibration_from_results,
    dump_calibration,
    load_calibration,
    parse_calibration,
)
from jamming_control.characterize.engine import Results, run
from jamming_control.characterize.errors import (
    CalibrationError,
    CancelledError,
    CharacterizeError,
    FitError,
)
from jamming_control.characterize.fits import fit_leak, fit_step
from jamming_control.characterize.protocol import default_protocol
from jamming_control.characterize.report import write_report
from jamming_control.characterize.settle import SettleSettings
from jamming_control.characterize.sim_port import SimRigPort, randomized_description
from jamming_control.devices.pressure_sensor import RatiometricSensor
from jamming_sim.rig.pneumatics import Line, Regulator, Valve
from jamming_sim.rig.rig import Rig
from jamming_sim.rig_description import RigDescription

ROOT = Path(__file__).resolve().parents[3]
RIG_YAML = ROOT / 'config' / 'rig_sim.yaml'
SEEDS = (11, 22, 33)
RATE_HZ = 100.0  # physics rate of the whole-run tests (the pneumatics are integrated exactly)


def randomized_rig(seed: int) -> RigDescription:
    """The sim rig with every characterized value drawn away from nominal (fixed seed)."""
    return randomized_description(RIG_YAML, seed)


def _truth(rig: RigDescription) -> dict[str, dict[str, float]]:
    """The sim's true values (read only after a fit)."""
    sim = rig.sim
    assert sim is not None
    pn = sim.pneumatics
    out: dict[str, dict[str, float]] = {}
    for name, ch in pn.lines.items():
        g_in = ch.inlet_conductance_m3_s or pn.supply_conductance_m3_s
        g_ex = ch.exhaust_conductance_m3_s or pn.exhaust_conductance_m3_s
        g_l = ch.leak_conductance_m3_s
        out[name] = {'fill': ch.volume_m3 / (g_in + g_l), 'exhaust': ch.volume_m3 / (g_ex + g_l),
                     'leak_tau': ch.volume_m3 / g_l if g_l > 0 else math.inf,
                     'dead': pn.valve_switch_time_s}
    for name, f in sim.fingers.items():
        assert f.cable_stiffness_n_m is not None and f.cable_slack_m is not None
        assert f.friction_coefficient is not None
        out[name] = {'k': f.cable_stiffness_n_m, 'slack': f.cable_slack_m,
                     'mu': f.friction_coefficient}
    return out


def _sensor_pa(p: float, low: float, high: float) -> float:
    counts = min(1023, max(0, round(1023.0 * (0.1 + 0.8 * (p - low) / (high - low)))))
    return RatiometricSensor(low, high).counts_to_pa(counts)


def _line(volume: float, g_in: float, g_ex: float, g_leak: float) -> Line:
    return Line('l', 'vacuum', 'r', volume, g_in, g_ex, g_leak, Valve(0.01), Valve(0.01),
                101_325.0)


# ------------------------------------------------------------------ pure fits vs pure physics
@pytest.mark.parametrize('seed', SEEDS)
def test_a_fill_step_of_the_sim_chamber_gives_its_time_constant_within_5_percent(
        seed: int) -> None:
    rng = np.random.default_rng(seed)
    volume, g_in = rng.uniform(1e-5, 5e-5), rng.uniform(1e-5, 6e-5)
    g_leak = volume / rng.uniform(100.0, 1000.0)
    line = _line(volume, g_in, 5e-5, g_leak)
    reg = Regulator('r', 'vacuum', 0.1, 2e6, -100_000.0, setpoint_pa=-70_000.0,
                    outlet_pa=-70_000.0)
    dt, t, ts, ps = 0.002, 0.0, [], []
    line.inlet.command(True, 0.5)
    while t < 0.5 + 8.0 * volume / g_in:
        t += dt
        line.inlet.update(t)
        line.step(dt, reg.outlet_pa)
        if round(t / dt) % 25 == 0:  # 20 Hz like the valve board
            ts.append(t)
            ps.append(_sensor_pa(line.pressure_pa, -100_000.0, 0.0))
    fit = fit_step(ts, ps, 0.5)
    assert fit.tau_s == pytest.approx(volume / (g_in + g_leak), rel=0.05)
    assert abs(fit.dead_time_s - 0.01) <= 0.05  # one sample period


@pytest.mark.parametrize('seed', SEEDS)
def test_a_held_sim_chamber_gives_its_leak_rate_within_10_percent(seed: int) -> None:
    rng = np.random.default_rng(seed)
    volume = rng.uniform(1e-5, 5e-5)
    g_leak = volume / rng.uniform(100.0, 400.0)
    line = _line(volume, 3e-5, 5e-5, g_leak)
    line.pressure_pa = -85_000.0
    ts, ps = [], []
    for i in range(1, 8 * 20 + 1):
        line.step(0.05, 0.0)
        ts.append(i * 0.05)
        ps.append(_sensor_pa(line.pressure_pa, -100_000.0, 0.0))
    fit = fit_leak(ts, ps, RatiometricSensor(-100_000.0, 0.0).resolution_pa)
    assert fit.resolved
    p_start = -85_000.0 * math.exp(-0.05 * g_leak / volume)
    assert fit.rate_pa_s == pytest.approx(abs(p_start) * g_leak / volume, rel=0.10)


def test_a_leak_below_the_sensor_resolution_is_reported_as_an_upper_bound_not_a_value() -> None:
    ts = [0.05 * i for i in range(100)]
    ps = [_sensor_pa(-85_000.0 * math.exp(-t / 1e5), -100_000.0, 0.0) for t in ts]
    fit = fit_leak(ts, ps, 122.2)
    assert not fit.resolved
    assert math.isinf(fit.tau_leak_s)
    assert fit.rate_pa_s == pytest.approx(3 * 122.2 / ts[-1])


def test_fits_refuse_nan_samples_and_a_flat_record_with_the_reason() -> None:
    with pytest.raises(FitError, match='samples must be finite'):
        fit_step([0.0, 0.1, 0.2], [0.0, math.nan, 1.0], 0.0)
    with pytest.raises(FitError, match='no step seen'):
        fit_step([0.05 * i for i in range(40)], [-100.0] * 40, 0.5)
    with pytest.raises(FitError, match='magnitude rose'):
        fit_leak([0.1 * i for i in range(20)], [-50_000.0 - 100.0 * i for i in range(20)], 122.0)


# ------------------------------------------------------------------ whole runs
@pytest.fixture(scope='module')
def runs() -> dict[int, tuple[RigDescription, Results]]:
    out = {}
    for seed in SEEDS:
        desc = randomized_rig(seed)
        port = SimRigPort(Rig(desc, rate_hz=RATE_HZ))
        out[seed] = (desc, run(port, desc, default_protocol(desc)))
    return out


@pytest.mark.parametrize('seed', SEEDS)
def test_a_run_on_a_randomized_rig_recovers_every_time_constant_leak_and_mu(
        runs: dict[int, tuple[RigDescription, Results]], seed: int) -> None:
    desc, results = runs[seed]
    truth = _truth(desc)  # read only now, after the fits
    for line in results.lines:
        fill, _ = line.mean_tau('fill')
        ex, _ = line.mean_tau('exhaust')
        assert fill == pytest.approx(truth[line.name]['fill'], rel=0.05), line.name
        assert ex == pytest.approx(truth[line.name]['exhaust'], rel=0.05), line.name
        for step in line.steps:
            assert step.fit.tau_s == pytest.approx(truth[line.name][step.kind], rel=0.05)
        leak = line.leak.fit
        assert leak.resolved, line.name
        assert leak.tau_leak_s == pytest.approx(truth[line.name]['leak_tau'], rel=0.10)
        true_rate = abs(leak.p0_pa) / truth[line.name]['leak_tau']
        assert leak.rate_pa_s == pytest.approx(true_rate, rel=0.10)
    for finger in results.fingers:
        t = truth[finger.name]
        assert finger.friction.mu == pytest.approx(t['mu'], rel=0.10), finger.name
        assert finger.cable.stiffness_n_m == pytest.approx(t['k'], rel=0.05)
        assert finger.cable.slack_m == pytest.approx(t['slack'], abs=0.1e-3)


@pytest.mark.parametrize('seed', SEEDS)
def test_a_run_through_the_emulated_turnbuckle_drives_recovers_slack_stiffness_and_mu(
        seed: int) -> None:
    # The drives as over ROS: the sim's ODrive axis moved like the turnbuckle node moves it,
    # each point read once the drive settled.
    desc = randomized_rig(seed)
    port = SimRigPort(Rig(desc, rate_hz=RATE_HZ), drive=True)
    results = run(port, desc, default_protocol(desc, lines=[]))
    truth = _truth(desc)  # read only now, after the fits
    for finger in results.fingers:
        t = truth[finger.name]
        assert finger.friction.mu == pytest.approx(t['mu'], rel=0.03), finger.name
        assert finger.cable.stiffness_n_m == pytest.approx(t['k'], rel=0.01)
        assert finger.cable.slack_m == pytest.approx(t['slack'], abs=0.02e-3)


def test_points_read_as_soon_as_each_drive_move_ends_miss_the_slack_and_mu() -> None:
    # What the ROS port did before it waited for the drive to settle: the torque estimate
    # still carries the rotor's transient (seed 11: slack 0.15 mm long on both fingers, mu
    # 8 % and 13 % high).
    desc = randomized_rig(SEEDS[0])
    hasty = SettleSettings(window_s=0.02, tension_tol_n=100.0, travel_tol_m=1.0)
    results = run(SimRigPort(Rig(desc, rate_hz=RATE_HZ), drive=True, settle=hasty), desc,
                  default_protocol(desc, lines=[]))
    truth = _truth(desc)
    for finger in results.fingers:
        assert finger.cable.slack_m > truth[finger.name]['slack'] + 0.1e-3, finger.name
    assert max(abs(f.friction.mu / truth[f.name]['mu'] - 1.0) for f in results.fingers) > 0.05


def test_a_run_writes_a_report_plots_and_a_calibration_the_validator_accepts(
        runs: dict[int, tuple[RigDescription, Results]], tmp_path: Path) -> None:
    desc, results = runs[SEEDS[0]]
    written = write_report(results, tmp_path / 'out')
    names = sorted(p.name for p in written)
    assert 'characterization.md' in names and 'calibration.yaml' in names
    assert {f'line_{n}.png' for n in desc.lines} <= set(names)
    assert {f'finger_{n}.png' for n in desc.fingers} <= set(names)
    for p in written:
        if p.suffix == '.png':
            assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = (tmp_path / 'out' / 'characterization.md').read_text()
    assert '| finger_left | fill |' in text
    cal = load_calibration(tmp_path / 'out' / 'calibration.yaml', desc)
    assert set(cal.lines) == set(desc.lines) and set(cal.fingers) == set(desc.fingers)
    assert cal.fingers['left'].friction_coefficient == results.fingers[0].friction.mu
    assert not list(tmp_path.glob('.characterize-*'))


# ------------------------------------------------------------------ bad input
def _calibration(runs: dict[int, tuple[RigDescription, Results]]) -> dict[str, Any]:
    _, results = runs[SEEDS[0]]
    data: dict[str, Any] = yaml.safe_load(dump_calibration(calibration_from_results(results)))
    return data


def test_a_calibration_of_another_rig_is_refused_with_both_names(
        runs: dict[int, tuple[RigDescription, Results]]) -> None:
    desc = runs[SEEDS[0]][0]
    data = _calibration(runs)
    data['rig'] = 'other_grasper'
    with pytest.raises(CalibrationError, match="measured on 'other_grasper', not on "
                                               "'jamming_grasper_sim'"):
        parse_calibration(data, desc, 'cal.yaml')
    data = _calibration(runs)
    data['lines']['thumb'] = copy.deepcopy(data['lines']['lock'])
    with pytest.raises(CalibrationError, match=r"lines\.thumb: the rig has no line 'thumb'"):
        parse_calibration(data, desc, 'cal.yaml')


@pytest.mark.parametrize(('path', 'value', 'message'), [
    (('lines', 'lock', 'fill_time_constant_s'), float('nan'),
     r'lines.lock.fill_time_constant_s: expected a finite number in \(0, 600\]'),
    (('lines', 'lock', 'exhaust_time_constant_s'), -0.4,
     r'lines.lock.exhaust_time_constant_s: expected a finite number in \(0, 600\]'),
    (('fingers', 'left', 'friction_coefficient'), -0.5,
     r'fingers.left.friction_coefficient: expected a finite number in \(0, 2\]'),
    (('fingers', 'left', 'cable_stiffness_n_m'), float('inf'),
     r'fingers.left.cable_stiffness_n_m: expected a finite number'),
    (('lines', 'actuator', 'kind'), 'vacuum', r'lines.actuator.kind: expected pressure'),
])
def test_a_calibration_with_nan_negative_or_wrong_values_is_refused(
        runs: dict[int, tuple[RigDescription, Results]], path: tuple[str, ...], value: object,
        message: str) -> None:
    data = _calibration(runs)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(CalibrationError, match=message):
        parse_calibration(data, runs[SEEDS[0]][0], 'cal.yaml')


def _assert_safe(rig: Rig) -> None:
    for name in rig.description.lines:
        assert abs(rig.chamber_pressure(name)) < 2_000.0, name
        line = rig.pneumatics.lines[name]
        assert line.exhaust.is_open and not line.inlet.is_open
    for f in rig.fingers:
        assert f.tension_n == 0.0


def test_a_cancelled_run_leaves_the_rig_vented_cables_slack_and_writes_nothing(
        tmp_path: Path) -> None:
    desc = randomized_rig(SEEDS[1])
    rig = Rig(desc, rate_hz=RATE_HZ)
    port = SimRigPort(rig)
    seen: list[str] = []

    def progress(what: str, _frac: float) -> None:
        seen.append(what)

    def cancelled() -> bool:  # cancel once the first finger is jammed and pulling
        return any('jam at' in w for w in seen) and rig.fingers[0].tension_n > 5.0

    out = tmp_path / 'out'
    with pytest.raises(CancelledError, match='cancelled during finger left sweep'):
        results = run(port, desc, default_protocol(desc), progress, cancelled)
        write_report(results, out)
    _assert_safe(rig)
    assert not out.exists()


def test_a_device_lost_mid_protocol_stops_the_run_safe_with_its_name(tmp_path: Path) -> None:
    desc = randomized_rig(SEEDS[2])
    rig = Rig(desc, rate_hz=RATE_HZ)
    port = SimRigPort(rig)

    def progress(what: str, _frac: float) -> None:
        if 'vent step 2/3' in what:
            port.lost.add('vacuum_regulator')

    with pytest.raises(CharacterizeError, match='vacuum_regulator: device lost'):
        run(port, desc, default_protocol(desc), progress)
    _assert_safe(rig)


def test_a_protocol_naming_an_unknown_line_or_finger_is_refused_before_anything_moves() -> None:
    desc = randomized_rig(SEEDS[0])
    with pytest.raises(CharacterizeError, match="unknown line 'thumb'; lines: finger_left"):
        default_protocol(desc, lines=['thumb'])
    with pytest.raises(CharacterizeError, match="unknown finger 'middle'; fingers: left, right"):
        default_protocol(desc, fingers=['middle'])
