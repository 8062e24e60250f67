"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``) and the choices it makes.

``QosProfile`` is a plain value (no rclpy import); ``to_yaml``/``from_yaml`` read and write the
rosbag2 metadata version 9 format (policies as strings, durations as ``{sec, nsec}``) and read
the integer policies of older bags. ``request_for_offers`` is rosbag2's
``adapt_request_to_offers`` (the recorder's subscription), ``offer_for_recording`` its
``adapt_offer_to_recorded_offers`` (the player's publisher).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import Any

import yaml

__all__ = ['QosProfile', 'INFINITE_NS', 'to_yaml', 'from_yaml', 'from_rclpy', 'to_rclpy',
           'request_for_offers', 'offer_for_recording']

#: RMW_DURATION_INFINITE in nanoseconds ({sec: 9223372036, nsec: 854775807}).
INFINITE_NS = 2**63 - 1

_HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
_RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
_DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
_LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
               'best_available')


@dataclasses.dataclass(frozen=True)
class QosProfile:
    """One QoS profile; policies are rmw's lower-case names, durations in ns."""

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = 'system_default'
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def as_yaml_dict(self) -> dict[str, Any]:
        """The mapping rosbag2 (metadata version 9) writes for this profile."""
        return {
            'history': self.history,
            'depth': int(self.depth),
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration(self.deadline_ns),
            'lifespan': _duration(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': bool(self.avoid_ros_namespace_conventions),
        }


def _duration(ns: int) -> dict[str, int]:
    return {'sec': int(ns) // 1_000_000_000, 'nsec': int(ns) % 1_000_000_000}


def _policy(value: Any, names: tuple[str, ...], what: str) -> str:
    """A policy from a v9 string or a pre-v9 integer."""
    if isinstance(value, bool):
        raise ValueError(f'QoS {what}: {value!r} is not a policy')
    if isinstance(value, int):
        if 0 <= value < len(names):
            return names[value]
        raise ValueError(f'QoS {what}: unknown policy number {value}')
    text = str(value).strip().lower()
    if text not in names:
        raise ValueError(f'QoS {what}: unknown policy {value!r}; known: {", ".join(names)}')
    return text


def _ns(node: Any, what: str) -> int:
    if not isinstance(node, dict) or 'sec' not in node or 'nsec' not in node:
        raise ValueError(f'QoS {what}: expected {{sec, nsec}}, got {node!r}')
    sec, nsec = int(node['sec']), int(node['nsec'])
    # Foxy-era "infinite" values (rosbag2_storage/qos.cpp) map to RMW_DURATION_INFINITE.
    if (sec, nsec) in ((0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)) or \
            sec * 1_000_000_000 + nsec >= INFINITE_NS:
        return INFINITE_NS
    return sec * 1_000_000_000 + nsec


def to_yaml(profiles: Sequence[QosProfile]) -> str:
    """rosbag2's ``serialize_rclcpp_qos_vector`` (version 9): a YAML sequence of mappings."""
    if not profiles:
        return '[]'
    return yaml.safe_dump([p.as_yaml_dict() for p in profiles], sort_keys=False,
                          default_flow_style=False)


def profile_from_dict(node: dict[str, Any]) -> QosProfile:
    """One profile from its YAML mapping (any rosbag2 metadata version >= 4)."""
    return QosProfile(
        history=_policy(node.get('history', 'keep_last'), _HISTORY, 'history'),
        depth=int(node.get('depth', 0)),
        reliability=_policy(node.get('reliability', 'reliable'), _RELIABILITY, 'reliability'),
        durability=_policy(node.get('durability', 'volatile'), _DURABILITY, 'durability'),
        deadline_ns=_ns(node.get('deadline', {'sec': 0, 'nsec': 0}), 'deadline'),
        lifespan_ns=_ns(node.get('lifespan', {'sec': 0, 'nsec': 0}), 'lifespan'),
        liveliness=_policy(node.get('liveliness', 'automatic'), _LIVELINESS, 'liveliness'),
        liveliness_lease_duration_ns=_ns(
            node.get('liveliness_lease_duration', {'sec': 0, 'nsec': 0}),
            'liveliness_lease_duration'),
        avoid_ros_namespace_conventions=bool(node.get('avoid_ros_namespace_conventions', False)),
    )


def from_yaml(text: str | list[Any] | None) -> list[QosProfile]:
    """Parse ``offered_qos_profiles`` (a YAML string, or an already parsed sequence)."""
    if text is None or text == '':
        return []
    data = yaml.safe_load(text) if isinstance(text, str) else text
    if data is None:
        return []
    if not isinstance(data, list) or not all(isinstance(d, dict) for d in data):
        raise ValueError(f'offered_qos_profiles: expected a sequence of mappings, got {data!r}')
    return [profile_from_dict(d) for d in data]


def from_rclpy(qos: Any) -> QosProfile:
    """Convert an ``rclpy.qos.QoSProfile`` (e.g. from ``get_publishers_info_by_topic``)."""
    def name(policy: Any, names: tuple[str, ...], what: str) -> str:
        label = getattr(policy, 'name', None)
        return _policy(label if label is not None else int(policy), names, what)

    def ns(duration: Any) -> int:
        return min(int(getattr(duration, 'nanoseconds', duration)), INFINITE_NS)

    return QosProfile(
        history=name(qos.history, _HISTORY, 'history'),
        depth=int(qos.depth),
        reliability=name(qos.reliability, _RELIABILITY, 'reliability'),
        durability=name(qos.durability, _DURABILITY, 'durability'),
        deadline_ns=ns(qos.deadline),
        lifespan_ns=ns(qos.lifespan),
        liveliness=name(qos.liveliness, _LIVELINESS, 'liveliness'),
        liveliness_lease_duration_ns=ns(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
    )


def to_rclpy(profile: QosProfile) -> Any:
    """An ``rclpy.qos.QoSProfile`` for ``profile``; unknown policies become system defaults."""
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    def enum(cls: Any, value: str) -> Any:
        member = getattr(cls, value.upper(), None)
        if member is None or value == 'unknown':
            return cls.SYSTEM_DEFAULT
        return member

    history = enum(HistoryPolicy, profile.history)
    depth = profile.depth
    if history in (HistoryPolicy.SYSTEM_DEFAULT, HistoryPolicy.KEEP_LAST) and depth <= 0:
        history, depth = HistoryPolicy.KEEP_LAST, 10
    kwargs: dict[str, Any] = dict(
        history=history, depth=depth,
        reliability=enum(ReliabilityPolicy, profile.reliability),
        durability=enum(DurabilityPolicy, profile.durability),
        liveliness=enum(LivelinessPolicy, profile.liveliness),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)
    for key, ns in (('deadline', profile.deadline_ns), ('lifespan', profile.lifespan_ns),
                    ('liveliness_lease_duration', profile.liveliness_lease_duration_ns)):
        if 0 < ns < INFINITE_NS:
            kwargs[key] = Duration(nanoseconds=ns)
    return QoSProfile(**kwargs)


def request_for_offers(offers: Iterable[QosProfile], depth: int = 10) -> QosProfile:
    """The subscription QoS that connects to all ``offers`` (rosbag2 ``adapt_request_to_offers``).

    Reliable only if every publisher is reliable, transient-local only if every publisher is;
    deadline and liveliness stay unspecified so they are compatible with any offer.
    """
    offers = list(offers)
    reliable = bool(offers) and all(o.reliability == 'reliable' for o in offers)
    latched = bool(offers) and all(o.durability == 'transient_local' for o in offers)
    return QosProfile(history='keep_last', depth=depth,
                      reliability='reliable' if reliable or not offers else 'best_effort',
                      durability='transient_local' if latched else 'volatile')


def offer_for_recording(offers: Sequence[QosProfile], depth: int = 10) -> QosProfile:
    """The publisher QoS for replay (rosbag2 ``adapt_offer_to_recorded_offers``).

    If all recorded offers agree on the policies that affect compatibility, that profile with a
    keep-last history of ``depth``; otherwise (or with none recorded) the default profile.
    """
    if not offers:
        return QosProfile(depth=depth)
    first = offers[0]

    def key(p: QosProfile) -> tuple[Any, ...]:
        return (p.reliability, p.durability, p.deadline_ns, p.liveliness,
                p.liveliness_lease_duration_ns)

    if all(key(o) == key(first) for o in offers):
        return dataclasses.replace(first, history='keep_last', depth=depth)
    return QosProfile(depth=depth)
