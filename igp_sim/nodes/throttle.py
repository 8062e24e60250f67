"""Warnings that a client can provoke at any rate, logged at most once per interval (no ROS).

``WarningThrottle(log, interval)`` logs a warning of a given kind at once, then holds back
the warnings of that kind for ``interval`` seconds of steady time and says with the next one
how many it held back. Kinds are the caller's (an input name; a clock reason without its
figures), so one noisy kind never hides another.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable

__all__ = ['WarningThrottle', 'kind_of']


class WarningThrottle:
    """At most one warning per kind and ``interval`` s (see the module docstring)."""

    def __init__(self, log: Callable[[str], object], interval: float,
                 held_text: str = 'more like it since the last warning',
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._log, self._interval, self._held_text, self._clock = log, interval, held_text, clock
        self._last: dict[str, tuple[float, int]] = {}  # kind -> (last logged, held back)

    def warn(self, kind: str, text: str) -> bool:
        """Log ``text`` unless a warning of ``kind`` went out less than ``interval`` ago;
        whether it was logged.
        """
        now = self._clock()
        last, held = self._last.get(kind, (-math.inf, 0))
        if now - last < self._interval:
            self._last[kind] = (last, held + 1)
            return False
        self._log(text + (f' ({held} {self._held_text})' if held else ''))
        self._last[kind] = (now, 0)
        return True


def kind_of(reason: str) -> str:
    """The kind of a warning's reason: its text with the figures left out (``the clock jumped
    back by 0.5 s`` and ``... by 7 s`` are one kind).
    """
    return re.sub(r'[-+]?\d[\d.]*(e[-+]?\d+)?', '#', reason)
