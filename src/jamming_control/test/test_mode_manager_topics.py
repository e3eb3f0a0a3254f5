"""DriverTopics: discovery of a driver commanded over a topic, and taking the data topics."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import rclpy
from jamming_control.nodes.mode_manager_topics import DriverTopics
from jamming_sim.rig_description import load_rig_description
from rclpy.context import Context
from rclpy.node import Node

from jamming_interfaces.msg import CableState

RIG = load_rig_description(Path(__file__).resolve().parents[3] / 'config' / 'rig_sim.yaml')


class GraphNode:
    """Stands in for rclpy's node: records subscriptions (the graph is not what is tested)."""

    def create_subscription(self, *_args: Any, **_kwargs: Any) -> object:
        return object()


class ReadyClient:
    def __init__(self, name: str) -> None:
        self.srv_name = f'/{name}'

    def service_is_ready(self) -> bool:
        return True


class CommandPublisher:
    def __init__(self, topic: str) -> None:
        self.topic_name = f'/{topic}'
        self.subscribers = 0

    def get_subscription_count(self) -> int:
        return self.subscribers


def test_the_turnbuckles_wait_for_a_subscriber_of_cable_target_even_with_services_and_data(
        ) -> None:
    drivers = [*RIG.regulators, 'valves', 'turnbuckles']
    services = {d: [ReadyClient(f'{d}/service')] for d in drivers}
    cable_target = CommandPublisher('turnbuckles/cable_target')
    topics = DriverTopics(GraphNode(), RIG, 'valves', 'turnbuckles', lambda: None, services,
                          commanded={'turnbuckles': [cable_target]})
    for slot in [*topics.regulator_state.values(), topics.valve_state,
                 *topics.cable_state.values()]:
        slot.msg, slot.at = object(), 1.0  # every state topic delivered

    missing, seen = topics.discovery(10.0)
    assert missing == {'turnbuckles': 'subscriber of turnbuckles/cable_target'}
    assert 'turnbuckles' not in seen

    cable_target.subscribers = 1
    missing, seen = topics.discovery(11.0)
    assert missing == {}
    assert topics.discovered_at['turnbuckles'] == 11.0

    cable_target.subscribers = 0  # latched: a driver lost later shows as its link
    missing, _seen = topics.discovery(12.0)
    assert missing == {}


def test_take_keeps_each_fingers_newest_cable_state_stamped_when_it_arrived() -> None:
    context = Context()
    rclpy.init(context=context)
    driver = Node('fake_turnbuckles', context=context)
    taker = Node('topics_taker', context=context, start_parameter_services=False)
    try:
        topics = DriverTopics(GraphNode(), RIG, 'valves', 'turnbuckles', lambda: None, {},
                              taker=taker)
        publisher = driver.create_publisher(CableState, '/turnbuckles/cable_states', 20)
        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() == 0:
            assert time.monotonic() < deadline, 'the taker never matched'
            time.sleep(0.05)
        sent_from = time.monotonic()
        for finger, travel_mm in (('left', 1), ('right', 2), ('left', 3), ('right', 4),
                                  ('left', 5)):
            publisher.publish(CableState(finger=finger, cable_travel_m=travel_mm / 1000.0))
        time.sleep(0.5)  # delivered into the taker's queue; nothing spins it
        topics.take()
        taken_at = time.monotonic()
        left, right = topics.cable_state['left'], topics.cable_state['right']
        assert (left.msg.cable_travel_m, right.msg.cable_travel_m) == (0.005, 0.004)
        assert sent_from <= right.at <= left.at <= taken_at - 0.4  # arrival, not take time
        topics.take()  # the queue was drained: nothing changes
        assert left.msg.cable_travel_m == 0.005
    finally:
        taker.destroy_node()
        driver.destroy_node()
        rclpy.try_shutdown(context=context)
