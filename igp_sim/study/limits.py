"""How big a study may be, and how long it waits for workers: checked before anything runs.

A sweep refuses a study of more points than ``--max-points`` (``MAX_POINTS``) or than half the
available memory holds at ``BYTES_PER_POINT`` (``check_size``), naming what was asked, its
size and the limit; the size is known from the design space without generating a point
(``DesignSpace.size``). Light to import: the command line reads the defaults from here.
"""

from __future__ import annotations

from pathlib import Path

from igp_sim.parameters import ParameterError
from igp_sim.study.space import DesignSpace

__all__ = ['MAX_POINTS', 'BYTES_PER_POINT', 'WORKER_WAIT', 'available_memory', 'check_size',
           'check_count']

#: Memory a point of a sweep needs until the end (its row in the result and the merged
#: file, its id), bytes: what ``check_size`` divides the available memory by.
BYTES_PER_POINT = 8192
#: Points a sweep takes at most unless ``--max-points`` says otherwise.
MAX_POINTS = 1_000_000

#: Seconds a Dask executor waits for a worker (at the start, or after losing them all).
WORKER_WAIT = 60.0


def available_memory() -> int | None:
    """Bytes of memory available to new allocations (Linux: MemAvailable), None if unknown."""
    try:
        for line in Path('/proc/meminfo').read_text().splitlines():
            if line.startswith('MemAvailable:'):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_size(space: DesignSpace, method: str, points: int | None,
               max_points: int = MAX_POINTS) -> int:
    """The number of points of the study (``DesignSpace.size``, nothing generated), or
    ``ParameterError`` as ``check_count``.
    """
    return check_count(space.size(method, points), space.describe(method, points),
                       max_points)


def check_count(size: int, asked: str, max_points: int = MAX_POINTS) -> int:
    """``size`` if a study of that many points (``asked``: what was asked, in words) fits,
    else ``ParameterError`` naming what was asked, its size and the limit: ``max_points`` or
    what half the available memory holds at ``BYTES_PER_POINT``, whichever is lower.
    """
    if max_points < 1:
        raise ParameterError(f'--max-points must be a positive integer, got {max_points}')
    limit, why = max_points, '--max-points'
    memory = available_memory()
    if memory is not None and memory // 2 // BYTES_PER_POINT < limit:
        limit = memory // 2 // BYTES_PER_POINT
        why = (f'half of the {memory / 2**30:.1f} GiB of memory available, at about '
               f'{BYTES_PER_POINT} bytes a point')
    if size > limit:
        raise ParameterError(
            f'{asked} is {size:,} points; the limit is {limit:,} points ({why}): narrow the '
            'ranges, or split the study over several --out files'
            + (', or raise --max-points' if why == '--max-points' else ''))
    return size
