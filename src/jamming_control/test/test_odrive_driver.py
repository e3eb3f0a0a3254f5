"""ODriveTurnbuckles contract against the ODrive emulator, over slcan-on-a-pty and virtual CAN."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import can
import pytest
from jamming_control.devices.odrive_codec import ControlMode
from jamming_control.devices.odrive_driver import (
    FingerAxisConfig,
    ODriveTurnbuckles,
    TurnbuckleTransmission,
)
from jamming_control.devices.transport import ConnectionState
from jamming_control.errors import LimitError, NotConnectedError, StateError
from jamming_sim.emulators.odrive import (
    CLEAR_ERRORS,
    SET_AXIS_STATE,
    SET_CONTROLLER_MODE,
    SET_INPUT_POS,
    SET_LIMITS,
    CanBusRunner,
    ODriveEmulator,
)
from jamming_sim.emulators.pty_server import PtyServer
from jamming_sim.emulators.slcan import SlcanAdapter

# 2 mm of cable per turnbuckle turn, 5 motor turns per turnbuckle turn:
# 1 mm of travel = 2.5 motor rev; tension = 2 pi * 5 * torque / 0.002 m
TRANSMISSION = TurnbuckleTransmission(lead_m=0.002, gear_ratio=5.0)
AXES = [
    FingerAxisConfig('index', 0, TRANSMISSION, (-0.002, 0.004), (0.0, 40.0)),
    FingerAxisConfig('thumb', 1, TRANSMISSION, (-0.002, 0.004), (0.0, 40.0)),
]
_channels = itertools.count()


@dataclass
class Rig:
    emulator: ODriveEmulator
    driver: ODriveTurnbuckles
    inject: Callable[[can.Message], None] | None


@pytest.fixture(params=['slcan', 'virtual'])
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    emulator = ODriveEmulator([0, 1])
    stops: list[Callable[[], None]] = []
    inject: Callable[[can.Message], None] | None = None
    if request.param == 'slcan':
        server = PtyServer(SlcanAdapter(emulator), tick_s=0.001).start()
        stops.append(server.stop)
        bus = can.Bus(interface='slcan', channel=server.path, bitrate=250000, sleep_after_open=0)
    else:
        channel = f'odrive-test-{next(_channels)}'
        runner = CanBusRunner(emulator, can.Bus(interface='virtual', channel=channel)).start()
        stops.append(runner.stop)
        bus = can.Bus(interface='virtual', channel=channel)
        other = can.Bus(interface='virtual', channel=channel)
        stops.append(other.shutdown)
        inject = other.send
    stops.append(bus.shutdown)
    driver = ODriveTurnbuckles(bus, AXES, heartbeat_timeout_s=0.3, confirm_timeout_s=1.0)
    driver.open()
    stops.append(driver.close)
    try:
        wait_for(lambda: all(s.alive for s in driver.poll().values()), 2.0)
        yield Rig(emulator, driver, inject)
    finally:
        for stop in reversed(stops):
            stop()


def wait_for(predicate: Callable[[], bool], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'condition not reached'
        time.sleep(0.01)


def test_arming_clears_errors_then_requests_closed_loop_and_confirms_it(rig: Rig) -> None:
    snap = rig.driver.arm('index', ControlMode.POSITION_CONTROL)
    assert snap.axis_state == 8 and snap.armed_mode is ControlMode.POSITION_CONTROL
    assert rig.emulator.axis(0).state == 8 and rig.emulator.axis(0).control_mode == 3
    log = [cmd for node, cmd in rig.emulator.log if node == 0]
    assert log == [SET_CONTROLLER_MODE, SET_LIMITS, CLEAR_ERRORS, SET_AXIS_STATE]
    assert rig.emulator.axis(0).vel_limit == 10.0 and rig.emulator.axis(0).current_limit == 10.0


def test_a_travel_target_moves_the_motor_to_the_hand_computed_position(rig: Rig) -> None:
    rig.driver.arm('index', ControlMode.POSITION_CONTROL)
    rig.driver.set_travel('index', 0.001)
    wait_for(lambda: rig.emulator.axis(0).input_pos != 0.0, 1.0)
    assert rig.emulator.axis(0).input_pos == pytest.approx(2.5)
    wait_for(lambda: abs(rig.emulator.axis(0).pos - 2.5) < 0.01, 3.0)
    time.sleep(0.05)
    snap = rig.driver.poll()['index']
    assert snap.travel_m == pytest.approx(0.001, abs=1e-5)
    assert snap.turnbuckle_angle_rad == pytest.approx(0.5 * 2 * math.pi, abs=0.02)
    assert snap.position_rev == pytest.approx(2.5, abs=0.01)


def test_a_tension_target_sends_the_hand_computed_torque(rig: Rig) -> None:
    rig.driver.arm('thumb', ControlMode.TORQUE_CONTROL)
    # the emulated cable pushes back with the commanded torque (the sim's load hook)
    rig.emulator.set_load_torque(1, lambda now, pos, vel: 10.0 * 0.002 / (2 * math.pi * 5.0))
    rig.driver.set_tension('thumb', 10.0)
    expected_nm = 10.0 * 0.002 / (2 * math.pi * 5.0)  # 6.366e-4 N m
    wait_for(lambda: rig.emulator.axis(1).input_torque != 0.0, 1.0)
    assert rig.emulator.axis(1).input_torque == pytest.approx(expected_nm, rel=1e-6)

    def tension_reported() -> bool:
        tension = rig.driver.poll()['thumb'].tension_n  # poll() also sends Get_Torques
        return tension is not None and tension > 0.0

    wait_for(tension_reported, 1.0)
    assert rig.driver.snapshots()['thumb'].tension_n == pytest.approx(10.0, rel=1e-5)


def test_a_travel_read_back_a_hair_beyond_a_limit_is_sent_as_the_limit(rig: Rig) -> None:
    # Holding where the cable is, at the -2 mm limit: the encoder estimate carries float noise.
    rig.driver.arm('index', ControlMode.POSITION_CONTROL)
    rig.driver.set_travel('index', -0.002 - 3e-10)
    wait_for(lambda: rig.emulator.axis(0).input_pos != 0.0, 1.0)
    assert rig.emulator.axis(0).input_pos == pytest.approx(-5.0, abs=1e-9)  # -2 mm x 2.5 rev/mm
    with pytest.raises(LimitError, match=r"finger 'index': travel -0.002002 m outside the limits "
                       r'\[-0.002000, 0.004000\] m; nothing sent'):
        rig.driver.set_travel('index', -0.002 - 2e-6)  # 2 um beyond: refused


def test_targets_outside_the_limits_send_no_frame(rig: Rig) -> None:
    rig.driver.arm('index', ControlMode.POSITION_CONTROL)
    before = rig.emulator.frames_in
    with pytest.raises(LimitError, match=r"finger 'index': travel 0.005000 m outside the limits "
                       r'\[-0.002000, 0.004000\] m; nothing sent'):
        rig.driver.set_travel('index', 0.005)
    with pytest.raises(LimitError, match='travel must be a finite number of m, got nan'):
        rig.driver.set_travel('index', math.nan)
    with pytest.raises(LimitError, match=r'tension 41.000 N outside the limits'):
        rig.driver.set_tension('thumb', 41.0)
    time.sleep(0.05)
    assert rig.emulator.frames_in == before
    assert SET_INPUT_POS not in [cmd for _, cmd in rig.emulator.log]


def test_targets_need_an_axis_armed_in_the_matching_mode(rig: Rig) -> None:
    with pytest.raises(StateError, match=r"finger 'index': not armed in POSITION_CONTROL "
                       r'\(not armed, axis state 1'):
        rig.driver.set_travel('index', 0.001)
    rig.driver.arm('index', ControlMode.TORQUE_CONTROL)
    with pytest.raises(StateError, match=r'not armed in POSITION_CONTROL \(TORQUE_CONTROL'):
        rig.driver.set_travel('index', 0.001)


def test_a_lost_heartbeat_rejects_commands_and_nothing_is_replayed(rig: Rig) -> None:
    rig.driver.arm('thumb', ControlMode.POSITION_CONTROL)
    rig.emulator.drop_node(1)
    wait_for(lambda: not rig.driver.poll()['thumb'].alive, 2.0)
    assert rig.driver.counters.heartbeat_losses == 1
    with pytest.raises(NotConnectedError, match=r"finger 'thumb' \(node 1\): no heartbeat \(last "
                       r'.* s ago\); command rejected, not queued'):
        rig.driver.set_travel('thumb', 0.001)
    rig.emulator.drop_node(1, dropped=False)
    wait_for(lambda: rig.driver.poll()['thumb'].alive, 2.0)
    with pytest.raises(StateError, match='not armed'):
        rig.driver.set_travel('thumb', 0.001)
    assert SET_INPUT_POS not in [cmd for node, cmd in rig.emulator.log if node == 1]


def test_an_axis_error_is_reported_and_disarms(rig: Rig) -> None:
    rig.driver.arm('index', ControlMode.POSITION_CONTROL)
    rig.emulator.raise_axis_error(0, 0x20)
    wait_for(lambda: rig.driver.poll()['index'].axis_error == 0x20, 1.0)
    snap = rig.driver.poll()['index']
    assert snap.error_names == 'DRV_FAULT' and snap.armed_mode is None
    # arming clears the error first, so the axis comes back
    assert rig.driver.arm('index', ControlMode.POSITION_CONTROL).axis_error == 0


def test_estop_disarms_every_axis(rig: Rig) -> None:
    rig.driver.arm('index', ControlMode.POSITION_CONTROL)
    rig.driver.arm('thumb', ControlMode.TORQUE_CONTROL)
    rig.driver.estop()
    wait_for(lambda: all(s.axis_state == 1 for s in rig.driver.poll().values()), 1.0)
    snaps = rig.driver.poll()
    assert {s.error_names for s in snaps.values()} == {'ESTOP_REQUESTED'}
    assert all(s.armed_mode is None for s in snaps.values())


@pytest.mark.parametrize('rig', ['virtual'], indirect=True)
def test_malformed_and_foreign_frames_are_counted(rig: Rig) -> None:
    assert rig.inject is not None  # a second virtual-bus client sends the bad frames
    rig.inject(can.Message(arbitration_id=0x001, data=b'\x00\x01', is_extended_id=False))
    rig.inject(can.Message(arbitration_id=0x7E1, data=b'\x00' * 8, is_extended_id=False))
    wait_for(lambda: rig.driver.counters.malformed_frames == 1, 1.0)
    wait_for(lambda: rig.driver.counters.other_frames >= 1, 1.0)
    assert rig.driver.snapshots()['index'].alive


def test_a_failed_bus_is_lost_and_commands_are_rejected() -> None:
    bus = can.Bus(interface='virtual', channel=f'odrive-test-{next(_channels)}')
    driver = ODriveTurnbuckles(bus, AXES)
    driver.open()
    bus.shutdown()
    try:
        wait_for(lambda: driver.connection_state is ConnectionState.LOST, 1.0)
        with pytest.raises(NotConnectedError, match='CAN bus lost'):
            driver.arm('index', ControlMode.POSITION_CONTROL)
    finally:
        driver.close()


def test_the_transmission_converts_with_hand_computed_factors() -> None:
    tr = TurnbuckleTransmission(lead_m=0.002, gear_ratio=5.0, efficiency=0.5,
                                zero_position_rev=1.0)
    assert tr.motor_rev_to_travel_m(11.0) == pytest.approx(0.004)  # 10 rev / 5 * 2 mm
    assert tr.travel_m_to_motor_rev(0.004) == pytest.approx(11.0)
    assert tr.torque_nm_to_tension_n(0.1) == pytest.approx(2 * math.pi * 0.5 * 5 * 0.1 / 0.002)
    assert tr.tension_n_to_torque_nm(785.398) == pytest.approx(0.1, rel=1e-5)
    assert tr.motor_rev_to_turnbuckle_rad(6.0) == pytest.approx(2 * math.pi)
