"""The age of a driver command by its sender's stamp, skew-free (jamming_control.command_age)."""

from __future__ import annotations

import math

import pytest
from jamming_control.command_age import (
    HEARTBEAT_WINDOW,
    CommandAgeGate,
    StaleCommandError,
    stamp_ns,
)

S = 1_000_000_000  # ns per s
MS = 1_000_000     # ns per ms
DRIVER_T0 = 1_766_400_000 * S  # the driver's clock at the start of each scenario, ns


class TwoClocks:
    """A supervisor whose clock is ``skew_s`` behind the driver's; sends arrive after a delay."""

    def __init__(self, gate: CommandAgeGate, skew_s: float) -> None:
        self.gate = gate
        self.skew = round(skew_s * S)
        self.now = DRIVER_T0  # driver's clock, ns

    def supervisor_now(self) -> int:
        return self.now - self.skew

    def beat(self, delay_ns: int) -> None:
        stamp = self.supervisor_now()
        self.now += delay_ns
        self.gate.heartbeat(stamp, self.now)

    def command(self, delay_ns: int, what: str = 'set_pressure') -> float | None:
        stamp = self.supervisor_now()
        self.now += delay_ns
        return self.gate.check(what, stamp, self.now)


@pytest.mark.parametrize('skew_s', [-30.0, 0.0, 7.5])
def test_a_fresh_command_from_a_skewed_clock_is_accepted_with_its_delay_beyond_the_fastest_beat(
        skew_s: float) -> None:
    clocks = TwoClocks(CommandAgeGate(1.0), skew_s)
    for delay in (3 * MS, 1 * MS, 2 * MS):
        clocks.beat(delay)
    age = clocks.command(40 * MS)
    # 40 ms on the way, less the fastest heartbeat's 1 ms: the skew cancels out.
    assert age == pytest.approx(0.039, abs=1e-9)


@pytest.mark.parametrize('skew_s', [-30.0, 7.5])
def test_a_command_resent_six_seconds_late_is_refused_whatever_the_skew_and_the_message_says_why(
        skew_s: float) -> None:
    gate = CommandAgeGate(1.0)
    clocks = TwoClocks(gate, skew_s)
    for _ in range(10):
        clocks.beat(2 * MS)
    with pytest.raises(StaleCommandError) as refused:
        clocks.command(6 * S + 2 * MS)
    offset = skew_s + 0.002
    assert str(refused.value) == (
        'stale command refused: set_pressure stamped 6.00 s before it arrived, older than '
        f'command_max_age_s 1.00 s (clock offset {offset:+.3f} s (this host minus the '
        'supervisor, the least of 10 heartbeat(s))); it waited in the network (DDS resends what '
        'was sent during an outage) and nothing was sent to the device; send it again if it is '
        'still wanted')
    assert (gate.refused, gate.accepted, gate.last_refusal) == (1, 0, str(refused.value))


def test_the_late_heartbeats_resent_after_an_outage_do_not_move_the_estimate() -> None:
    gate = CommandAgeGate(1.0)
    clocks = TwoClocks(gate, 12.0)
    for _ in range(5):
        clocks.beat(1 * MS)
    before = gate.clock.offset_ns
    for late in range(10):  # the writer's history of beats, delivered at once after 6 s
        clocks.beat(6 * S - late * 100 * MS)
    assert gate.clock.offset_ns == before == 12 * S + 1 * MS
    assert clocks.command(5 * MS) == pytest.approx(0.004, abs=1e-9)


def test_before_any_heartbeat_the_clocks_are_assumed_to_agree() -> None:
    gate = CommandAgeGate(0.5)
    assert gate.check('cable_target', DRIVER_T0 - 300 * MS, DRIVER_T0) == pytest.approx(0.3)
    with pytest.raises(StaleCommandError, match=r'cable_target stamped 0\.80 s before it arrived,'
                       r' older than command_max_age_s 0\.50 s \(no stamped heartbeat yet: the '
                       r'clocks are assumed to agree\)'):
        gate.check('cable_target', DRIVER_T0 - 800 * MS, DRIVER_T0)


