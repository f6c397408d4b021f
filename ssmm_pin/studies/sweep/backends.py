"""Where a sweep's runs go: a local process pool (its dead workers' runs started again) or Dask
(a LocalCluster or an existing scheduler); on an interrupt the pending runs are dropped and the
workers stopped at once."""

from __future__ import annotations

import logging
import os
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

from ssmm_pin.studies.sweep.points import MAX_ATTEMPTS, attempts_of, died_row, tracked_run_point
from ssmm_pin.studies.sweep.spec import SweepSpec
from ssmm_pin.studies.workers import (
    close_dask,
    kill_local_workers,
    pool_worker,
    register_worker_signals,
    stop_pool,
)

#: Exit codes of a worker that the pool's SIGTERM ended (or that had ended): by the signal's
#: default action, or by its handler (:func:`ssmm_pin.interrupts.exit_at_signal`: 128 + signal).
STOPPED_WITH_THE_POOL = (None, 0, -signal.SIGTERM, 128 + signal.SIGTERM)
#: Called with each finished run's row.
Finished = Callable[[dict], None]


def _pool_round(spec: SweepSpec, pending: list[dict], finished: Finished, workers: int, attempts: str | None):
    """The ``pending`` runs on one new pool until they finish or the pool breaks. Returns the
    runs lost with the pool and the processes whose ids tell who died (empty: not known)."""
    pool = ProcessPoolExecutor(max_workers=workers, initializer=pool_worker, initargs=(os.getpid(),))
    lost = []
    try:
        futures = {}
        for p in pending:
            try:
                futures[pool.submit(tracked_run_point, spec, p, attempts)] = p
            except BrokenProcessPool:  # a worker died before every run was submitted: not started
                lost.append(p)
        procs = dict(getattr(pool, "_processes", None) or {})  # started at the first submit (fork)
        for fut in as_completed(futures):
            try:
                row = fut.result()
            except BrokenProcessPool:
                lost.append(futures[fut])
                continue
            finished(row)
    except BaseException:
        stop_pool(pool)
        raise
    pool.shutdown()
    return lost, procs


def run_pool(spec: SweepSpec, todo: list[dict], finished: Finished, workers: int, attempts: str | None = None) -> None:
    """The runs on a local process pool; on an interrupt the pending runs are cancelled and the
    workers terminated.

    A worker that dies breaks the pool (Python then terminates the others, SIGTERM): every run
    not finished is submitted again on a new pool. A run whose own worker died (by another
    signal than the pool's SIGTERM; its pid is the last in its ``attempts`` log) is given up
    after :data:`MAX_ATTEMPTS` such deaths; the runs stopped with the pool are not charged.
    """
    pending, deaths = list(todo), dict.fromkeys((p["run_id"] for p in todo), 0)
    while pending:
        lost, procs = _pool_round(spec, pending, finished, workers, attempts)
        died = {pid for pid, proc in procs.items() if proc.exitcode not in STOPPED_WITH_THE_POOL}
        pending = []
        for p in lost:
            starts = attempts_of(attempts, p["run_id"])
            if starts and (starts[-1] in died or not procs):  # no process list: charge every started run
                deaths[p["run_id"]] += 1
            if deaths[p["run_id"]] >= MAX_ATTEMPTS:
                finished(died_row(p, attempts, "killed while it ran"))
            else:
                pending.append(p)
        if lost:
            logging.getLogger(__name__).warning(
                "sweep: a worker died; %d run(s) started again, %d given up", len(pending), len(lost) - len(pending)
            )


def run_dask(
    spec: SweepSpec,
    todo: list[dict],
    finished: Finished,
    workers: int,
    scheduler: str | None,
    attempts: str | None = None,
) -> None:
    """The runs on Dask (a scheduler's cluster, or a LocalCluster of ``workers`` processes); on an
    interrupt the futures are cancelled; a LocalCluster's workers are killed, not restarted by
    their nannies, before it is closed (a restarted worker would outlive the sweep).

    A worker that dies mid-run is restarted by its nanny and the scheduler starts the run again
    (a LocalCluster's scheduler allows :data:`MAX_ATTEMPTS` - 1 such failures per run; an existing
    scheduler its own ``distributed.scheduler.allowed-failures``); a run that still fails
    (``KilledWorker``) is recorded as an error and the sweep goes on.
    """
    import dask
    from dask.distributed import Client, KilledWorker, LocalCluster
    from dask.distributed import as_completed as dask_completed

    with dask.config.set({"distributed.scheduler.allowed-failures": MAX_ATTEMPTS - 1}):
        cluster = (
            None
            if scheduler
            else LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        )
    client = Client(scheduler or cluster)
    futures: list = []
    log = logging.getLogger("distributed")
    level = log.level
    try:
        if cluster is not None:
            register_worker_signals(client)
        points = {}
        for p in todo:
            points[client.submit(tracked_run_point, spec, p, attempts, pure=False, retries=0)] = p
        futures = list(points)
        for fut in dask_completed(futures):
            try:
                row = fut.result()
            except KilledWorker as exc:
                row = died_row(points[fut], attempts, f"Dask: {exc}")
            finished(row)
    except BaseException:
        log.setLevel(logging.ERROR)  # a stopped sweep's "lost computed tasks" warnings: known
        if cluster is None:
            client.cancel(futures, force=True)
        else:
            kill_local_workers(cluster)
        raise
    finally:
        try:
            close_dask(client, cluster, log, "sweep")
        finally:
            log.setLevel(level)
