"""DriverTopics.discovery: a driver commanded over a topic counts once that topic matched."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from jamming_control.nodes.mode_manager_topics import DriverTopics
from jamming_sim.rig_description import load_rig_description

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
