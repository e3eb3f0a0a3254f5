"""Playback timing on a manual clock, and the safe-by-default deny list."""

from __future__ import annotations

from collections.abc import Iterable

import pytest
from jamming_control.bag.player_core import (
    ManualClock,
    PlaybackOptions,
    SafetyFilter,
    Scheduler,
    Step,
)
from jamming_control.bag.reader import BagMessage
from jamming_control.errors import BagUsageError

MS = 1_000_000
BAG_START = 5_000 * MS


def message(topic: str, at_ms: int, type_name: str = 'std_msgs/msg/String') -> BagMessage:
    return BagMessage(topic, type_name, f'{topic}@{at_ms}'.encode(), BAG_START + at_ms * MS,
                      BAG_START + at_ms * MS, 0)


def bag(*items: tuple[str, int]) -> list[BagMessage]:
    return [message(topic, at) for topic, at in items]


def drain(scheduler: Scheduler, clock: ManualClock, limit: int = 1000) -> list[tuple[int, str]]:
    """Run the node loop: sleep exactly as told; return (clock ms, topic@time) published."""
    out: list[tuple[int, str]] = []
    for _ in range(limit):
        step = scheduler.poll()
        if step.kind == 'finished':
            return out
        if step.kind == 'message':
            assert step.message is not None
            out.append((clock.now_ns() // MS, step.message.data.decode()))
        else:
            clock.advance(step.wait_ns)
    raise AssertionError('playback did not finish')


def make(messages: Iterable[BagMessage], clock: ManualClock, **options: object) -> Scheduler:
    items = list(messages)
    return Scheduler(lambda: iter(items), PlaybackOptions(**options),  # type: ignore[arg-type]
                     clock, bag_start_ns=BAG_START)


def test_messages_are_due_at_their_bag_offsets_at_rate_one() -> None:
    clock = ManualClock(1_000 * MS)
    scheduler = make(bag(('/a', 0), ('/a', 100), ('/b', 250)), clock)
    assert drain(scheduler, clock) == [(1000, '/a@0'), (1100, '/a@100'), (1250, '/b@250')]


def test_rate_two_halves_every_gap_and_rate_half_doubles_it() -> None:
    clock = ManualClock()
    fast = make(bag(('/a', 0), ('/a', 100), ('/a', 300)), clock, rate=2.0)
    assert drain(fast, clock) == [(0, '/a@0'), (50, '/a@100'), (150, '/a@300')]
    clock = ManualClock()
    slow = make(bag(('/a', 0), ('/a', 100)), clock, rate=0.5)
    assert drain(slow, clock) == [(0, '/a@0'), (200, '/a@100')]


def test_the_first_message_waits_for_its_gap_from_the_bag_start() -> None:
    clock = ManualClock()
    scheduler = make(bag(('/a', 40)), clock)
    step = scheduler.poll()
    assert step == Step('wait', wait_ns=40 * MS)


def test_the_clock_between_messages_stays_below_a_message_that_is_late() -> None:
    clock = ManualClock()
    scheduler = make(bag(('/a', 0), ('/a', 40)), clock)
    assert scheduler.poll().kind == 'message'  # /a@0
    assert scheduler.poll() == Step('wait', wait_ns=40 * MS)
    clock.advance(30 * MS)
    assert scheduler.clock_ns() == scheduler.position_ns() == BAG_START + 30 * MS
    # The player is 5 ms late: the position passed /a@40, which is not out yet.
    clock.advance(15 * MS)
    assert scheduler.position_ns() == BAG_START + 45 * MS
    assert scheduler.clock_ns() == BAG_START + 40 * MS - 1
    assert scheduler.poll().kind == 'message'  # /a@40, with its clock at exactly 40 ms
    assert scheduler.clock_ns() == BAG_START + 45 * MS  # nothing pending any more


def test_start_offset_skips_earlier_messages_and_duration_ends_inclusively() -> None:
    clock = ManualClock()
    scheduler = make(bag(('/a', 0), ('/a', 100), ('/a', 200), ('/a', 300), ('/a', 400)), clock,
                     start_offset_ns=100 * MS, duration_ns=200 * MS)
    assert drain(scheduler, clock) == [(0, '/a@100'), (100, '/a@200'), (200, '/a@300')]


def test_loop_replays_the_window_again_from_its_start() -> None:
    clock = ManualClock()
    items = bag(('/a', 0), ('/a', 100))
    scheduler = Scheduler(lambda: iter(items), PlaybackOptions(loop=True), clock,
                          bag_start_ns=BAG_START)
    seen = []
    for _ in range(20):
        step = scheduler.poll()
        if step.kind == 'message':
            assert step.message is not None
            seen.append((clock.now_ns() // MS, step.message.data.decode()))
        else:
            clock.advance(step.wait_ns)
        if len(seen) == 5:
            break
    assert seen == [(0, '/a@0'), (100, '/a@100'), (100, '/a@0'), (200, '/a@100'),
                    (200, '/a@0')]
    assert scheduler.loops == 2


def test_pause_holds_the_position_and_resume_continues_without_skipping() -> None:
    clock = ManualClock()
    scheduler = make(bag(('/a', 0), ('/a', 100), ('/a', 200)), clock)
    assert scheduler.poll().kind == 'message'
    clock.advance(30 * MS)
    scheduler.pause()
    clock.advance(5_000 * MS)
    assert scheduler.poll().kind == 'paused'
    scheduler.resume()
    # 70 ms of bag time were left before /a@100 when paused.
    assert scheduler.poll() == Step('wait', wait_ns=70 * MS)
    assert drain(scheduler, clock) == [(5100, '/a@100'), (5200, '/a@200')]


def test_step_hands_out_the_next_message_at_once_while_paused() -> None:
    clock = ManualClock()
    scheduler = make(bag(('/a', 0), ('/a', 100), ('/a', 900)), clock, start_paused=True)
    assert scheduler.poll().kind == 'paused'
    first = scheduler.step()
    second = scheduler.step()
    assert first is not None and second is not None
    assert (first.data, second.data) == (b'/a@0', b'/a@100')
    scheduler.resume()
    assert scheduler.poll() == Step('wait', wait_ns=800 * MS)


def test_step_without_pause_is_refused() -> None:
    scheduler = make(bag(('/a', 0)), ManualClock())
    with pytest.raises(BagUsageError, match=r'step\(\) needs paused playback'):
        scheduler.step()


def test_a_rate_change_mid_gap_rescales_only_the_remaining_time() -> None:
    clock = ManualClock()
    scheduler = make(bag(('/a', 0), ('/a', 100)), clock)
    scheduler.poll()
    clock.advance(40 * MS)
    scheduler.set_rate(2.0)
    assert scheduler.poll() == Step('wait', wait_ns=30 * MS)


def test_topic_filter_and_remapping_apply_to_what_is_published() -> None:
    clock = ManualClock()
    scheduler = make(bag(('/a', 0), ('/b', 10), ('/a', 20)), clock,
                     topics=frozenset({'/a'}), remap={'/a': '/replay/a'})
    step = scheduler.poll()
    assert step.message is not None
    assert (step.message.topic, step.message.recorded_topic) == ('/replay/a', '/a')
    assert [item[1] for item in drain(scheduler, clock)] == ['/a@20']


@pytest.mark.parametrize(
    ('topic', 'type_name'),
    [
        ('/grasper/left/cable_target', 'jamming_interfaces/msg/CableTarget'),
        ('/grasper/pinch/_action/feedback', 'jamming_interfaces/action/Grasp_FeedbackMessage'),
        ('/grasper/set_line_pressure/_service_event',
         'jamming_interfaces/srv/SetLinePressure_Event'),
        ('/grasper/set_valve_state', 'std_msgs/msg/String'),
        ('/vacuum/setpoint', 'std_msgs/msg/Float64'),
        ('/innocent_name', 'jamming_interfaces/msg/CableTarget'),
    ],
)
def test_hardware_commanding_topics_are_not_replayed_by_default(topic: str, type_name: str
                                                                ) -> None:
    assert not SafetyFilter().allowed(topic, type_name)


def test_state_topics_are_replayed_by_default() -> None:
    safety = SafetyFilter()
    assert safety.allowed('/grasper_state', 'jamming_interfaces/msg/GrasperState')
    assert safety.allowed('/vacuum/pressure', 'sensor_msgs/msg/FluidPressure')
    assert safety.allowed('/grasper/left/cable_state', 'jamming_interfaces/msg/CableState')


def test_an_explicit_allow_pattern_lets_a_denied_topic_through() -> None:
    safety = SafetyFilter(allow=(r'/grasper/left/cable_target',))
    assert safety.allowed('/grasper/left/cable_target', 'jamming_interfaces/msg/CableTarget')
    assert not safety.allowed('/grasper/right/cable_target', 'jamming_interfaces/msg/CableTarget')


def test_denied_topics_are_skipped_in_playback_and_reported_with_the_pattern() -> None:
    clock = ManualClock()
    items = [
        message('/grasper/left/cable_target', 0, 'jamming_interfaces/msg/CableTarget'),
        message('/grasper_state', 10, 'jamming_interfaces/msg/GrasperState'),
    ]
    scheduler = make(items, clock, remap={'/grasper/left/cable_target': '/safe'})
    assert [item[1] for item in drain(scheduler, clock)] == ['/grasper_state@10']
    assert scheduler.skipped_topics == {
        '/grasper/left/cable_target':
            "/grasper/left/cable_target matches the deny pattern '.*/cable_target$'",
    }
    assert list(scheduler.denied_topics(
        {'/grasper/left/cable_target': 'jamming_interfaces/msg/CableTarget',
         '/grasper_state': 'jamming_interfaces/msg/GrasperState'})) == [
        '/grasper/left/cable_target']


@pytest.mark.parametrize('rate', [0.0, -1.0, float('nan'), float('inf')])
def test_a_rate_that_is_not_positive_and_finite_is_refused(rate: float) -> None:
    with pytest.raises(BagUsageError, match=r'playback rate must be a finite number > 0'):
        PlaybackOptions(rate=rate)


def test_an_invalid_allow_pattern_is_refused() -> None:
    with pytest.raises(BagUsageError, match=r"invalid allow pattern '\(unclosed'"):
        SafetyFilter(allow=('(unclosed',))
