"""Where design points are evaluated: local worker processes, or a Dask distributed cluster.

Points are sent in batches (``batches``): grouped by gear geometry, so that a worker builds a
geometry once and reuses it for the batch (and, through its process-wide ``ModelCache``, for
later batches), and large enough to make the per-task overhead small. Each executor yields
``(rows, cpu_seconds)`` per batch as batches complete, in completion order; a row depends only
on its point (and the study's ``clip`` mode), so every executor gives the same rows.

- ``LocalExecutor(workers)``: ``workers`` processes (``concurrent.futures``; 1 = in this
  process);
- ``DaskExecutor('local:N')``: a ``LocalCluster`` of N single-threaded worker processes bound
  to 127.0.0.1, its HTTP server (dashboard) on a free port of 127.0.0.1 (so no clash and no
  warning beside another Dask on 8787), shut down by ``close``;
- ``DaskExecutor(ADDRESS)``: an existing scheduler (e.g. ``tcp://10.0.0.5:8786``); its workers
  need ``igp_sim`` installed.

A Dask cluster may lose its workers (killed, or none ever started): while batches are
outstanding the executor asks the scheduler every ``POLL_SECONDS`` how many workers it has,
and when it has had none for ``worker_wait`` seconds it raises ``NoWorkersError`` (the sweep
then closes its file with every finished row). A batch that killed the workers that ran it
(``KilledWorker``) raises it too. Local worker processes end themselves when the process that
started them dies (``_watch_parent``), so a killed command leaves none behind; a local
worker that dies (SIGKILL, the out-of-memory killer) stops the study with ``NoWorkersError``
too, the pool being broken.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from igp_sim.study.grooves import geometry_key
from igp_sim.study.limits import WORKER_WAIT
from igp_sim.study.metrics import evaluate_many
from igp_sim.study.space import full_values

__all__ = ['batches', 'LocalExecutor', 'DaskExecutor', 'make_executor', 'NoWorkersError',
           'WORKER_WAIT']

Batch = list[Mapping[str, Any]]
Result = tuple[list[dict[str, Any]], float]

#: Seconds between two checks of the Dask cluster's workers while batches are outstanding.
POLL_SECONDS = 0.5
#: Seconds between two checks, in a local worker process, that its parent is alive.
PARENT_POLL_SECONDS = 0.5


class NoWorkersError(TimeoutError):
    """The study lost its workers: the Dask cluster has had no live worker for the allowed
    wait, a batch killed the workers that ran it, or a local worker process died; the
    message says which and what to do (the finished rows are kept: a re-run resumes).
    """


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


def _watch_parent(parent: int, interval: float) -> None:
    """End this process (SIGKILL to itself: no clean-up, no waiting for a batch) as soon as
    its parent is no longer ``parent``: the command that started it was killed (SIGKILL, OOM
    killer), and no one will ever send it work or stop it.
    """
    while os.getppid() == parent:
        time.sleep(interval)
    os.kill(os.getpid(), signal.SIGKILL)


def _worker_start(parent: int) -> None:
    """Set up a local worker process. It ignores SIGINT while it waits for a batch: a Ctrl-C
    reaches the whole process group, and a worker waiting on its queue would die of it with a
    traceback (a short sweep is often waiting by then); the parent stops the pool. A daemon
    thread ends the worker if its parent dies (``_watch_parent``: a poll of ``getppid``,
    which unlike ``PR_SET_PDEATHSIG`` does not fire when merely the thread that forked exits).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent, PARENT_POLL_SECONDS), daemon=True,
                     name='igp-sim-parent-watch').start()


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
                                             initializer=_worker_start,
                                             initargs=(os.getpid(),))
        pending = {self._pool.submit(_evaluate_interruptible, list(b), clip) for b in work}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    try:
                        yield future.result()
                    except BrokenProcessPool:
                        self.close()
                        raise NoWorkersError(
                            'a local worker process died (killed by a signal, or by the '
                            'out-of-memory killer): run the same command again; it '
                            'resumes') from None
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor:
    """Batches on a Dask distributed cluster: ``local:N`` (a LocalCluster on 127.0.0.1) or
    the address of a running scheduler. ``worker_wait``: seconds to wait for a live worker
    (at the start and whenever the cluster has none) before ``NoWorkersError``.
    """

    def __init__(self, address: str, worker_wait: float = WORKER_WAIT) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - a runtime dependency
            raise ValueError('--dask needs the package distributed '
                             '(pip install "dask[distributed]")') from None
        if not (worker_wait >= 0 and math.isfinite(worker_wait)):
            raise ValueError(f'--worker-wait must be a finite number of seconds >= 0, '
                             f'got {worker_wait!r}')
        self.worker_wait = float(worker_wait)
        self.address = address
        self._cluster = None
        if address.startswith('local:'):
            text = address.split(':', 1)[1]
            if not text.isdigit() or int(text) < 1:
                raise ValueError(f'--dask {address!r}: expected local:N with N >= 1 workers')
            self._cluster = LocalCluster(n_workers=int(text), threads_per_worker=1,
                                         processes=True, host='127.0.0.1',
                                         dashboard_address=':0', silence_logs=40)
            self._client = Client(self._cluster)
            self.description = f'Dask LocalCluster, {text} worker processes on 127.0.0.1'
        else:
            try:
                self._client = Client(address, timeout=5)
            except (OSError, TimeoutError) as exc:
                raise ValueError(f'--dask {address!r}: cannot reach the scheduler: {exc}'
                                 ) from None
            self.description = f'Dask cluster at {address}'
        try:
            self.workers = max(1, self._threads(self._wait_for_workers(time.monotonic())))
        except BaseException:
            self.close()
            raise

    def _live_workers(self) -> dict[str, int]:
        """Worker address -> threads, asked of the scheduler now."""
        try:
            return dict(self._client.nthreads())
        except (OSError, TimeoutError) as exc:
            raise NoWorkersError(f'lost the Dask scheduler at {self.address}: {exc}') from None

    @staticmethod
    def _threads(workers: Mapping[str, int]) -> int:
        return sum(workers.values())

    def _wait_for_workers(self, since: float) -> dict[str, int]:
        """The live workers, waiting up to ``worker_wait`` seconds from ``since`` for one."""
        while True:
            workers = self._live_workers()
            if workers:
                return workers
            if time.monotonic() - since >= self.worker_wait:
                raise NoWorkersError(
                    f'the Dask cluster at {self.address} has had no live worker for '
                    f'{self.worker_wait:g} s (--worker-wait): start workers '
                    f'(dask worker {self.address}) and run the same command again; it '
                    f'resumes')
            time.sleep(min(POLL_SECONDS, self.worker_wait))

    def run(self, work: Sequence[Batch], clip: bool) -> Iterator[Result]:
        from distributed import KilledWorker
        from distributed import wait as wait_futures

        sizes = {self._client.submit(evaluate_many, list(b), clip, pure=False): len(b)
                 for b in work}
        pending = set(sizes)
        alone_since: float | None = None
        try:
            while pending:
                try:
                    finished, pending = wait_futures(pending, timeout=POLL_SECONDS,
                                                     return_when='FIRST_COMPLETED')
                except TimeoutError:
                    finished = set()
                if not finished:  # nothing came for a while: is anyone working?
                    if self._live_workers():
                        alone_since = None
                    else:
                        alone_since = alone_since or time.monotonic()
                        self._wait_for_workers(alone_since)
                    continue
                for future in finished:
                    try:
                        yield future.result()
                    except KilledWorker as exc:
                        raise NoWorkersError(
                            f'a batch of {sizes[future]} points killed every Dask worker '
                            f'that ran it ({exc}); the workers may lack memory or igp_sim'
                        ) from None
        finally:
            self._client.cancel([f for f in sizes if not f.done()])

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(workers: int | None = None, dask: str | None = None,
                  worker_wait: float = WORKER_WAIT) -> LocalExecutor | DaskExecutor:
    """The executor the command line asks for (``--dask`` wins over ``--workers``)."""
    if dask:
        return DaskExecutor(dask, worker_wait)
    return LocalExecutor(workers)
