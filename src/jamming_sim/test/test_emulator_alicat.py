"""The regulator emulator at the byte level (no driver involved)."""

from __future__ import annotations

import math
import re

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


# Reply lines captured from real controllers (GraysonBellamy/alicatlib tests/fixtures/responses:
# ve_v10.txt, manufacturing_info_mc.txt, loop_control_variable_mc.txt, full_scale_mc.txt,
# valve.py VD note), reduced to their shape: the emulator must answer in the same shape.
VE_SHAPE = re.compile(rb'^A   \d+v\d\d\.\d-R\d\d [A-Z][a-z]{2} [ \d]\d \d{4},\d\d:\d\d:\d\d\r$')
M_ROW_SHAPE = re.compile(rb'^A  M(\d\d) (.*)$')


def test_ve_answers_in_the_shape_of_a_real_10v20_controller() -> None:
    reply = AlicatEmulator().receive(b'AVE\r', 0.0)
    assert VE_SHAPE.match(reply), reply
    assert reply == b'A   10v20.0-R24 Jan  9 2025,15:04:07\r'


def test_manufacturing_info_has_ten_labelled_rows_m00_to_m09_like_real_devices() -> None:
    rows = AlicatEmulator(model='PC-15PSIG-D').receive(b'A??M*\r', 0.0).split(b'\r')[:-1]
    matches = [M_ROW_SHAPE.match(row) for row in rows]
    assert all(matches), rows
    assert [int(m.group(1)) for m in matches if m] == list(range(10))
    assert rows[0] == b'A  M00 ALICAT SCIENTIFIC'
    assert rows[4] == b'A  M04 Model Number PC-15PSIG-D'
    assert rows[9] == b'A  M09 Software Revision 10v20.0-R24'


@pytest.mark.parametrize(('label', 'code'), [('kPa', 4), ('mbar', 6), ('BARG', 7), ('PSIG', 10),
                                             ('PA', 2)])
def test_the_column_table_carries_alicats_unit_codes(label: str, code: int) -> None:
    rows = AlicatEmulator(unit_label=label, range_low=-1.0, range_high=1.0).receive(
        b'A??D*\r', 0.0).split(b'\r')
    assert rows[2].split()[-3:] == [f'{code:03d}'.encode(), b'02', label.encode()]


def test_an_absolute_controller_reports_statistics_2_and_34() -> None:
    rows = AlicatEmulator(unit_label='PSIA', range_low=0.0, range_high=30.0).receive(
        b'A??D*\r', 0.0).split(b'\r')
    assert rows[2].split()[2:5] == [b'002', b'Abs', b'Press']
    assert rows[3].split()[2:6] == [b'034', b'Abs', b'Press', b'Setpt']
    assert AlicatEmulator(unit_label='PSIA', range_low=0.0, range_high=30.0).receive(
        b'AR122\r', 0.0) == b'A   122 = 34\r'


def test_fpf_lv_vd_and_r122_answer_like_the_real_replies() -> None:
    emu = AlicatEmulator(range_low=-14.5, range_high=15.0)
    assert emu.receive(b'AFPF 6\r', 0.0) == b'A +015.00 10 PSIG\r'  # <uid> <value> <code> <label>
    assert emu.receive(b'AFPF 99\r', 0.0) == b'A ?\r'
    assert emu.receive(b'ALV\r', 0.0) == b'A 38\r'  # <uid> <statistic>
    assert emu.receive(b'AVD\r', 0.0) == b'A 000.00 000.00 000.00 000.00\r'  # 10v20: 4 columns
    assert AlicatEmulator(dialect='v8_v9').receive(b'AVD\r', 0.0) == b'A 000.00\r'
    assert emu.receive(b'AR122\r', 0.0) == b'A   122 = 38\r'
    assert emu.receive(b'AW122=37\r', 0.0) == b'A ?\r'  # mass flow: not on a pressure unit


