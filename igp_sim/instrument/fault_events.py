"""The start and end of each fault as it acted: ``FaultEvent`` and the ``EdgeTracker`` that
finds them in the masks of the samples (or messages) a fault acted on. No ROS.

A fault's events come in pairs per run of consecutive samples it acted on: ``start`` with the
index of the run's first sample, ``end`` with the index of its last one (an intermittent fault
has one pair per on-time). They are found from what ``Instrument.process`` and
``Instrument.message_fate`` did, never from the fault's declared window: a triggered fault
reports the sample its trigger fired on. An ``end`` is reported as soon as it is known: in the
same call when the next sample is known to be off (its window is over, or its on/off pattern
says so), else with the first call that sees the next sample off; a fault cleared or replaced
while it acts ends at the last sample it acted on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from igp_sim.instrument.activity import whole

__all__ = ['FaultEvent', 'EdgeTracker', 'EDGES']

#: The two edges of a run, in the order they occur.
EDGES = ('start', 'end')


@dataclasses.dataclass(frozen=True)
class FaultEvent:
    """One edge of a run of samples a fault acted on."""

    name: str  #: the fault's name (unique in its list)
    kind: str  #: its kind (``stuck``, ``dropout``, ...)
    channel: str  #: ``p1``, ``p2``, ``both`` (both, for message kinds), ``t``, ``angle``
    edge: str  #: ``start`` or ``end``
    index: int  #: stream index of the run's first (start) or last (end) sample
    t: float  #: its stream time, s (index / sample_rate)


class EdgeTracker:
    """The runs of one fault over consecutive stream indices, fed one chunk of its mask at a
    time; ``emit(edge, index)`` is called at each start and end.
    """

    def __init__(self, emit: Callable[[str, int], None]) -> None:
        self._emit = emit
        self.open: int | None = None  #: first index of the run in progress, or None
        self.last_on = -1  #: the last index the fault acted on (-1: none yet)

    @property
    def on(self) -> bool:
        """True while a run is open (the fault acted on the last index fed)."""
        return self.open is not None

    def feed(self, first: int, mask: np.ndarray, off_next: bool) -> None:
        """The mask (bool) of indices ``first ..``; ``off_next``: the index after them is
        known not to be acted on (the open run, if any, ends at the last one).
        """
        n = len(mask)
        if self.open is not None and first != self.last_on + 1:
            self.close()  # (not contiguous: the run ended where it was last seen)
        if n and self.open is not None and (mask is whole(n) or mask.all()):
            # (the run goes on: the common case)
            self.last_on = first + n - 1
        elif n and self.open is None and not mask.any():
            pass
        elif n:
            m = mask.astype(np.int8)
            d = np.diff(m, prepend=np.int8(self.open is not None))
            for i in np.flatnonzero(d):
                if d[i] > 0:
                    self.open = first + int(i)
                    self._emit('start', self.open)
                else:
                    self._emit('end', first + int(i) - 1)
                    self.open = None
            hits = np.flatnonzero(m)
            if len(hits):
                self.last_on = first + int(hits[-1])
        if off_next:
            self.close()

    def close(self) -> None:
        """End the open run (if any) at the last index acted on."""
        if self.open is not None:
            self.open = None
            self._emit('end', self.last_on)