def test_an_unstamped_command_is_accepted_and_counted_unless_stamps_are_required() -> None:
    lenient = CommandAgeGate(1.0)
    assert lenient.check('set_state', 0, DRIVER_T0) is None
    assert (lenient.unstamped, lenient.accepted, lenient.refused) == (1, 0, 0)
    strict = CommandAgeGate(1.0, accept_unstamped=False)
    with pytest.raises(StaleCommandError) as refused:
        strict.check('set_state', 0, DRIVER_T0)
    assert str(refused.value) == (
        'unstamped command refused: set_state has a zero stamp and this driver requires stamps '
        '(accept_unstamped is false); nothing was sent to the device; set the '
        "command's stamp to the sender's current time")
    assert (strict.unstamped, strict.refused) == (0, 1)


def test_heartbeats_without_a_stamp_are_not_clock_samples() -> None:
    gate = CommandAgeGate(1.0)
    gate.heartbeat(0, DRIVER_T0)  # `ros2 topic pub jamming/heartbeat std_msgs/msg/Header`
    assert gate.clock.offset_ns is None
    assert gate.clock.beats == 0


def test_a_clock_stepped_forward_is_followed_at_once_and_one_stepped_back_after_the_window(
        ) -> None:
    gate = CommandAgeGate(1.0)
    clocks = TwoClocks(gate, 0.0)
    for _ in range(HEARTBEAT_WINDOW):
        clocks.beat(1 * MS)
    clocks.skew -= 3 * S  # the supervisor's clock jumps 3 s ahead: samples shrink
    clocks.beat(1 * MS)
    assert gate.clock.offset_ns == -3 * S + 1 * MS
    assert clocks.command(10 * MS) == pytest.approx(0.009, abs=1e-9)
    clocks.skew += 5 * S  # now 2 s behind the driver's: samples grow, the old minimum stays
    for _ in range(HEARTBEAT_WINDOW - 1):
        clocks.beat(1 * MS)
    with pytest.raises(StaleCommandError, match=r'stamped 5\.01 s before it arrived'):
        clocks.command(10 * MS)
    clocks.beat(1 * MS)  # the last beat of the old clock has left the window
    assert gate.clock.offset_ns == 2 * S + 1 * MS
    assert clocks.command(10 * MS) == pytest.approx(0.009, abs=1e-9)


def test_a_stamp_ahead_of_the_estimate_is_not_stale() -> None:
    gate = CommandAgeGate(1.0)
    clocks = TwoClocks(gate, 0.0)
    clocks.beat(5 * MS)
    assert clocks.command(1 * MS) == pytest.approx(-0.004, abs=1e-9)


def test_the_stamp_of_a_time_message_is_its_seconds_and_nanoseconds_in_ns() -> None:
    assert stamp_ns(0, 0) == 0
    assert stamp_ns(1_766_400_000, 250_000_000) == 1_766_400_000_250_000_000


@pytest.mark.parametrize('bad', [0.0, -1.0, math.inf, math.nan])
def test_a_limit_that_is_not_a_positive_number_of_seconds_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match=f'max_age_s must be a finite number of seconds above 0, '
                                         f'got {bad}'):
        CommandAgeGate(bad)


def test_the_report_gives_the_limit_the_counters_and_the_offset() -> None:
    gate = CommandAgeGate(1.0)
    assert gate.report()['clock_offset_s'] == 'unknown'
    assert gate.report()['oldest_accepted_age_s'] == 'none'
    clocks = TwoClocks(gate, -0.25)
    clocks.beat(2 * MS)
    clocks.command(300 * MS)
    clocks.command(3 * MS)
    gate.check('set_state', 0, clocks.now)
    with pytest.raises(StaleCommandError):
        clocks.command(2 * S)
    assert gate.report() == {
        'command_max_age_s': '1.000', 'commands_stamped_accepted': '2',
        'commands_unstamped': '1', 'commands_refused_stale': '1',
        'oldest_accepted_age_s': '0.298',
        'clock_offset_s': '-0.248000', 'clock_offset_beats': '1',
        'last_stale_refusal': gate.last_refusal}
