"""Which topics the recorder subscribes, with which type and QoS, as the ROS graph changes.

No ROS import: the recorder node feeds each poll of the graph in (the types every endpoint of a
topic announces, and its publishers' types and QoS) and applies the decision that comes back.

rosbag2 (jazzy) polls the graph every 100 ms and subscribes a topic only once it has a
publisher, so a publisher that comes and goes between two polls (``ros2 topic pub --once``
while another node already subscribes) is not recorded. Here a topic is subscribed *before*
any publisher exists when its type is known: given in the ``topics`` parameter
(``speed:std_msgs/msg/Float64``) or announced by a subscriber of the topic (the pump's inputs).
Such a *provisional* subscription is reliable and volatile (rosbag2's request for no offers,
compatible with every reliable publisher). When the first publishers are seen, the QoS rosbag2
would have chosen for them replaces it if it differs and nothing has been received yet (e.g.
best-effort or transient-local publishers); after that the topic is settled and not polled
again.
"""

from __future__ import annotations

import dataclasses
import enum
import re
from collections.abc import Sequence

from igp_sim.recording.qos import QosProfile, request_for_offers
from igp_sim.recording.schemas import normalize_type_name

__all__ = ['Action', 'Decision', 'TopicEntry', 'TopicPlan', 'parse_topic_entry']

_TYPE_RE = re.compile(r'^[a-zA-Z][a-zA-Z0-9_]*/([a-zA-Z][a-zA-Z0-9_]*/)?[a-zA-Z][a-zA-Z0-9_]*$')


@dataclasses.dataclass(frozen=True)
class TopicEntry:
    """One entry of the ``topics`` parameter: a topic name and, optionally, its type."""

    name: str
    type_name: str | None = None


def parse_topic_entry(entry: str) -> TopicEntry:
    """``NAME`` or ``NAME:pkg/msg/Type`` (``NAME:pkg/Type``); ``ValueError`` names the fault."""
    name, sep, type_name = entry.strip().partition(':')
    name = name.strip()
    if not name:
        raise ValueError(f'{entry!r} has no topic name (expected NAME or NAME:pkg/msg/Type)')
    if not sep:
        return TopicEntry(name)
    type_name = type_name.strip()
    if not _TYPE_RE.match(type_name):
        raise ValueError(f'{entry!r}: {type_name!r} is not a message type (expected '
                         'NAME:pkg/msg/Type, e.g. speed:std_msgs/msg/Float64)')
    return TopicEntry(name, normalize_type_name(type_name))


class Action(enum.Enum):
    """What the node is to do with a topic after a poll."""

    SUBSCRIBE = 'subscribe'  # create the subscription (``provisional`` says which kind)
    RESUBSCRIBE = 'resubscribe'  # replace the provisional subscription with ``request``
    SETTLE = 'settle'  # keep the subscription as it is; stop polling the topic


@dataclasses.dataclass(frozen=True)
class Decision:
    """A decision for one topic: the type to record, the subscription's QoS, and why."""

    action: Action
    type_name: str
    request: QosProfile
    provisional: bool = False
    #: publisher types other than ``type_name`` (they are not recorded), for a warning
    ignored_types: tuple[str, ...] = ()
    #: offers the kept subscription cannot connect to (reliable request, best-effort offer)
    incompatible: bool = False


@dataclasses.dataclass
class _State:
    entry: TopicEntry
    type_name: str | None = None
    request: QosProfile | None = None
    provisional: bool = False
    settled: bool = False


class TopicPlan:
    """Subscription decisions for the recorder's topics (resolved names), poll by poll."""

    def __init__(self, entries: Sequence[TopicEntry], depth: int) -> None:
        self.depth = depth
        self._states = {entry.name: _State(entry) for entry in entries}

    @property
    def topics(self) -> list[str]:
        """Every topic to record, in the parameter's order."""
        return list(self._states)

    def pending(self) -> list[str]:
        """Topics still to look for in the graph (not subscribed, or provisionally)."""
        return [name for name, state in self._states.items() if not state.settled]

    def subscribed(self, topic: str) -> bool:
        """True once ``topic`` has a subscription (provisional or settled)."""
        return self._states[topic].request is not None

    def drop(self, topic: str) -> None:
        """Stop considering ``topic`` (it cannot be recorded)."""
        self._states[topic].settled = True

    def decide(self, topic: str, endpoint_types: Sequence[str],
               publishers: Sequence[tuple[str, QosProfile]], received: bool) -> Decision | None:
        """The decision for ``topic`` after a poll, or None (nothing to do yet).

        ``endpoint_types``: the types the graph lists for the topic (publishers and
        subscribers); ``publishers``: (type, offered QoS) of each publisher; ``received``:
        whether the current subscription has delivered a message.
        """
        state = self._states[topic]
        if state.settled:
            return None
        if state.request is None:
            decision = self._first(state, endpoint_types, publishers)
        else:
            decision = self._provisional(state, publishers, received)
        if decision is not None:
            state.type_name = decision.type_name
            state.request = decision.request
            state.provisional = decision.provisional
            state.settled = not decision.provisional
        return decision

    def _first(self, state: _State, endpoint_types: Sequence[str],
               publishers: Sequence[tuple[str, QosProfile]]) -> Decision | None:
        if publishers:
            types = sorted({t for t, _ in publishers})
            chosen = state.entry.type_name if state.entry.type_name in types else types[0]
            offers = [qos for t, qos in publishers if t == chosen]
            return Decision(Action.SUBSCRIBE, chosen, request_for_offers(offers, self.depth),
                            ignored_types=tuple(t for t in types if t != chosen))
        known = state.entry.type_name or (sorted(set(endpoint_types))[0] if endpoint_types
                                          else None)
        if known is None:
            return None
        return Decision(Action.SUBSCRIBE, known, request_for_offers([], self.depth),
                        provisional=True)

    def _provisional(self, state: _State, publishers: Sequence[tuple[str, QosProfile]],
                     received: bool) -> Decision | None:
        assert state.type_name is not None and state.request is not None
        offers = [qos for t, qos in publishers if t == state.type_name]
        ignored = tuple(sorted({t for t, _ in publishers if t != state.type_name}))
        if not offers:
            return None
        wanted = request_for_offers(offers, self.depth)
        if wanted != state.request and not received:
            return Decision(Action.RESUBSCRIBE, state.type_name, wanted, ignored_types=ignored)
        incompatible = any(q.reliability == 'best_effort' for q in offers) and \
            state.request.reliability == 'reliable'
        return Decision(Action.SETTLE, state.type_name, state.request, ignored_types=ignored,
                        incompatible=incompatible)