def test_the_dollar_commands_lock_the_panel_and_hold_the_valve() -> None:
    emu = AlicatEmulator()
    assert emu.receive(b'A$$L\r', 0.0) == b'A +000.00 +000.00 LCK\r'
    assert emu.receive(b'A$$U\r', 0.0) == b'A +000.00 +000.00\r'
    assert emu.receive(b'A$$H\r', 0.0) == b'A +000.00 +000.00 HLD\r'
    assert emu.receive(b'A$$C\r', 0.0) == b'A +000.00 +000.00\r'


def test_a_ramping_setpoint_walks_at_the_ramp_rate_and_ls_shows_current_then_requested() -> None:
    emu = AlicatEmulator(ramp_rate=2.0)  # 2 psi per second
    emu.tick(0.0)
    assert emu.receive(b'ALS 4\r', 0.0) == b'A +000.00 +004.00 10 PSIG\r'
    emu.tick(1.0)
    assert emu.receive(b'A\r', 1.0).split()[2] == b'+002.00'  # the frame shows the ramp
    assert emu.receive(b'ALS\r', 1.0) == b'A +002.00 +004.00 10 PSIG\r'
    emu.tick(3.0)
    assert emu.receive(b'ALS\r', 3.0) == b'A +004.00 +004.00 10 PSIG\r'


def test_legacy_firmware_has_no_ls_and_answers_ve_with_its_version() -> None:
    emu = AlicatEmulator(dialect='v1_v7')
    assert emu.receive(b'ALS 1\r', 0.0) == b''
    assert emu.receive(b'AVE\r', 0.0) == b'A   5v12.0-R22 Sep 24 2015,10:00:00\r'


def test_streaming_sends_at_frames_until_stop_streaming_gives_the_id_back() -> None:
    emu = AlicatEmulator()
    assert emu.receive(b'A@ @\r', 0.0) == b''
    assert emu.tick(0.0) == b'@ +000.00 +000.00\r'
    assert emu.tick(0.01) == b''  # 50 ms between frames
    assert emu.tick(0.05) == b'@ +000.00 +000.00\r'
    assert emu.receive(b'A\r', 0.06) == b''  # no answers while streaming
    assert emu.receive(b'@@ A\r', 0.07) == b''
    assert not emu.streaming
    assert emu.receive(b'A\r', 0.08) == b'A +000.00 +000.00\r'


def test_a_leading_nul_can_precede_every_reply() -> None:
    assert AlicatEmulator(leading_nul=True).receive(b'A\r', 0.0) == b'\x00A +000.00 +000.00\r'


def test_stop_streaming_is_ignored_by_a_device_that_is_not_streaming() -> None:
    emu = AlicatEmulator('B')
    assert emu.receive(b'@@ A\r', 0.0) == b''
    assert emu.unit_id == 'B'
    assert emu.receive(b'B\r', 0.0) == b'B +000.00 +000.00\r'


def test_an_idle_emulator_is_never_due_a_streaming_one_at_its_frame_rate_a_ramping_one_at_50_hz(
        ) -> None:
    woken: list[bool] = []
    emu = AlicatEmulator(ramp_rate=2.0)
    emu.set_waker(lambda: woken.append(True))
    emu.receive(b'A\r', 1.0)
    assert emu.next_due() == math.inf  # a polled controller answers; nothing to do meanwhile
    emu.receive(b'AS1.0\r', 2.0)  # ramps 2 psi/s: half a second to get there
    assert emu.next_due() == pytest.approx(2.02)
    emu.tick(2.6)
    assert emu.state().setpoint_gauge_pa == pytest.approx(1.0 * 6894.757, rel=1e-4)
    assert emu.next_due() == math.inf  # the ramp is over
    emu.receive(b'A@ @\r', 3.0)
    assert emu.next_due() == 3.0  # the first frame at once
    assert emu.tick(3.0).startswith(b'@ ')
    assert emu.next_due() == pytest.approx(3.05)  # then every 50 ms
    assert woken == []
    emu.receive(b'@@ A\r', 3.1)
    assert emu.next_due() == math.inf
    emu.start_streaming()  # from another thread (a power-up with streaming saved)
    assert woken == [True]
