"""The studies' process pool: one front end, :class:`Executor`, for the tuner's and the held-out
evaluation's batches of runs (:meth:`Executor.map`) and for a sweep's runs, each retried when
its worker dies (:meth:`Executor.run_each`). It runs them in this process, on a local process
pool, or on Dask (a LocalCluster, or an existing scheduler's cluster).

The workers: their start-up (signals, and dying with the main process even when it is killed
outright), and stopping them at once on an interrupt (a local process pool's, a Dask
LocalCluster's): the pending runs are dropped.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from ssmm_pin.interrupts import clean_up, exit_at_signal

if TYPE_CHECKING:
    from distributed import Client, LocalCluster, Worker

#: prctl(2) option: the signal the kernel sends this process when its parent dies.
PR_SET_PDEATHSIG = 1
#: How often a pool worker's watchdog checks that the sweep's main process lives [s].
WATCHDOG_PERIOD = 1.0
#: How long the workers of a stopped pool have, together, to end after SIGTERM before SIGKILL [s].
TERMINATE_WAIT = 1.0
#: Exit codes of a worker that the pool's SIGTERM ended (or that had ended): by the signal's
#: default action, or by its handler (:func:`ssmm_pin.interrupts.exit_at_signal`: 128 + signal).
STOPPED_WITH_THE_POOL = (None, 0, -signal.SIGTERM, 128 + signal.SIGTERM)

T = TypeVar("T")
R = TypeVar("R")


def worker_signals() -> None:
    """Worker start-up: Ctrl-C to the process group is the main process's to handle (it stops
    the workers); a worker that took it would die mid-run with a traceback of its own, and a Dask
    nanny would start it again. SIGTERM ends a worker at once, after it has killed the programs
    it runs (a compiler building the run's controller) and removed their partial outputs
    (:func:`ssmm_pin.interrupts.exit_at_signal`). A forked worker inherits the main process's
    handler, which would only interrupt the run in hand, and a pool worker would then take the
    next one."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, exit_at_signal)


def die_with_parent(parent: int) -> None:
    """End this worker when the process ``parent`` dies, even by SIGKILL: the kernel's parent-death
    signal (Linux ``prctl``; SIGTERM, whose handler kills the worker's compiler too), and a
    watchdog thread on the parent's pid (other systems, a parent that died before the ``prctl``,
    and a main thread that cannot take the signal's handler soon)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))

    def watch():
        while os.getppid() == parent:
            time.sleep(WATCHDOG_PERIOD)
        clean_up()  # reparented: the main process is gone
        os._exit(1)

    threading.Thread(target=watch, name="ssmm-pin-parent-watchdog", daemon=True).start()


def pool_worker(parent: int) -> None:
    """A pool worker's start-up: :func:`worker_signals`, and die with the main process."""
    worker_signals()
    die_with_parent(parent)


def register_worker_signals(client: Client) -> None:
    """Run :func:`worker_signals` at the start-up of each worker of a Dask ``client``'s cluster."""
    from dask.distributed import WorkerPlugin

    class WorkerSignals(WorkerPlugin):
        def setup(self, worker: Worker) -> None:  # runs on the worker process's main thread
            worker_signals()

    client.register_plugin(WorkerSignals(), name="ssmm-pin-worker-signals")


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's workers at once (``shutdown`` alone would wait for every queued run)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # no public API before Python 3.14
    for proc in procs:
        proc.terminate()
    deadline = time.monotonic() + TERMINATE_WAIT
    for proc in procs:
        proc.join(timeout=max(0.0, deadline - time.monotonic()))
    for proc in procs:
        if proc.is_alive():
            proc.kill()
    pool.shutdown(wait=False, cancel_futures=True)


def kill_local_workers(cluster: LocalCluster, wait: float = 2.0) -> None:
    """Kill a LocalCluster's worker processes at once, their nannies told first not to restart
    them (a run cannot be cancelled mid-step anyway; its row is simply not written)."""
    nannies = list(cluster.workers.values())
    for nanny in nannies:
        nanny.close_gracefully(reason="sweep interrupted")
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in [n.pid for n in nannies if n.is_alive()]:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + wait / 2
        while time.monotonic() < deadline and any(n.is_alive() for n in nannies):
            time.sleep(0.05)


def close_dask(client: Client, cluster: LocalCluster | None) -> None:
    """Close a Dask ``client`` and its LocalCluster ``cluster`` (None: a scheduler's), each within
    2 s; on a loaded machine (or a worker just restarted) a late one is left to end with this
    process, with a warning, rather than failing work that is done."""
    try:
        client.close(timeout=2)
        if cluster is not None:
            cluster.close(timeout=2)
    except TimeoutError:
        logging.getLogger(__name__).warning(
            "executor: the Dask cluster did not close within 2 s; its processes end with this one"
        )


@dataclass(frozen=True)
class Retries(Generic[T, R]):
    """How :meth:`Executor.run_each` retries a run whose worker died.

    Attributes:
        max_deaths: deaths of a run's own worker after which it is given up (on Dask: the
            scheduler's ``allowed-failures`` + 1, for a LocalCluster's scheduler).
        started_by: the pids of the processes that started an item, oldest first (its log of
            starts, which the run writes).
        given_up: the result recorded for an item given up, from the item and why.
    """

    max_deaths: int
    started_by: Callable[[T], list[int]]
    given_up: Callable[[T, str], R]


class Executor:
    """Runs ``fn(item)`` for batches of items: in this process (``workers == 1``), on a local
    process pool of ``workers`` processes, or on Dask (``scheduler`` address, or ``dask_local``:
    a LocalCluster of ``workers`` processes, whose scheduler allows ``allowed_failures`` deaths
    of a worker per run; None: Dask's setting). The workers live until :meth:`close`; on an
    interrupt they are stopped at once (the pool's terminated, a LocalCluster's killed)."""

    def __init__(
        self,
        workers: int = 1,
        scheduler: str | None = None,
        dask_local: bool = False,
        allowed_failures: int | None = None,
    ):
        self.workers = workers
        self.pool: ProcessPoolExecutor | None = None
        self.client: Any = None  # a dask.distributed Client, with dask_local its LocalCluster
        self.cluster: Any = None
        if scheduler or dask_local:
            import dask
            from dask.distributed import Client, LocalCluster

            if not scheduler:
                failures = (
                    {} if allowed_failures is None else {"distributed.scheduler.allowed-failures": allowed_failures}
                )
                with dask.config.set(failures):
                    self.cluster = LocalCluster(
                        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
                    )
            self.client = Client(scheduler or self.cluster)
            if self.cluster is not None:
                register_worker_signals(self.client)
        elif workers > 1:
            self.pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        """A local pool whose workers die with this process (a SIGKILL leaves none behind)."""
        return ProcessPoolExecutor(max_workers=self.workers, initializer=pool_worker, initargs=(os.getpid(),))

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

    def run_each(
        self, fn: Callable[[T], R], items: Iterable[T], finished: Callable[[R], None], retries: Retries[T, R]
    ) -> None:
        """``finished(fn(item))`` for each item as it finishes, a run whose worker died started
        again (``retries``); on an interrupt the pending runs are dropped and the workers stopped.

        On the local pool, a worker that dies breaks the pool (Python then terminates the others,
        SIGTERM): every run not finished is submitted again on a new pool. A run whose own worker
        died (by another signal than the pool's SIGTERM; its pid is the last of
        ``retries.started_by``) is given up after ``retries.max_deaths`` such deaths; the runs
        stopped with the pool are not charged. On Dask, a worker that dies mid-run is restarted
        by its nanny and the scheduler starts the run again (up to its ``allowed-failures``); a
        run that still fails (``KilledWorker``) is given up and the others go on.
        """
        items = list(items)
        if self.client is not None:
            self._run_on_dask(fn, items, finished, retries)
        elif self.pool is not None:
            self._run_on_pool(fn, items, finished, retries)
        else:
            for it in items:
                finished(fn(it))

    def _pool_round(
        self, fn: Callable[[Any], Any], pending: list[int], items: list, finished: Callable[[Any], None]
    ) -> tuple[list[int], dict]:
        """The ``pending`` items on the pool until they finish or the pool breaks. Returns the
        items lost with the pool and the processes whose ids tell who died (empty: not known)."""
        assert self.pool is not None
        pool, lost = self.pool, []
        try:
            futures = {}
            for i in pending:
                try:
                    futures[pool.submit(fn, items[i])] = i
                except BrokenProcessPool:  # a worker died before every run was submitted: not started
                    lost.append(i)
            procs = dict(getattr(pool, "_processes", None) or {})  # started at the first submit (fork)
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    lost.append(futures[fut])
                    continue
                finished(row)
        except BaseException:
            self.stop()
            raise
        return lost, procs

    def _run_on_pool(
        self, fn: Callable[[Any], Any], items: list, finished: Callable[[Any], None], retries: Retries
    ) -> None:
        pending, deaths = list(range(len(items))), [0] * len(items)
        while pending:
            if self.pool is None:
                self.pool = self._new_pool()
            lost, procs = self._pool_round(fn, pending, items, finished)
            if lost:  # the pool broke: the next round has a new one
                self.pool.shutdown()
                self.pool = None
            died = {pid for pid, proc in procs.items() if proc.exitcode not in STOPPED_WITH_THE_POOL}
            pending = []
            for i in lost:
                starts = retries.started_by(items[i])
                if starts and (starts[-1] in died or not procs):  # no process list: charge every started run
                    deaths[i] += 1
                if deaths[i] >= retries.max_deaths:
                    finished(retries.given_up(items[i], "killed while it ran"))
                else:
                    pending.append(i)
            if lost:
                logging.getLogger(__name__).warning(
                    "a worker died; %d run(s) started again, %d given up", len(pending), len(lost) - len(pending)
                )

    def _run_on_dask(
        self, fn: Callable[[Any], Any], items: list, finished: Callable[[Any], None], retries: Retries
    ) -> None:
        from dask.distributed import KilledWorker
        from dask.distributed import as_completed as dask_completed

        futures: list = []
        log = logging.getLogger("distributed")
        level = log.level
        try:
            points = {self.client.submit(fn, it, pure=False, retries=0): it for it in items}
            futures = list(points)
            for fut in dask_completed(futures):
                try:
                    row = fut.result()
                except KilledWorker as exc:
                    row = retries.given_up(points[fut], f"Dask: {exc}")
                finished(row)
        except BaseException:
            log.setLevel(logging.ERROR)  # a stopped run's "lost computed tasks" warnings: known
            if self.cluster is None:
                self.client.cancel(futures, force=True)
            self.stop()
            raise
        finally:
            log.setLevel(level)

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
            close_dask(self.client, self.cluster)
        self.client = self.cluster = None
