"""The ODrive emulator without transport: frames in, frames out, simulated time."""

from __future__ import annotations

import math
import struct

import pytest
from jamming_sim.emulators.odrive import AxisSim, ODriveEmulator
from jamming_sim.errors import EmulatorError


def run(emu: ODriveEmulator, t0: float, t1: float, dt: float = 0.001) -> list[tuple[int, bytes]]:
    frames: list[tuple[int, bytes]] = []
    steps = round((t1 - t0) / dt)
    for i in range(steps + 1):
        frames += emu.tick(t0 + i * dt)
    return frames


def send(emu: ODriveEmulator, arb: int, data: bytes, now: float) -> list[tuple[int, bytes]]:
    return emu.handle(arb, data, remote=False, extended=False, now=now)


def test_heartbeats_and_encoder_estimates_are_cyclic() -> None:
    emu = ODriveEmulator([0, 1])
    frames = run(emu, 0.0, 0.999)
    ids = [arb for arb, _ in frames]
    assert ids.count(0x001) == 10 and ids.count(0x021) == 10  # 100 ms heartbeats
    assert ids.count(0x009) == 100 and ids.count(0x029) == 100  # 10 ms encoder estimates
    assert frames[0] == (0x001, bytes.fromhex('00000000' '01' '00' '01' '00'))


def test_rtr_requests_are_answered_on_the_same_id() -> None:
    emu = ODriveEmulator([2])
    (reply,) = emu.handle(0x05C, b'', remote=True, extended=False, now=0.0)  # Get_Torques
    assert reply == (0x05C, struct.pack('<ff', 0.0, 0.0))
    assert emu.handle(0x05C, b'', remote=True, extended=True, now=0.0) == []


def test_closed_loop_is_refused_while_an_error_is_set() -> None:
    emu = ODriveEmulator([0])
    emu.raise_axis_error(0, 0x20)
    send(emu, 0x007, struct.pack('<I', 8), 0.0)
    assert emu.axis(0).state == 1
    send(emu, 0x018, b'\x00', 0.0)  # Clear_Errors
    send(emu, 0x007, struct.pack('<I', 8), 0.0)
    assert emu.axis(0).state == 8


def test_estop_disarms_with_estop_requested() -> None:
    emu = ODriveEmulator([0])
    send(emu, 0x007, struct.pack('<I', 8), 0.0)
    send(emu, 0x002, b'', 0.0)
    hb = emu.axis(0).heartbeat()
    assert struct.unpack_from('<IB', hb) == (0x2000000, 1)


def test_a_position_move_is_limited_to_the_velocity_limit() -> None:
    emu = ODriveEmulator([0])
    run(emu, 0.0, 0.01)
    send(emu, 0x00F, struct.pack('<ff', 2.0, 10.0), 0.01)  # 2 rev/s, 10 A
    send(emu, 0x007, struct.pack('<I', 8), 0.01)
    send(emu, 0x00C, struct.pack('<fhh', 5.0, 0, 0), 0.01)
    run(emu, 0.01, 1.0)
    axis = emu.axis(0)
    assert axis.vel == pytest.approx(2.0, rel=0.02)  # still cruising at the limit
    assert 1.7 < axis.pos < 2.0  # about 2 rev/s for 1 s minus the spin-up
    run(emu, 1.0, 4.0)
    assert axis.pos == pytest.approx(5.0, abs=0.01)


def test_in_torque_mode_the_load_hook_balances_the_input() -> None:
    emu = ODriveEmulator([AxisSim(node_id=0, damping_nm_per_rev_s=0.0)])
    run(emu, 0.0, 0.01)
    send(emu, 0x00B, struct.pack('<II', 1, 1), 0.01)  # torque control, passthrough
    send(emu, 0x007, struct.pack('<I', 8), 0.01)
    send(emu, 0x00E, struct.pack('<f', 0.2), 0.01)
    emu.set_load_torque(0, lambda now, pos, vel: 0.2)
    run(emu, 0.01, 0.5)
    assert emu.axis(0).vel == pytest.approx(0.0, abs=1e-5)  # float32 rounding of 0.2 only
    send(emu, 0x00E, struct.pack('<f', 0.3), 0.5)
    run(emu, 0.5, 0.6)
    # net 0.1 N m on 3e-4 kg m^2: 0.1 / 3e-4 rad/s^2 = 53.05 rev/s^2, for 0.1 s
    assert emu.axis(0).vel == pytest.approx(0.1 / 3e-4 / (2 * math.pi) * 0.1, rel=0.02)


def test_a_dropped_node_is_silent_both_ways() -> None:
    emu = ODriveEmulator([0, 1])
    emu.drop_node(1)
    ids = {arb >> 5 for arb, _ in run(emu, 0.0, 0.2)}
    assert ids == {0}
    assert emu.handle(0x021, b'', remote=True, extended=False, now=0.2) == []


def test_duplicate_node_ids_are_refused() -> None:
    with pytest.raises(EmulatorError, match=r'unique node ids in \[0, 63\], got \[1, 1\]'):
        ODriveEmulator([1, 1])


