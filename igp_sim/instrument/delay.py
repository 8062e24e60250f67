"""A delay line of whole messages, released in order by stream time (no ROS)."""

from __future__ import annotations

import collections
from typing import Any

__all__ = ['DelayLine']


class DelayLine:
    """FIFO of held messages: each is released once the stream time reaches its release
    time, and never before an earlier one (the topic's ``t`` stays increasing).
    """

    def __init__(self) -> None:
        self._held: collections.deque[tuple[float, Any]] = collections.deque()

    def __len__(self) -> int:
        return len(self._held)

    def push(self, release_t: float, item: Any) -> None:
        """Hold ``item`` until stream time ``release_t`` s."""
        self._held.append((release_t, item))

    def pop_due(self, now_t: float) -> list[Any]:
        """The held items due at stream time ``now_t`` s, in the order they were pushed."""
        out = []
        while self._held and self._held[0][0] <= now_t:
            out.append(self._held.popleft()[1])
        return out

    def clear(self) -> int:
        """Drop everything held; how many were dropped."""
        n = len(self._held)
        self._held.clear()
        return n
