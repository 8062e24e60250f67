"""Where design points are evaluated: local worker processes, or a Dask distributed cluster.

Points are sent in batches (``batches``): grouped by gear geometry, so that a worker builds a
geometry once and reuses it for the batch (and, through its process-wide ``ModelCache``, for
later batches), and large enough to make the per-task overhead small. Each executor yields
``(rows, cpu_seconds)`` per batch as batches complete, in completion order; a row depends only
on its point (and the study's ``clip`` mode), so every executor gives the same rows.

- ``LocalExecutor(workers)``: ``workers`` processes (``concurrent.futures``; 1 = in this
  process);
- ``DaskExecutor('local:N')``: a ``LocalCluster`` of N single-threaded worker processes bound
  to 127.0.0.1, dashboard off, shut down by ``close``;
- ``DaskExecutor(ADDRESS)``: an existing scheduler (e.g. ``tcp://10.0.0.5:8786``); its workers
  need ``igp_sim`` installed.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from igp_sim.study.grooves import geometry_key
from igp_sim.study.metrics import evaluate_many
from igp_sim.study.space import full_values

__all__ = ['batches', 'LocalExecutor', 'DaskExecutor', 'make_executor']

Batch = list[Mapping[str, Any]]
Result = tuple[list[dict[str, Any]], float]


def batches(points: Sequence[Mapping[str, Any]], workers: int, largest: int = 32) -> list[Batch]:
    """Split points into batches of one geometry each, at most ``largest`` points, and at
    least about 4 batches per worker when there are enough points (load balance).
    """
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for point in points:
        groups.setdefault(geometry_key(full_values(point)), []).append(point)
    size = max(1, min(largest, -(-len(points) // max(1, 4 * workers))))
    out: list[Batch] = []
    for group in groups.values():
        out.extend(group[i:i + size] for i in range(0, len(group), size))
    return out


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _worker_start() -> None:
    """A local worker process ignores SIGINT while it waits for a batch: a Ctrl-C reaches the
    whole process group, and a worker waiting on its queue would die of it with a traceback
    (a short sweep is often waiting by then); the parent stops the pool.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _evaluate_interruptible(batch: Batch, clip: bool) -> Result:
    """``evaluate_many`` in a local worker, interruptible by SIGINT as a process of its own
    would be (the KeyboardInterrupt goes back to the parent as the batch's exception).
    """
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return evaluate_many(batch, clip)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalExecutor:
    """Batches on ``workers`` local processes (1: in this process, unless ``pool``)."""

    def __init__(self, workers: int | None = None, pool: bool | None = None) -> None:
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            raise ValueError(f'--workers must be >= 1, got {self.workers}')
        self.in_process = self.workers == 1 if pool is None else not pool
        self.description = f'{self.workers} local process{"es" if self.workers > 1 else ""}'
        self._pool: ProcessPoolExecutor | None = None

    def run(self, work: Sequence[Batch], clip: bool) -> Iterator[Result]:
        if self.in_process:
            for batch in work:
                yield evaluate_many(list(batch), clip)
            return
        if self._pool is None:
            method = 'fork' if 'fork' in multiprocessing.get_all_start_methods() else 'spawn'
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context(method),
                                             initializer=_worker_start)
        pending = {self._pool.submit(_evaluate_interruptible, list(b), clip) for b in work}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor:
    """Batches on a Dask distributed cluster: ``local:N`` (a LocalCluster on 127.0.0.1) or
    the address of a running scheduler.
    """

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - a runtime dependency
            raise ValueError('--dask needs the package distributed '
                             '(pip install "dask[distributed]")') from None
        self._cluster = None
        if address.startswith('local:'):
            text = address.split(':', 1)[1]
            if not text.isdigit() or int(text) < 1:
                raise ValueError(f'--dask {address!r}: expected local:N with N >= 1 workers')
            self._cluster = LocalCluster(n_workers=int(text), threads_per_worker=1,
                                         processes=True, host='127.0.0.1',
                                         dashboard_address=None, silence_logs=40)
            self._client = Client(self._cluster)
            self.description = f'Dask LocalCluster, {text} worker processes on 127.0.0.1'
        else:
            try:
                self._client = Client(address, timeout=5)
            except (OSError, TimeoutError) as exc:
                raise ValueError(f'--dask {address!r}: cannot reach the scheduler: {exc}'
                                 ) from None
            self.description = f'Dask cluster at {address}'
        self.workers = max(1, sum(w.get('nthreads', 1) for w in
                                  self._client.scheduler_info()['workers'].values()))

    def run(self, work: Sequence[Batch], clip: bool) -> Iterator[Result]:
        from distributed import as_completed

        futures = [self._client.submit(evaluate_many, list(b), clip, pure=False) for b in work]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            self._client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(workers: int | None = None, dask: str | None = None
                  ) -> LocalExecutor | DaskExecutor:
    """The executor the command line asks for (``--dask`` wins over ``--workers``)."""
    if dask:
        return DaskExecutor(dask)
    return LocalExecutor(workers)