def test_a_heartbeat_rtr_gets_no_answer_as_on_the_firmware() -> None:
    # fw-v0.5.6 can_simple.cpp, do_command, MSG_ODRIVE_HEARTBEAT: nothing is sent back
    emu = ODriveEmulator([0])
    assert emu.handle(0x001, b'', remote=True, extended=False, now=0.0) == []


def test_an_empty_data_frame_on_a_get_id_is_answered_like_an_rtr() -> None:
    # fw-v0.5.5 release notes / 0.5.6 do_command: `if (msg.rtr || msg.len == 0)`
    emu = ODriveEmulator([2])
    assert send(emu, 0x05C, b'', 0.0) == [(0x05C, struct.pack('<ff', 0.0, 0.0))]
    assert send(emu, 0x057, b'', 0.0) == [(0x057, struct.pack('<ff', 24.0, 0.0))]
    assert send(emu, 0x041, b'', 0.0) == []  # heartbeat: not a request
    assert send(emu, 0x042, b'', 0.0) == []  # Estop takes no data: it is a command
    assert emu.axis(2).error == 0x2000000


def test_get_version_answers_the_firmware_and_hardware_bytes() -> None:
    emu = ODriveEmulator([AxisSim(node_id=1, firmware_version=(0, 6, 11))])
    ((arb, data),) = emu.handle(0x020, b'', remote=True, extended=False, now=0.0)
    assert arb == 0x020
    assert data == bytes((2, 4, 4, 58, 0, 6, 11, 0))  # DBC 0.6.10 Get_Version layout


def test_a_0_5_axis_ignores_get_version_and_sends_the_0_5_heartbeat() -> None:
    emu = ODriveEmulator([AxisSim(node_id=0, family='0.5')])
    assert emu.handle(0x000, b'', remote=True, extended=False, now=0.0) == []
    assert emu.handle(0x01C, b'', remote=True, extended=False, now=0.0) == []
    send(emu, 0x002, b'', 0.0)  # Estop: ESTOP_REQUESTED is bit 14 in 0.5.x
    (_, hb) = next(f for f in emu.tick(0.0) if f[0] == 0x001)
    assert struct.unpack('<IBBBB', hb) == (0x4000, 1, 0, 0, 0x80)  # trajectory done: bit 63


def test_a_refused_arm_reports_the_procedure_result_that_says_why() -> None:
    # DBC 0.6.10 Procedure_Result: 3 DISARMED, 14 NOT_CALIBRATED
    emu = ODriveEmulator([AxisSim(node_id=0, calibrated=False), 1])
    send(emu, 0x007, struct.pack('<I', 8), 0.0)
    assert (emu.axis(0).state, emu.axis(0).procedure_result) == (1, 14)
    (_, hb) = next(f for f in emu.tick(0.0) if f[0] == 0x001)
    assert hb[5] == 14
    emu.raise_axis_error(1, 0x20)
    send(emu, 0x027, struct.pack('<I', 8), 0.0)
    assert (emu.axis(1).state, emu.axis(1).procedure_result) == (1, 3)


def test_the_velocity_integrator_removes_the_steady_lag_under_a_constant_load() -> None:
    # P position loop into a PI velocity loop (0.5.6 controller.cpp). Against a constant load
    # tau the proportional cascade alone holds a lag of tau / (vel_gain pos_gain) rev; the
    # integrator takes it away.
    load = 0.02  # N m
    for ki, lag in ((0.0, load / (0.1 * 20.0)), (0.2, 0.0)):
        emu = ODriveEmulator([AxisSim(node_id=0, damping_nm_per_rev_s=0.0,
                                      vel_integrator_gain=ki)])
        run(emu, 0.0, 0.01)
        send(emu, 0x007, struct.pack('<I', 8), 0.01)
        emu.set_load_torque(0, lambda now, pos, vel: load)
        run(emu, 0.01, 8.0)
        axis = emu.axis(0)
        assert axis.input_pos - axis.pos == pytest.approx(lag, abs=2e-4), ki
    assert axis.vel_integrator_torque == pytest.approx(load, rel=0.01)
    send(emu, 0x007, struct.pack('<I', 1), 8.0)  # IDLE resets it
    run(emu, 8.0, 8.01)
    assert axis.vel_integrator_torque == 0.0


def test_set_pos_gain_and_set_vel_gains_change_the_loop() -> None:
    emu = ODriveEmulator([0])
    send(emu, 0x01A, struct.pack('<f', 30.0), 0.0)
    send(emu, 0x01B, struct.pack('<ff', 0.05, 0.1), 0.0)
    axis = emu.axis(0)
    assert (axis.pos_gain, axis.vel_gain, axis.vel_integrator_gain) == pytest.approx(
        (30.0, 0.05, 0.1))


def stepped_one_at_a_time(axis: AxisSim, now: float) -> None:
    """The axis's steps without any shortcut: 1 ms each, the remainder last."""
    assert axis._last_t is not None
    remaining, axis._last_t = now - axis._last_t, now
    while remaining > 1e-9:
        dt = min(remaining, 0.001)
        remaining -= dt
        axis._substep(now, dt)


