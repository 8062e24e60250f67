"""When the recorder stores the pump's parameters again: the state behind it (no ROS).

The recorder stores the parameters of the node publishing ``pressure`` as a
``pump_parameters`` Metadata record. They are stale after the pump restarts (a new publisher
on the topic, perhaps with other fixed parameters such as ``teeth_pinion``) or after a live
parameter changes. ``SnapshotTracker`` decides when to fetch them again and builds the record
to store from a parameter event, storing nothing when nothing changed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

__all__ = ['SnapshotTracker']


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
