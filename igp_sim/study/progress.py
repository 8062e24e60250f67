"""A progress bar on stderr: points done, rate and time left (no dependency)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``update(n)`` after each batch; redrawn at most every ``interval`` s (a terminal gets
    one line rewritten in place, a pipe or file a new line at most every 5 s).
    """

    def __init__(self, total: int, stream: TextIO | None = None, enabled: bool = True,
                 interval: float = 0.2, label: str = 'points') -> None:
        self.total = total
        self.done = 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.interval = interval if self.tty else 5.0
        self.label = label
        self.start = time.monotonic()
        self._drawn = -1e9

    def update(self, count: int) -> None:
        self.done += count
        now = time.monotonic()
        if self.enabled and (now - self._drawn >= self.interval or self.done >= self.total):
            self._drawn = now
            self._draw(now)

    def text(self, now: float | None = None) -> str:
        now = time.monotonic() if now is None else now
        elapsed = max(now - self.start, 1e-9)
        rate = self.done / elapsed
        left = (self.total - self.done) / rate if rate > 0 else float('inf')
        width = 24
        filled = int(width * self.done / self.total) if self.total else width
        eta = _clock(left) if left != float('inf') else '--:--'
        return (f'[{"#" * filled}{"." * (width - filled)}] {self.done}/{self.total} '
                f'{self.label}  {rate:.1f}/s  {_clock(elapsed)} elapsed  {eta} left')

    def _draw(self, now: float) -> None:
        end = '\r' if self.tty and self.done < self.total else '\n'
        self.stream.write(self.text(now).ljust(78) + end)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self.done < self.total:
            self.stream.write('\n')
            self.stream.flush()


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f'{hours}:{minutes:02d}:{secs:02d}' if hours else f'{minutes}:{secs:02d}'
