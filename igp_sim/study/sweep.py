"""Run a sweep: evaluate the unfinished design points on an executor, store rows as they come.

``run_sweep`` skips the points whose id the store already holds (resume), sends the rest in
batches, adds each batch's rows to the store as it completes, and always closes the store
(also on Ctrl-C), so ``--out`` is a valid file with every finished row. ``summary`` is what
``igp-sim sweep --json`` prints.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from igp_sim.study.executors import batches
from igp_sim.study.grooves import GROOVE_NAMES
from igp_sim.study.metrics import METRICS
from igp_sim.study.progress import Progress
from igp_sim.study.space import point_id
from igp_sim.study.store import ResultStore

__all__ = ['run_sweep', 'SweepResult', 'best_rows', 'clip_mode', 'CHUNK']

#: Points taken from the design space at a time: their batches are sent, their rows stored,
#: before the next are generated (memory stays bounded whatever the study's size).
CHUNK = 8192


def clip_mode(names: Sequence[str]) -> bool:
    """Whether a study varying ``names`` reuses each geometry's polygons for its grooves."""
    return any(name in GROOVE_NAMES for name in names)


class SweepResult:
    """What a sweep did: the rows of this study (all of them, finished before or now), the
    number evaluated now, wall seconds and CPU seconds of the evaluations.
    """

    def __init__(self, rows: list[dict[str, Any]], evaluated: int, seconds: float,
                 cpu_seconds: float) -> None:
        self.rows = rows
        self.evaluated = evaluated
        self.seconds = seconds
        self.cpu_seconds = cpu_seconds

    def summary(self) -> dict[str, Any]:
        """``{"points", "failed", "seconds", "points_per_second", "best": {metric: row}}``:
        points of the study, those whose status is not ok, wall seconds of this run (from
        ``started``: for ``igp-sim sweep`` the process start), points evaluated per wall
        second in this run, and per metric the ok row that minimises it
        (``p_min``: maximises it, the least suction).
        """
        failed = sum(1 for r in self.rows if r['status'] != 'ok')
        return {
            'points': len(self.rows), 'failed': failed, 'seconds': self.seconds,
            'points_per_second': self.evaluated / self.seconds if self.seconds > 0 else 0.0,
            'best': best_rows(self.rows),
        }


def best_rows(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per metric, the ok row with the lowest value (highest for ``p_min``)."""
    ok = [r for r in rows if r['status'] == 'ok']
    best: dict[str, dict[str, Any]] = {}
    for name in METRICS:
        if name.endswith('_angle'):
            continue
        values = [r for r in ok if isinstance(r[name], float) and math.isfinite(r[name])]
        if not values:
            continue
        sign = -1.0 if name == 'p_min' else 1.0
        best[name] = dict(min(values, key=lambda r: sign * r[name]))
    return best


def process_start() -> float:
    """When this process started, on the ``time.monotonic`` clock (Linux: from /proc, so the
    interpreter's start and imports count; elsewhere: now).
    """
    now = time.monotonic()
    try:
        fields = Path('/proc/self/stat').read_text().rsplit(')', 1)[1].split()
        started = int(fields[19]) / os.sysconf('SC_CLK_TCK')  # s after boot
        age = time.clock_gettime(time.CLOCK_BOOTTIME) - started
    except (OSError, ValueError, IndexError, AttributeError):
        return now
    return now - age if 0.0 <= age < 86400.0 * 365 else now


def run_sweep(points: Iterable[Mapping[str, Any]], executor: Any, store: ResultStore,
              clip: bool, progress: bool = True, started: float | None = None,
              total: int | None = None) -> SweepResult:
    """Evaluate the points not yet in ``store`` on ``executor``; see the module docstring.
    ``points`` is taken ``CHUNK`` points at a time (a generator is never expanded whole;
    ``total``, e.g. ``DesignSpace.size``, sizes the progress bar). The result's wall seconds
    run from ``started`` (``time.monotonic``; default: now) until the file is closed.
    """
    start = time.monotonic() if started is None else started
    finished = store.finished_ids()
    order: dict[str, int] = {}
    if total is None and isinstance(points, Sequence):
        total = len(points)
    # the bar counts the points to evaluate: each chunk's finished or repeated ones come off
    bar = Progress(total or 0, enabled=progress)
    cpu = 0.0
    evaluated = 0
    stream = iter(points)
    try:
        while chunk := list(itertools.islice(stream, CHUNK)):
            todo = []
            for point in chunk:
                key = point_id(point)
                if key not in order:
                    order[key] = len(order)
                    if key not in finished:
                        todo.append(point)
            bar.total = max(bar.done, bar.total - (len(chunk) - len(todo)))
            for rows, seconds in executor.run(batches(todo, executor.workers), clip):
                store.add(rows)
                evaluated += len(rows)
                cpu += seconds
                bar.update(len(rows))
    finally:  # also on Ctrl-C: the file holds every finished row (the store first)
        try:
            store.close()
        finally:
            bar.close()
    elapsed = time.monotonic() - start
    rows = sorted((r for r in store.finished_rows() if r['point_id'] in order),
                  key=lambda r: order[r['point_id']])
    return SweepResult(rows, evaluated, elapsed, cpu)
