"""The SLCAN adapter emulator: byte level, and python-can's slcan interface over a pty."""

from __future__ import annotations

import math
import re
import time

import can
import pytest
from jamming_sim.emulators.odrive import AxisSim, ODriveEmulator
from jamming_sim.emulators.pty_server import PtyServer
from jamming_sim.emulators.slcan import BITRATE_CODES, SlcanAdapter, capacity_frames_s, frame_bits

LINE = re.compile(rb't[0-9A-F]{3}[0-8](?:[0-9A-F]{2})*')


def test_the_adapter_answers_lawicel_commands() -> None:
    adapter = SlcanAdapter(ODriveEmulator([0]))
    assert adapter.receive(b'S5\r', 0.0) == b'\r'
    assert adapter.bitrate == 250_000
    assert adapter.receive(b'O\r', 0.0) == b'\r'
    assert adapter.receive(b'S4\r', 0.0) == b'\a'  # no bitrate change while open
    assert adapter.receive(b'V\r', 0.0) == b'V1013\r'
    assert adapter.receive(b'Q\r', 0.0) == b'\a'


def test_a_remote_frame_is_acknowledged_and_answered_once_it_has_crossed_the_bus() -> None:
    adapter = SlcanAdapter(ODriveEmulator([0]))
    adapter.receive(b'O\r', 0.0)
    adapter.tick(0.0)  # the first heartbeat and encoder estimate go out at t = 0
    adapter.tick(0.005)
    # RTR for node 0's Get_Version (id 0x000): z ack now, the 8-byte answer after its frame
    # time (123 bits at 250 kbit/s = 0.49 ms, after the host's 48-bit RTR)
    assert adapter.receive(b'r0008\r', 0.006) == b'z\r'
    assert adapter.tick(0.0061) == b''
    assert adapter.tick(0.008) == b't0008' b'0204043A00060A00\r'


def test_frames_are_refused_while_the_channel_is_closed() -> None:
    adapter = SlcanAdapter(ODriveEmulator([0]))
    assert adapter.receive(b't0181' b'00\r', 0.0) == b'\a'
    assert adapter.tick(0.0) == b''


def test_python_can_slcan_talks_to_the_emulated_drive_through_a_pty() -> None:
    emulator = ODriveEmulator([1])
    with PtyServer(SlcanAdapter(emulator), tick_s=0.001) as server:
        bus = can.Bus(interface='slcan', channel=server.path, bitrate=250000, sleep_after_open=0)
        try:
            bus.send(can.Message(arbitration_id=0x027, data=bytes.fromhex('08000000'),
                                 is_extended_id=False))
            deadline = time.monotonic() + 2.0
            state = None
            while time.monotonic() < deadline and state != 8:
                msg = bus.recv(0.1)
                if msg is not None and msg.arbitration_id == 0x021:
                    state = msg.data[4]
            assert state == 8
        finally:
            bus.shutdown()


def test_the_bitrate_codes_are_python_cans_own() -> None:
    # python-can's slcan interface is what a user runs: S7 is 750 kbit/s there (not 800k)
    from can.interfaces.slcan import slcanBus

    assert {code: rate for rate, code in slcanBus._BITRATES.items()} == BITRATE_CODES
    assert BITRATE_CODES['S7'] == 750_000 and BITRATE_CODES['S8'] == 1_000_000


@pytest.mark.parametrize('bitrate', [10_000, 125_000, 250_000, 500_000, 750_000, 1_000_000])
def test_python_can_opens_the_adapter_at_each_of_its_bitrates(bitrate: int) -> None:
    adapter = SlcanAdapter(ODriveEmulator([0]), bus_bitrate=bitrate)
    with PtyServer(adapter, tick_s=0.001) as server:
        bus = can.Bus(interface='slcan', channel=server.path, bitrate=bitrate,
                      sleep_after_open=0)
        try:
            deadline = time.monotonic() + 2.0
            msg = None
            while time.monotonic() < deadline and msg is None:
                msg = bus.recv(0.1)
            assert adapter.bitrate == bitrate and adapter.is_open
            assert msg is not None and msg.arbitration_id in (0x001, 0x009)
        finally:
            bus.shutdown()
    assert not adapter.is_open  # python-can's shutdown sent C


def test_at_a_mismatched_bitrate_nothing_is_delivered_either_way_until_it_is_fixed() -> None:
    drives = ODriveEmulator([1])
    adapter = SlcanAdapter(drives, bus_bitrate=250_000)
    with PtyServer(adapter, tick_s=0.001) as server:
        bus = can.Bus(interface='slcan', channel=server.path, bitrate=500_000,
                      sleep_after_open=0)
        try:
            bus.send(can.Message(arbitration_id=0x027, data=bytes.fromhex('08000000'),
                                 is_extended_id=False))
            heard = [m for m in iter(lambda: bus.recv(0.3), None)]
            assert heard == []
            assert drives.log == [] and drives.axis(1).state == 1  # never reached the drive
            assert adapter.frames_unacknowledged == 1 and adapter.frames_unheard > 0
        finally:
            bus.shutdown()
        # the host fixes its bitrate: the drive is heard and obeys
        bus = can.Bus(interface='slcan', channel=server.path, bitrate=250_000,
                      sleep_after_open=0)
        try:
            bus.send(can.Message(arbitration_id=0x027, data=bytes.fromhex('08000000'),
                                 is_extended_id=False))
            deadline = time.monotonic() + 2.0
            state = None
            while time.monotonic() < deadline and state != 8:
                msg = bus.recv(0.1)
                if msg is not None and msg.arbitration_id == 0x021:
                    state = msg.data[4]
            assert state == 8
        finally:
            bus.shutdown()


