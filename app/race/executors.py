"""Where trials run: this process, local worker processes or a Dask cluster, behind one interface.

An executor maps a picklable function over items and yields ``(item, result)`` as each finishes,
so a caller can store results while others still run (an interrupt loses only running items).
Functions must build their solvers inside the worker (CasADi's generated code is not shipped
between processes): ``app.race.runner.run_task`` keeps one ``Workshop`` per settings per process.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Protocol

log = logging.getLogger(__name__)

CLUSTER_EXTRA = "pip install -e '.[cluster]'"
"""How to install the optional Dask dependencies."""


class ExecutorError(ValueError):
    """A backend that cannot be used as asked (bad --cluster text, Dask missing, no scheduler)."""


class Executor(Protocol):
    """Runs ``fn(item)`` for every item somewhere and yields ``(item, result)`` as each finishes."""

    workers: int
    """Parallel workers [-]."""
    name: str
    """Short description, e.g. 'processes:2' or 'dask:tcp://10.0.0.1:8786 (4 workers)'."""

    def map_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[Any, Any]]:
        """``(item, fn(item))`` in order of completion."""

    def close(self) -> None:
        """Release the workers (and a cluster this executor started)."""


class InlineExecutor:
    """Everything in this process, in order (one worker; for tests and debugging)."""

    workers = 1
    name = "inline"

    def map_unordered(self, fn, items):
        for item in items:
            yield item, fn(item)

    def close(self) -> None:
        pass


class ProcessExecutor:
    """A pool of local worker processes (the default: as many as asked, at most a few in flight each)."""

    def __init__(self, workers: int):
        if workers < 1:
            raise ExecutorError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self.name = f"processes:{workers}"
        self._pool = ProcessPoolExecutor(max_workers=workers)

    def map_unordered(self, fn, items):
        items = list(items)
        pending: dict = {}
        next_item = 0
        window = 4 * self.workers  # bounded queue: an interrupt leaves little submitted work behind
        try:
            while next_item < len(items) or pending:
                while next_item < len(items) and len(pending) < window:
                    pending[self._pool.submit(fn, items[next_item])] = items[next_item]
                    next_item += 1
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield pending.pop(future), future.result()
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """A Dask distributed client: ``client.map(fn, items, pure=False)``, results by ``as_completed``."""

    def __init__(self, client: Any, *, cluster: Any = None, name: str = "dask"):
        self.client = client
        self._cluster = cluster
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))
        self.name = f"{name} ({self.workers} workers)"

    def map_unordered(self, fn, items):
        from distributed import as_completed

        items = list(items)
        futures = self.client.map(fn, items, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        try:
            for future in as_completed(futures):
                yield items[index[future.key]], future.result()
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def _dask():
    try:
        import distributed
    except ImportError:
        raise ExecutorError(
            f"Dask is not installed: --cluster and --scheduler need {CLUSTER_EXTRA}"
        ) from None
    return distributed


def local_cluster(workers: int) -> DaskExecutor:
    """A Dask LocalCluster of ``workers`` single-threaded worker processes on this machine."""
    distributed = _dask()
    if workers < 1:
        raise ExecutorError(f"a local cluster needs >= 1 worker, got {workers}")
    cluster = distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return DaskExecutor(distributed.Client(cluster), cluster=cluster, name=f"dask local:{workers}")


def remote_cluster(address: str, *, timeout_s: float = 10.0) -> DaskExecutor:
    """A client of the running Dask scheduler at ``address`` (e.g. tcp://10.0.0.1:8786)."""
    distributed = _dask()
    try:
        client = distributed.Client(address, timeout=timeout_s)
    except (OSError, TimeoutError) as error:
        raise ExecutorError(f"no Dask scheduler at {address}: {error}") from None
    return DaskExecutor(client, name=f"dask {address}")


def make_executor(*, workers: int = 1, cluster: str | None = None, scheduler: str | None = None) -> Executor:
    """The executor the command line asks for.

    workers: local processes when neither cluster nor scheduler is given (1: this process);
    cluster: 'local:N', a Dask LocalCluster of N processes; scheduler: an existing Dask cluster.
    """
    if cluster is not None and scheduler is not None:
        raise ExecutorError("give either --cluster or --scheduler, not both")
    if scheduler is not None:
        return remote_cluster(scheduler)
    if cluster is not None:
        kind, _, count = cluster.partition(":")
        if kind != "local" or not count.isdigit() or int(count) < 1:
            raise ExecutorError(
                f"--cluster {cluster!r}: expected local:N with N >= 1 (e.g. local:{os.cpu_count()})"
            )
        return local_cluster(int(count))
    if workers < 1:
        raise ExecutorError(f"--workers must be >= 1, got {workers}")
    return InlineExecutor() if workers == 1 else ProcessExecutor(workers)
