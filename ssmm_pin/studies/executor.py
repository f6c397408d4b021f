"""A persistent pool of closed-loop workers for many small batches of runs (the tuner's
evaluations): the local process pool, or Dask (a LocalCluster or a scheduler's cluster), with the
sweep's worker set-up and its interrupt handling."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

from ssmm_pin.studies.workers import (
    close_dask,
    kill_local_workers,
    pool_worker,
    register_worker_signals,
    stop_pool,
)

T = TypeVar("T")
R = TypeVar("R")


class Executor:
    """Runs ``fn(item)`` for batches of items: in this process (``workers == 1``), on a local
    process pool of ``workers`` processes, or on Dask (``scheduler`` address, or ``dask_local``:
    a LocalCluster of ``workers`` processes). The workers live until :meth:`close`; on an
    interrupt they are stopped at once (the pool's terminated, a LocalCluster's killed)."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, dask_local: bool = False):
        self.workers = workers
        self.pool: ProcessPoolExecutor | None = None
        self.client: Any = None  # a dask.distributed Client, with dask_local its LocalCluster
        self.cluster: Any = None
        if scheduler or dask_local:
            from dask.distributed import Client, LocalCluster

            if not scheduler:
                self.cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
                )
            self.client = Client(scheduler or self.cluster)
            if self.cluster is not None:
                register_worker_signals(self.client)
        elif workers > 1:  # its workers die with this process (a SIGKILL leaves none behind)
            self.pool = ProcessPoolExecutor(max_workers=workers, initializer=pool_worker, initargs=(os.getpid(),))

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[int, R]]:
        """``(index, fn(item))`` for each item, in the order they finish."""
        items = list(items)
        try:
            if self.client is not None:
                from dask.distributed import as_completed as dask_completed

                remote = {self.client.submit(fn, it, pure=False): i for i, it in enumerate(items)}
                for fut in dask_completed(remote):
                    yield remote[fut], fut.result()
            elif self.pool is not None and len(items) > 1:
                local: dict[Future[R], int] = {self.pool.submit(fn, it): i for i, it in enumerate(items)}
                for done in as_completed(local):
                    yield local[done], done.result()
            else:
                for i, it in enumerate(items):
                    yield i, fn(it)
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        """Stop the workers now (an interrupt): pending runs are dropped."""
        if self.pool is not None:
            stop_pool(self.pool)
            self.pool = None
        if self.cluster is not None:
            kill_local_workers(self.cluster)
        self.close()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()
            self.pool = None
        if self.client is not None:
            close_dask(self.client, self.cluster, logging.getLogger(__name__), "executor")
        self.client = self.cluster = None
