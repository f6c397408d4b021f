"""The worker processes of sweeps and of the tuner's evaluations: their start-up (signals, and
dying with the main process even when it is killed outright), and stopping them at once on an
interrupt (a local process pool's, a Dask LocalCluster's)."""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import threading
import time

from ssmm_pin.interrupts import clean_up, exit_at_signal

#: prctl(2) option: the signal the kernel sends this process when its parent dies.
PR_SET_PDEATHSIG = 1
#: How often a pool worker's watchdog checks that the sweep's main process lives [s].
WATCHDOG_PERIOD = 1.0
#: How long the workers of a stopped pool have, together, to end after SIGTERM before SIGKILL [s].
TERMINATE_WAIT = 1.0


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


def register_worker_signals(client) -> None:
    """Run :func:`worker_signals` at the start-up of each worker of a Dask ``client``'s cluster."""
    from dask.distributed import WorkerPlugin

    class WorkerSignals(WorkerPlugin):
        def setup(self, worker):  # runs on the worker process's main thread
            worker_signals()

    client.register_plugin(WorkerSignals(), name="ssmm-pin-worker-signals")


def stop_pool(pool) -> None:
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


def kill_local_workers(cluster, wait: float = 2.0) -> None:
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


def close_dask(client, cluster, log: logging.Logger, who: str) -> None:
    """Close a Dask ``client`` and its LocalCluster ``cluster`` (None: a scheduler's), each within
    2 s; on a loaded machine (or a worker just restarted) a late one is left to end with this
    process, with a warning, rather than failing work that is done."""
    try:
        client.close(timeout=2)
        if cluster is not None:
            cluster.close(timeout=2)
    except TimeoutError:
        log.warning("%s: the Dask cluster did not close within 2 s; its processes end with this one", who)
