"""When the recorder stores the pump's parameters again: the state behind it (no ROS).

The recorder stores the parameters of the node publishing ``pressure`` as a
``pump_parameters`` Metadata record. They are stale after the pump restarts (a new publisher
on the topic, perhaps with other fixed parameters such as ``teeth_pinion``) or after a live
parameter changes. ``SnapshotTracker`` decides when to fetch them again and builds the record
to store from a parameter event, storing nothing when nothing changed.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ['SnapshotTracker', 'snapshot_of', 'is_pump_topic', 'RECORDED_PARAMETER',
           'PUMP_METADATA']

#: Name of the Metadata record in which the recorder stores the pump node's parameters.
PUMP_METADATA = 'pump_parameters'

#: replay_node's read-only parameter holding the recording's pump parameters (JSON), so that a
#: replay recorded again keeps the pump's parameters, not the player's.
RECORDED_PARAMETER = 'recorded_pump_parameters'
#: The parameter that tells a pump node from another publisher of the topic.
PUMP_MARKER = 'teeth_pinion'


def is_pump_topic(topic: str) -> bool:
    """Whether ``topic`` is a pump's pressure topic (``pressure`` in any namespace)."""
    return topic.rsplit('/', 1)[-1] == 'pressure'


def snapshot_of(node: str, values: Mapping[str, Any]) -> dict[str, str] | None:
    """The ``pump_parameters`` record for the parameters ``values`` (Python values) of the
    node ``node`` publishing the pump's topic: ``node``, then each ``name: repr(value)`` in
    name order, if it is a pump (it has ``teeth_pinion``); the recorded pump's record, plus
    ``replayed_by``, if it is a replay_node carrying one; else None (nothing to store).
    """
    if PUMP_MARKER in values:
        return {'node': node, **{name: repr(values[name]) for name in sorted(values)}}
    text = values.get(RECORDED_PARAMETER)
    if not isinstance(text, str) or not text:
        return None
    try:
        recorded = json.loads(text)
    except ValueError:
        return None
    if not isinstance(recorded, dict) or PUMP_MARKER not in recorded or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in recorded.items()):
        return None
    return {**recorded, 'node': recorded.get('node', ''), 'replayed_by': node}


class SnapshotTracker:
    """Publisher identities seen on the pump's topic, and the last snapshot stored.

    Snapshot values are text (``repr`` of the parameter's Python value), keyed by parameter
    name, plus ``node`` (the pump node's fully qualified name).
    """

    def __init__(self) -> None:
        self.node: str | None = None  #: fully qualified name of the pump node, once known
        self.last: dict[str, str] | None = None  #: the snapshot stored last
        self.stored = 0  #: snapshots stored so far
        self._publishers: frozenset[bytes] = frozenset()

    def new_publisher(self, publishers: Iterable[bytes]) -> bool:
        """Record the topic's publisher identities (DDS GIDs); True if one appeared that was
        not there before (the pump started or restarted). An empty set (the pump is gone)
        keeps the old ones, so the same pump coming back is no news.
        """
        current = frozenset(publishers)
        if not current:
            return False
        appeared = bool(current - self._publishers)
        self._publishers = current
        return appeared

    def store(self, data: Mapping[str, str]) -> dict[str, str]:
        """Note that ``data`` was stored (a full snapshot); return it."""
        self.last = dict(data)
        self.node = self.last.get('node', self.node)
        self.stored += 1
        return self.last

    def after_event(self, node: str, changes: Mapping[str, str],
                    deleted: Iterable[str] = ()) -> dict[str, str] | None:
        """The snapshot to store after a parameter event of ``node`` (changed or new values
        as text, names deleted), or None if it is another node's, comes before the first full
        snapshot, or changes nothing.
        """
        if self.last is None or node != self.node:
            return None
        updated = dict(self.last)
        updated.update(changes)
        for name in deleted:
            updated.pop(name, None)
        if updated == self.last:
            return None
        return updated
