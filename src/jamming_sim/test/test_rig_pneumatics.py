"""Open-loop checks of the simulated pneumatics against closed forms written out here."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from jamming_sim.errors import RigConfigError
from jamming_sim.rig import Rig
from jamming_sim.rig_description import RigDescription, load_rig_description

CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'rig_sim.yaml'


def description(**object_changes: object) -> RigDescription:
    """config/rig_sim.yaml, optionally with the sim object changed."""
    desc = load_rig_description(CONFIG)
    assert desc.sim is not None
    if not object_changes:
        return desc
    obj = dataclasses.replace(desc.sim.object, **object_changes)
    return dataclasses.replace(desc, sim=dataclasses.replace(desc.sim, object=obj))


VOLUME = 2.0e-5          # finger_left chamber, m^3 (config/rig_sim.yaml)
G_IN = 3.0e-5            # supply conductance, m^3/s
G_EX = 5.0e-5            # exhaust conductance, m^3/s
G_LEAK = 1.0e-9          # finger_left leak, m^3/s
TAU_REG = 0.1            # regulator time constant, s
T_SWITCH = 0.01          # valve switching time, s
RATE = 1000.0


def settled_vacuum_rig(setpoint: float = -85_000.0) -> Rig:
    rig = Rig(description(), rate_hz=RATE)
    rig.command_regulator('vacuum_regulator', setpoint)
    rig.run_for(3.0)  # 30 regulator time constants, inlet still closed
    return rig


def test_a_regulator_step_reaches_95_percent_after_three_time_constants_not_before() -> None:
    rig = Rig(description(), rate_hz=RATE)
    rig.command_regulator('vacuum_regulator', -20_000.0)
    rig.run_for(2.5 * TAU_REG)
    assert rig.regulator_reading('vacuum_regulator') > 0.95 * -20_000.0
    rig.run_for(0.5 * TAU_REG)
    # First order: 1 - exp(-3) = 95.02 % after 3 tau.
    assert rig.regulator_reading('vacuum_regulator') == pytest.approx(
        -20_000.0 * (1.0 - math.exp(-3.0)), rel=2e-3)


def test_a_vacuum_step_into_a_chamber_reaches_95_percent_in_three_fill_time_constants() -> None:
    rig = settled_vacuum_rig()
    tau = VOLUME / G_IN  # 0.667 s: isothermal chamber filled through a linear conductance
    rig.command_line('finger_left', True, False)
    rig.run_for(T_SWITCH + 2.5 * tau)
    assert rig.chamber_pressure('finger_left') > 0.95 * -85_000.0
    rig.run_for(0.5 * tau)
    assert rig.chamber_pressure('finger_left') <= 0.95 * -85_000.0
    assert rig.chamber_pressure('finger_left') == pytest.approx(
        -85_000.0 * (1.0 - math.exp(-3.0)), rel=2e-3)


def test_a_valve_does_not_pass_flow_before_its_switching_time() -> None:
    rig = settled_vacuum_rig()
    rig.command_line('finger_left', True, False)
    rig.run_for(0.5 * T_SWITCH)
    assert rig.chamber_pressure('finger_left') == 0.0
    rig.run_for(T_SWITCH)
    assert rig.chamber_pressure('finger_left') < 0.0


def test_a_vented_line_settles_to_ambient() -> None:
    rig = settled_vacuum_rig()
    rig.command_line('finger_left', True, False)
    rig.run_for(5.0)
    assert rig.chamber_pressure('finger_left') < -80_000.0
    rig.command_line('finger_left', False, True)
    tau = VOLUME / (G_EX + G_LEAK)  # 0.4 s
    rig.run_for(12.0 * tau)
    assert abs(rig.chamber_pressure('finger_left')) < 85_000.0 * math.exp(-11.0)
    assert rig.snapshot().chamber_absolute_pa[0] == pytest.approx(101_325.0, abs=1.0)


def test_a_leak_shows_as_exponential_decay_while_both_valves_hold() -> None:
    rig = settled_vacuum_rig()
    rig.command_line('finger_left', True, False)
    rig.run_for(8.0)
    rig.command_line('finger_left', False, False)
    rig.run_for(0.1)
    start = rig.chamber_pressure('finger_left')
    rig.pneumatics.lines['finger_left'].extra_leak_m3_s = 1.0e-7
    rig.run_for(10.0)
    tau = VOLUME / (1.0e-7 + G_LEAK)  # 198 s
    assert rig.chamber_pressure('finger_left') == pytest.approx(
        start * math.exp(-10.0 / tau), rel=1e-3)
    assert rig.chamber_pressure('finger_left') > start + 4_000.0  # visibly decayed
    assert rig.regulator_reading('vacuum_regulator') == pytest.approx(-85_000.0, abs=1.0)


def test_a_vacuum_regulator_never_pulls_below_its_pumps_ultimate_pressure() -> None:
    rig = settled_vacuum_rig(-150_000.0)
    # Ultimate absolute pressure of the pump, 1 kPa (PneumaticParams default).
    assert rig.regulator_reading('vacuum_regulator') == pytest.approx(-(101_325.0 - 1_000.0),
                                                                      abs=1.0)
    rig.command_regulator('vacuum_regulator', 20_000.0)
    rig.run_for(2.0)
    assert rig.regulator_reading('vacuum_regulator') == pytest.approx(0.0, abs=1.0)


def test_an_unknown_line_is_refused_with_the_known_names() -> None:
    rig = Rig(description(), rate_hz=RATE)
    with pytest.raises(RigConfigError, match=r"unknown line 'finger_middle'; lines: finger_left"):
        rig.command_line('finger_middle', True, False)
