"""The regulator emulator at the byte level (no driver involved)."""

from __future__ import annotations

import math

import pytest
from jamming_sim.emulators.alicat import AlicatEmulator
from jamming_sim.errors import EmulatorError


def test_a_poll_answers_a_data_frame() -> None:
    emu = AlicatEmulator()
    assert emu.receive(b'A\r', 0.0) == b'A +000.00 +000.00\r'
    assert emu.receive(b'a\r', 0.0) == b'A +000.00 +000.00\r'  # not case-sensitive


def test_setpoints_holds_and_rejections_answer_as_the_device_does() -> None:
    emu = AlicatEmulator(range_low=-14.5, range_high=15.0)
    assert emu.receive(b'AS-5.5\r', 0.0) == b'A +000.00 -005.50\r'
    assert emu.receive(b'AHC\r', 0.0) == b'A +000.00 -005.50 HLD\r'
    assert emu.receive(b'AC\r', 0.0) == b'A +000.00 -005.50\r'
    assert emu.receive(b'AS99\r', 0.0) == b'A ?\r'
    assert emu.receive(b'ASabc\r', 0.0) == b'A ?\r'
    assert emu.receive(b'ALS 2\r', 0.0) == b'A +002.00 +002.00 10 PSIG\r'


def test_unsupported_commands_and_other_units_get_silence() -> None:
    emu = AlicatEmulator()
    assert emu.receive(b'AXYZ\r', 0.0) == b''
    assert emu.receive(b'B\r', 0.0) == b''
    assert AlicatEmulator(supports_ls=False).receive(b'ALS 1\r', 0.0) == b''


def test_the_integer_form_commands_a_fraction_of_full_scale() -> None:
    emu = AlicatEmulator(range_low=0.0, range_high=30.0)
    assert emu.receive(b'A32000\r', 0.0) == b'A +000.00 +015.00\r'  # 32000/64000 * 30 psi


def test_the_pressure_follows_the_setpoint_with_a_first_order_lag() -> None:
    emu = AlicatEmulator(time_constant_s=0.2)
    emu.receive(b'AS-10\r', 0.0)
    emu.tick(0.2)  # one time constant: 1 - exp(-1) = 63.2 %
    assert emu.state().pressure_gauge_pa == pytest.approx(
        -10.0 * (1.0 - math.exp(-1.0)) * 6894.757293168361)


def test_a_hold_freezes_the_pressure() -> None:
    emu = AlicatEmulator(time_constant_s=0.1)
    emu.receive(b'AS-10\r', 0.0)
    emu.tick(0.1)
    held = emu.receive(b'AHP\r', 0.1)
    emu.tick(1.0)
    assert emu.receive(b'A\r', 1.0) == held


def test_the_sim_can_drive_the_measured_pressure() -> None:
    emu = AlicatEmulator(unit_label='kPa', range_low=-90.0, range_high=0.0)
    emu.set_pressure_source(lambda now, state: -1000.0 * now)
    emu.set_extra_status(('OPL',))
    assert emu.receive(b'A\r', 42.5) == b'A -042.50 +000.00 OPL\r'
    assert emu.state().pressure_gauge_pa == pytest.approx(-42_500.0)


def test_pressure_beyond_the_range_shows_pov() -> None:
    emu = AlicatEmulator(range_low=-10.0, range_high=0.0, initial_pressure=-12.0)
    assert emu.receive(b'A\r', 0.0) == b'A -012.00 +000.00 POV\r'


def test_the_column_table_describes_the_frame() -> None:
    rows = AlicatEmulator().receive(b'A??D*\r', 0.0).split(b'\r')
    assert rows[0].startswith(b'A D00 ID_ NAME')
    assert rows[2].split()[:4] == [b'A', b'D02', b'006', b'Gauge']
    assert rows[2].endswith(b'PSIG')


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(EmulatorError, match="unit_id must be one letter, got '1'"):
        AlicatEmulator('1')
    with pytest.raises(EmulatorError, match='range_low 5 must be below range_high 0'):
        AlicatEmulator(range_low=5, range_high=0)