def test_skipping_the_steps_of_an_axis_at_rest_changes_no_bit_of_its_trajectory() -> None:
    # A disarmed axis coasting from 1 rev/s to a stop against its damping, advanced in calls
    # of up to 30 s: once it has come to rest bit for bit the steps are skipped, and the floats
    # are those of taking every step.
    calls = [0.0123, 2.5, 7.25, 30.0, 30.0004, 60.0]
    states = []
    load_calls = []
    for shortcut in (True, False):
        axis = AxisSim(node_id=0, damping_nm_per_rev_s=0.1, vel=1.0)
        emu = ODriveEmulator([axis])
        asked = [0]

        def load(now: float, pos: float, vel: float, asked: list[int] = asked) -> float:
            asked[0] += 1
            return 0.0

        emu.set_load_torque(0, load)
        emu.advance(0.0)
        trace = []
        for t in calls:
            if shortcut:
                emu.advance(t)
            else:
                stepped_one_at_a_time(axis, t)
            trace.append(struct.pack('<5d', axis.pos, axis.vel, axis.vel_integrator_torque,
                                     axis.torque, axis.torque_target))
        states.append(trace)
        load_calls.append(asked[0])
    assert states[0] == states[1]
    assert load_calls[1] == 60_000 + 2  # every millisecond, and two remainders
    assert load_calls[0] < 35_000  # the part at rest was skipped
    # coasting in 1 ms semi-implicit Euler steps: vel shrinks by (1 - a) a step, a = dt / tau,
    # tau = 2 pi J / damping, so it travels v0 (1 - a) dt / a in all (v0 tau = 18.8 mm exact)
    a = 0.001 / (2 * math.pi * 3e-4 / 0.1)
    assert axis.pos == pytest.approx(1.0 * (1 - a) * 0.001 / a, rel=1e-3)
    assert 0.0 < axis.vel < 1e-300  # the last step no longer moves it (its smallest float)


def test_a_closed_loop_hold_is_stepped_in_full() -> None:
    # Holding against a load in closed loop the axis settles into a float-level limit cycle
    # (vel jitters around 1e-14 rev/s, torque in its last bit): never the same bits twice, so
    # nothing is skipped and nothing is approximated.
    axis = AxisSim(node_id=0)
    emu = ODriveEmulator([axis])
    asked = [0]

    def load(now: float, pos: float, vel: float) -> float:
        asked[0] += 1
        return 0.02

    emu.set_load_torque(0, load)
    emu.advance(0.0)
    send(emu, 0x007, struct.pack('<I', 8), 0.0)
    send(emu, 0x00C, struct.pack('<fhh', 0.5, 0, 0), 0.0)
    emu.advance(20.0)
    assert asked[0] == 20_000
    assert axis.vel_integrator_torque == pytest.approx(0.02, rel=1e-6)  # held by the integrator
    assert axis.pos == pytest.approx(0.5, abs=1e-9)  # at its target


def test_time_never_runs_backwards_for_an_axis() -> None:
    # Two threads (the CAN server, the rig's physics) advance the same axis: an earlier time
    # than the last must not integrate the same interval twice.
    emu = ODriveEmulator([AxisSim(node_id=0, damping_nm_per_rev_s=0.0)])
    emu.set_load_torque(0, lambda now, pos, vel: -0.01)  # pushes it forward at 0.01 N m
    emu.advance(0.0)
    emu.advance(0.1)
    emu.advance(0.05)
    emu.advance(0.2)
    # constant acceleration a = 0.01 / (3e-4 2 pi) rev/s^2 for 0.2 s
    assert emu.axis(0).vel == pytest.approx(0.01 / (3e-4 * 2 * math.pi) * 0.2, rel=1e-9)


def test_the_next_cyclic_frame_is_due_at_the_encoder_and_heartbeat_periods() -> None:
    emu = ODriveEmulator([0, AxisSim(node_id=1, encoder_period_s=0.0, heartbeat_period_s=0.25)])
    assert emu.next_cyclic_s() == -math.inf  # not started: due at once
    emu.tick(1.0)
    assert emu.next_cyclic_s() == pytest.approx(1.01)  # node 0's encoder estimates
    emu.drop_node(0)
    assert emu.next_cyclic_s() == pytest.approx(1.25)  # node 1's heartbeat only
    emu.drop_node(1)
    assert emu.next_cyclic_s() == math.inf  # nobody sends anything


def test_a_node_coming_back_wakes_the_server_that_sleeps_until_the_next_frame() -> None:
    emu = ODriveEmulator([0])
    woken: list[int] = []
    emu.set_waker(lambda: woken.append(1))
    emu.tick(0.0)
    emu.drop_node(0)
    emu.drop_node(0, dropped=False)
    assert woken == [1, 1]
    assert emu.next_cyclic_s() == -math.inf  # it starts its schedule at the next tick