def test_the_status_flags_report_a_bus_error_at_a_mismatched_bitrate() -> None:
    adapter = SlcanAdapter(ODriveEmulator([0]), bus_bitrate=250_000)
    assert adapter.receive(b'S6\rO\rF\r', 0.0) == b'\r\rFA0\r'
    assert adapter.receive(b'C\rS5\rO\rF\r', 0.0) == b'\r\r\rF00\r'


def test_an_8_byte_standard_frame_is_123_bits_on_the_wire() -> None:
    # 34 + 64 stuffed bits, worst-case stuffing floor(97 / 4) = 24 averaged to 12, 13 fixed
    assert frame_bits(8) == 123.0
    assert frame_bits(0, remote=True) == 34 + 33 // 4 / 2 + 13
    assert capacity_frames_s(250_000) == pytest.approx(2032.5, abs=0.1)
    assert capacity_frames_s(1_000_000) == pytest.approx(8130.1, abs=0.1)


@pytest.mark.parametrize('bitrate', [250_000, 1_000_000])
def test_the_host_never_receives_more_frames_than_the_bus_carries(bitrate: int) -> None:
    # Two drives asked for encoder estimates every 50 us: 40 000 frames/s offered
    drives = ODriveEmulator([AxisSim(node_id=n, encoder_period_s=50e-6,
                                     heartbeat_period_s=0.1) for n in (0, 1)])
    adapter = SlcanAdapter(drives, bus_bitrate=bitrate)
    code = next(c for c, r in BITRATE_CODES.items() if r == bitrate)
    adapter.receive(b'C\r' + code.encode() + b'\rO\r', 0.0)
    out = bytearray()
    steps = 2000
    for i in range(steps + 1):
        out += adapter.tick(i * 0.0005)  # 1 s in 0.5 ms ticks
    lines = out.split(b'\r')[:-1]
    assert all(LINE.fullmatch(line) for line in lines)
    capacity = bitrate / 123.0  # hand-derived: frames of 123 bits back to back
    assert 0.97 * capacity <= len(lines) <= capacity + 1
    assert adapter.frames_overrun > 30_000  # the rest was never sent


def test_a_late_tick_does_not_turn_a_light_bus_into_an_overrun() -> None:
    # 2 drives x (100 Hz encoder + 10 Hz heartbeat) = 220 frames/s, 11 % of a 250k bus. The
    # server thread runs late by 0.5 s (a busy machine): the 110 frames emitted since the last
    # tick fitted on the bus in that time, none is skipped.
    drives = ODriveEmulator([0, 1])
    adapter = SlcanAdapter(drives)
    adapter.receive(b'S5\rO\r', 0.0)
    out = adapter.tick(0.0) + adapter.tick(0.5) + adapter.tick(0.501)
    emitted = sum(drives.sent_count(n, cmd) for n in (0, 1) for cmd in (0x01, 0x09))
    assert emitted >= 2 * (50 + 5)
    assert adapter.frames_overrun == 0
    assert len(out.split(b'\r')[:-1]) == emitted


def test_host_frames_after_a_late_tick_do_not_crowd_out_what_the_drives_sent_before() -> None:
    # The server thread runs 0.5 s late and then handles 40 queued host requests before its
    # tick: the drives' 110 cyclic frames of that half second were on the wire first.
    drives = ODriveEmulator([0, 1])
    adapter = SlcanAdapter(drives)
    adapter.receive(b'S5\rO\r', 0.0)
    out = adapter.tick(0.0)
    out += adapter.receive(b'r01C8\r' * 40, 0.5)  # Get_Torques requests to node 0
    out += adapter.tick(0.5) + adapter.tick(0.6)
    assert adapter.frames_overrun == 0
    lines = out.split(b'\r')[:-1]
    assert len([line for line in lines if line.startswith(b't01C8')]) == 40
    assert len(lines) == 40 + 40 + sum(  # acks, answers, every cyclic frame
        drives.sent_count(n, cmd) for n in (0, 1) for cmd in (0x01, 0x09))


def test_answers_that_leave_the_wire_within_a_millisecond_reach_the_host_together() -> None:
    # Two Get_Torques RTRs at t = 0 on a 250 kbit/s bus (hand-derived: an RTR is 51 bits =
    # 204 us, an 8-byte answer 123 bits = 492 us): RTR 0-204, answer 204-696, RTR 696-900,
    # answer 900-1392 us. The adapter's thread wakes once, when the second answer is through.
    quiet = [AxisSim(node_id=n, heartbeat_period_s=0.0, encoder_period_s=0.0) for n in (0, 1)]
    adapter = SlcanAdapter(ODriveEmulator(quiet))
    adapter.receive(b'S5\rO\r', 0.0)
    assert adapter.next_due() == math.inf  # nothing cyclic, nothing waiting
    assert adapter.receive(b'r01C0\rr03C0\r', 0.0) == b'z\rz\r'
    assert adapter.next_due() == pytest.approx(1392e-6, abs=1e-9)
    # ticked earlier (a server woken by input) it hands over what is through; the rest follows
    assert adapter.tick(1391e-6).count(b'\r') == 1
    assert adapter.next_due() == pytest.approx(1392e-6, abs=1e-9)
    assert adapter.tick(1392e-6).count(b'\r') == 1
    assert adapter.next_due() == math.inf
