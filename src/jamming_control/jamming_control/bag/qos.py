"""Offered QoS profiles as rosbag2 Jazzy stores them, without rclpy.

Jazzy's rosbag2 (``rosbag2_storage/src/rosbag2_storage/qos.cpp``, metadata version 9) encodes
each profile as a map with the keys, in order, ``history``, ``depth``, ``reliability``,
``durability``, ``deadline``, ``lifespan``, ``liveliness``, ``liveliness_lease_duration``,
``avoid_ros_namespace_conventions``. Policies are the rmw strings (``keep_last``,
``reliable``, ``transient_local``, ``automatic``, ...; ``unknown`` for an unknown value);
durations are ``{sec, nsec}`` maps of ``rmw_time_t``. The MCAP channel metadata key
``offered_qos_profiles`` holds ``YAML::Dump`` of the sequence of these maps (a string); the
``metadata.yaml`` of version 9 holds the sequence itself. Versions <= 8 stored the policies as
integers; :func:`load_qos_profiles` reads both, as rosbag2 does (it detects integers), and
maps the Foxy-era "infinite" durations to ``RMW_DURATION_INFINITE``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from jamming_control.errors import BagFormatError, BagUsageError

HISTORY_POLICIES = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY_POLICIES = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY_POLICIES = (
    'system_default', 'transient_local', 'volatile', 'unknown', 'best_available',
)
LIVELINESS_POLICIES = (
    'system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
    'best_available',
)
# Integer values of the rmw enums (rmw/types.h), used by metadata versions <= 8: the index in
# the tuples above is the enum value.

_NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class RmwTime:
    """An ``rmw_time_t``: whole seconds and nanoseconds, both non-negative."""

    sec: int
    nsec: int

    def __post_init__(self) -> None:
        if (
            isinstance(self.sec, bool) or isinstance(self.nsec, bool)
            or not isinstance(self.sec, int) or not isinstance(self.nsec, int)
            or self.sec < 0 or self.nsec < 0
        ):
            raise BagUsageError(
                f'a QoS duration needs non-negative integer sec and nsec, got '
                f'sec={self.sec!r} nsec={self.nsec!r}'
            )

    @classmethod
    def from_ns(cls, nanoseconds: int) -> RmwTime:
        """Split a non-negative duration in ns (rclpy ``Duration.nanoseconds``)."""
        if nanoseconds < 0:
            raise BagUsageError(f'a QoS duration cannot be negative, got {nanoseconds} ns')
        return cls(nanoseconds // _NS_PER_S, nanoseconds % _NS_PER_S)

    @property
    def nanoseconds(self) -> int:
        """The duration in nanoseconds."""
        return self.sec * _NS_PER_S + self.nsec


DURATION_UNSPECIFIED = RmwTime(0, 0)
# RMW_DURATION_INFINITE: INT64_MAX nanoseconds, as rmw splits it.
DURATION_INFINITE = RmwTime(9223372036, 854775807)
_FOXY_INFINITES = (
    RmwTime.from_ns(0x7FFFFFFFFFFFFFFF),  # CycloneDDS before RMW_DURATION_INFINITE
    RmwTime(0x7FFFFFFF, 0xFFFFFFFF),  # Fast-DDS
    RmwTime(0x7FFFFFFF, 0x7FFFFFFF),  # Connext
)


def _check_policy(name: str, value: str, allowed: Sequence[str]) -> None:
    if value not in allowed:
        raise BagUsageError(f'unknown {name} policy {value!r}; expected one of {list(allowed)}')


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile, as rosbag2 records it (rmw policy strings, rmw times).

    Defaults are rmw's ``rmw_qos_profile_default`` (keep_last 10, reliable, volatile,
    unspecified durations, system_default liveliness). Construction validates every field and
    raises :class:`BagUsageError` on a bad one.
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline: RmwTime = DURATION_UNSPECIFIED
    lifespan: RmwTime = DURATION_UNSPECIFIED
    liveliness: str = 'system_default'
    liveliness_lease_duration: RmwTime = DURATION_UNSPECIFIED
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        _check_policy('history', self.history, HISTORY_POLICIES)
        _check_policy('reliability', self.reliability, RELIABILITY_POLICIES)
        _check_policy('durability', self.durability, DURABILITY_POLICIES)
        _check_policy('liveliness', self.liveliness, LIVELINESS_POLICIES)
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise BagUsageError(f'QoS depth must be a non-negative integer, got {self.depth!r}')
        for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            if not isinstance(getattr(self, name), RmwTime):
                raise BagUsageError(f'QoS {name} must be an RmwTime, got {getattr(self, name)!r}')
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise BagUsageError('QoS avoid_ros_namespace_conventions must be a bool')

    @classmethod
    def from_rclpy(cls, profile: Any) -> QosProfile:
        """Convert an rclpy ``QoSProfile`` (duck-typed: no rclpy import here).

        Policies are read as ``profile.history.name.lower()`` etc.; durations through
        ``.nanoseconds``. rclpy's ``Duration.Infinite`` (INT64_MAX ns) becomes
        :data:`DURATION_INFINITE`.
        """

        def policy(value: Any) -> str:
            return str(getattr(value, 'name', value)).lower()

        def duration(value: Any) -> RmwTime:
            return RmwTime.from_ns(int(getattr(value, 'nanoseconds', value)))

        return cls(
            history=policy(profile.history),
            depth=int(profile.depth),
            reliability=policy(profile.reliability),
            durability=policy(profile.durability),
            deadline=duration(profile.deadline),
            lifespan=duration(profile.lifespan),
            liveliness=policy(profile.liveliness),
            liveliness_lease_duration=duration(profile.liveliness_lease_duration),
            avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
        )

    def to_node(self) -> dict[str, Any]:
        """The version-9 map, keys in rosbag2's order."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': {'sec': self.deadline.sec, 'nsec': self.deadline.nsec},
            'lifespan': {'sec': self.lifespan.sec, 'nsec': self.lifespan.nsec},
            'liveliness': self.liveliness,
            'liveliness_lease_duration': {
                'sec': self.liveliness_lease_duration.sec,
                'nsec': self.liveliness_lease_duration.nsec,
            },
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }


def _time_from_node(node: Any, key: str) -> RmwTime:
    if not isinstance(node, Mapping) or 'sec' not in node or 'nsec' not in node:
        raise BagFormatError(f'QoS {key} must be a map with sec and nsec, got {node!r}')
    try:
        time = RmwTime(int(node['sec']), int(node['nsec']))
    except (TypeError, ValueError, BagUsageError) as exc:
        raise BagFormatError(f'QoS {key} is not a valid duration: {node!r}') from exc
    return DURATION_INFINITE if time in _FOXY_INFINITES else time


def _policy_from_node(node: Any, key: str, allowed: Sequence[str], integers: bool) -> str:
    if integers:
        if isinstance(node, bool) or not isinstance(node, int) or not 0 <= node < len(allowed):
            raise BagFormatError(f'QoS {key} {node!r} is not a valid rmw enum value')
        return allowed[node]
    if not isinstance(node, str) or node not in allowed:
        raise BagFormatError(f'QoS {key} {node!r} is not one of {list(allowed)}')
    return node


def profile_from_node(node: Any) -> QosProfile:
    """Parse one profile map of any metadata version (integers <= 8, strings >= 9)."""
    required = (
        'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
        'liveliness_lease_duration', 'avoid_ros_namespace_conventions',
    )
    if not isinstance(node, Mapping):
        raise BagFormatError(f'a QoS profile must be a map, got {node!r}')
    missing = [key for key in required if key not in node]
    if missing:
        raise BagFormatError(f'QoS profile lacks {", ".join(missing)}')
    integers = isinstance(node['history'], int) and not isinstance(node['history'], bool)
    depth = node['depth']
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise BagFormatError(f'QoS depth {depth!r} is not a non-negative integer')
    avoid = node['avoid_ros_namespace_conventions']
    if not isinstance(avoid, bool):
        raise BagFormatError(f'QoS avoid_ros_namespace_conventions {avoid!r} is not a bool')
    return QosProfile(
        history=_policy_from_node(node['history'], 'history', HISTORY_POLICIES, integers),
        depth=depth,
        reliability=_policy_from_node(
            node['reliability'], 'reliability', RELIABILITY_POLICIES, integers
        ),
        durability=_policy_from_node(
            node['durability'], 'durability', DURABILITY_POLICIES, integers
        ),
        deadline=_time_from_node(node['deadline'], 'deadline'),
        lifespan=_time_from_node(node['lifespan'], 'lifespan'),
        liveliness=_policy_from_node(
            node['liveliness'], 'liveliness', LIVELINESS_POLICIES, integers
        ),
        liveliness_lease_duration=_time_from_node(
            node['liveliness_lease_duration'], 'liveliness_lease_duration'
        ),
        avoid_ros_namespace_conventions=avoid,
    )


def profiles_from_node(node: Any) -> list[QosProfile]:
    """Parse a sequence of profile maps (``None`` or an empty sequence gives ``[]``)."""
    if node is None:
        return []
    if not isinstance(node, list):
        raise BagFormatError(f'offered_qos_profiles must be a sequence, got {node!r}')
    return [profile_from_node(item) for item in node]


def dump_qos_profiles(profiles: Sequence[QosProfile]) -> str:
    """Serialize like rosbag2's ``serialize_rclcpp_qos_vector`` (``YAML::Dump``, version 9).

    The output is yaml-cpp's block style: ``- history: keep_last`` then the other keys
    indented by two spaces, durations as nested ``sec``/``nsec`` maps, no trailing newline;
    an empty list gives ``[]``.
    """
    if not profiles:
        return '[]'
    lines: list[str] = []
    for profile in profiles:
        lines.extend(_profile_lines(profile, ''))
    return '\n'.join(lines)


def _profile_lines(profile: QosProfile, indent: str) -> list[str]:
    lines: list[str] = []
    first = True
    for key, value in profile.to_node().items():
        lead = f'{indent}- ' if first else f'{indent}  '
        first = False
        if isinstance(value, dict):
            lines.append(f'{lead}{key}:')
            lines.append(f'{indent}    sec: {value["sec"]}')
            lines.append(f'{indent}    nsec: {value["nsec"]}')
        elif isinstance(value, bool):
            lines.append(f'{lead}{key}: {"true" if value else "false"}')
        else:
            lines.append(f'{lead}{key}: {value}')
    return lines


def load_qos_profiles(text: str) -> list[QosProfile]:
    """Parse an ``offered_qos_profiles`` channel-metadata string (``''`` gives ``[]``).

    Raises :class:`BagFormatError` naming the problem when the text is not such a list.
    """
    if not text.strip():
        return []
    try:
        node = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagFormatError(f'offered_qos_profiles is not valid YAML: {exc}') from exc
    return profiles_from_node(node)
