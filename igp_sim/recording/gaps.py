"""Messages that never reached the recorder, counted from the publishers' sequence numbers.

DDS numbers each publisher's messages 1, 2, 3, ...; a reliable keep-last publisher whose history
is full drops its oldest unacknowledged message, and a best-effort one loses what the transport
drops. The recorder cannot get such messages back, but it can say that they were lost: a jump
in the sequence numbers of a topic with one publisher is counted here (with several publishers
the numbers interleave and say nothing). No ROS import.
"""

from __future__ import annotations

__all__ = ['SequenceGaps']


class SequenceGaps:
    """Per-topic count of messages skipped by the publisher's sequence numbers."""

    def __init__(self, report_every_ns: int = 5_000_000_000) -> None:
        self.lost: dict[str, int] = {}
        self._last: dict[str, int] = {}
        self._reported: dict[str, tuple[int, int]] = {}  # topic -> (time, lost) last reported
        self._report_every_ns = report_every_ns

    def skipped(self, topic: str, sequence: int) -> int:
        """Record ``sequence`` (0 = unknown); return how many numbers it skipped since the last.

        A number at or below the last one (a new or restarted publisher) skips nothing. The
        caller decides whether the skip is a loss (one publisher) and then calls ``count``.
        """
        last = self._last.get(topic)
        if sequence <= 0:
            return 0
        self._last[topic] = sequence
        if last is None or sequence <= last:
            return 0
        return sequence - last - 1

    def count(self, topic: str, missing: int) -> None:
        """Count ``missing`` lost messages of ``topic``."""
        if missing > 0:
            self.lost[topic] = self.lost.get(topic, 0) + missing

    def due(self, topic: str, now_ns: int) -> int:
        """Losses of ``topic`` not reported yet if a report is due at ``now_ns`` (else 0).

        The first loss is due at once, later ones at most every ``report_every_ns``.
        """
        lost = self.lost.get(topic, 0)
        when, reported = self._reported.get(topic, (None, 0))
        if lost == reported or (when is not None and now_ns - when < self._report_every_ns):
            return 0
        self._reported[topic] = (now_ns, lost)
        return lost - reported

    def summary(self) -> str:
        """``/a 3, /b 1`` (topics with losses), or ``''``."""
        return ', '.join(f'{topic} {n}' for topic, n in sorted(self.lost.items()) if n)
