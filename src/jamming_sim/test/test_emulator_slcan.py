"""The SLCAN adapter emulator: byte level, and python-can's slcan interface over a pty."""

from __future__ import annotations

import time

import can
from jamming_sim.emulators.odrive import ODriveEmulator
from jamming_sim.emulators.pty_server import PtyServer
from jamming_sim.emulators.slcan import SlcanAdapter


def test_the_adapter_answers_lawicel_commands() -> None:
    adapter = SlcanAdapter(ODriveEmulator([0]))
    assert adapter.receive(b'S5\r', 0.0) == b'\r'
    assert adapter.bitrate == 250_000
    assert adapter.receive(b'O\r', 0.0) == b'\r'
    assert adapter.receive(b'S4\r', 0.0) == b'\a'  # no bitrate change while open
    assert adapter.receive(b'V\r', 0.0) == b'V1013\r'
    assert adapter.receive(b'Q\r', 0.0) == b'\a'


def test_a_remote_frame_is_acknowledged_and_answered() -> None:
    adapter = SlcanAdapter(ODriveEmulator([0]))
    adapter.receive(b'O\r', 0.0)
    # RTR for the node-0 heartbeat (id 0x001): z ack, then the 8-byte heartbeat
    assert adapter.receive(b'r0010\r', 0.0) == b'z\rt00180000000001000100\r'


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
