"""Robustness sweeps: many closed-loop runs over scenario parameters, on a local process pool
(default) or on Dask (a LocalCluster or an existing scheduler).

Each point is ``(controller, {key: value})`` with dotted scenario keys (as ``--set``). Points come
from a grid (``--vary KEY=LO:HI:N`` per key, all combinations) or from ``samples`` random draws in
the same ranges (``seed``). Results go to ``results.csv`` (one row per point: varied values,
every metric, ``status`` = ok | failed | error and the reason in ``error``), rewritten atomically
after each finished run, so an interrupted sweep resumes without redoing finished points. A run
that failed (its controller failed in too many steps, or its world went unstable: the run's own
``status``) is "failed"; a point that raised is "error" with its exception; both are counted in
``summary.json`` and the sweep goes on.

Faults: a worker process that dies mid-run (SIGKILL, the OOM killer) costs that run one attempt;
the run is started once more (:data:`MAX_ATTEMPTS`), and recorded as "error" when its worker died
in every attempt; the sweep completes. ``attempts`` in results.csv counts the starts of each run.
A local pool's workers die with the sweep's main process, even when it is killed outright
(``PR_SET_PDEATHSIG``, and a watchdog on the parent's pid where that is not available).
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import hashlib
import itertools
import json
import logging
import os
import shutil
import signal
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ssmm_pin.errors import ScenarioError
from ssmm_pin.experiments.metrics import REPORTED
from ssmm_pin.files import write_text_atomic

#: Columns whose values depend on the machine's load, not on the run (left out of comparisons).
TIMING_COLUMNS = ("solve_time_ms_median", "solve_time_ms_p95", "realtime_factor")
#: results.csv's metric columns: the reported indices, the machine-dependent ones last.
METRIC_COLUMNS = (*(k for k in REPORTED if k not in TIMING_COLUMNS), *TIMING_COLUMNS)
#: Starts of a run whose worker died before it is recorded as an error (one retry).
MAX_ATTEMPTS = 2
#: Folder (in the sweep's output) where each run's starts are logged, one line (pid) per start.
ATTEMPTS_DIR = ".attempts"


def parse_vary(text: str) -> tuple[str, tuple[float, float, int]]:
    """``KEY=LO:HI:N`` -> (key, (lo, hi, n)).

    Raises:
        ScenarioError: a malformed range.
    """
    try:
        key, rng = text.split("=", 1)
        lo, hi, n = rng.split(":")
        lo_f, hi_f, n_i = float(lo), float(hi), int(n)
    except ValueError:
        raise ScenarioError(
            f"--vary {text!r}: expected KEY=LO:HI:N, e.g. disturbance.angular_amplitude=0:0.3:4"
        ) from None
    if n_i < 1:
        raise ScenarioError(f"--vary {text!r}: N must be >= 1")
    return key.strip(), (lo_f, hi_f, n_i)


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep.

    Attributes:
        scenario: a shipped scenario name or a TOML path.
        controllers: controller names.
        vary: key -> (lo, hi, n).
        samples: random draws per controller instead of the grid (None: grid).
        seed: seed of the random draws.
        duration: run length [s] (None: the scenario's).
        overrides: fixed ``KEY=VALUE`` overrides applied to every run.
    """

    scenario: str
    controllers: tuple[str, ...]
    vary: dict = field(default_factory=dict)
    samples: int | None = None
    seed: int = 0
    duration: float | None = None
    overrides: tuple[str, ...] = ()

    def points(self) -> list[dict]:
        """Every point of the sweep, in a fixed order, each with a stable ``run_id``."""
        keys = sorted(self.vary)
        if self.samples is None:
            axes = [np.linspace(lo, hi, n) if n > 1 else np.array([lo]) for lo, hi, n in (self.vary[k] for k in keys)]
            combos = [tuple(float(v) for v in c) for c in itertools.product(*axes)]
        else:
            rng = np.random.default_rng(self.seed)
            combos = [tuple(float(rng.uniform(*self.vary[k][:2])) for k in keys) for _ in range(self.samples)]
        pts = []
        for ctrl in self.controllers:
            for combo in combos:
                values = dict(zip(keys, combo))
                ident = json.dumps([ctrl, values, self.scenario, self.duration, list(self.overrides)], sort_keys=True)
                pts.append(
                    {"run_id": hashlib.sha256(ident.encode()).hexdigest()[:12], "controller": ctrl, "values": values}
                )
        return pts


def run_point(spec: SweepSpec, point: dict) -> dict:
    """One closed-loop run of the sweep; never raises: errors are returned in the row."""
    from ssmm_pin import load_robot
    from ssmm_pin.experiments.compare import controller_robot, scenario_controller
    from ssmm_pin.experiments.runner import run
    from ssmm_pin.experiments.scenario import load_scenario

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    row = {"run_id": point["run_id"], "controller": point["controller"], **point["values"]}
    try:
        sets = list(spec.overrides) + [f"{k}={v!r}" for k, v in point["values"].items()]
        scen = load_scenario(spec.scenario, sets)
        if spec.duration:
            scen = scen.with_duration(spec.duration)
        robot = load_robot()
        with tempfile.TemporaryDirectory() as tmp:
            model = controller_robot(scen, robot, Path(tmp))
            ctrl = scenario_controller(scen, point["controller"], model)
            metrics = run(scen, ctrl, robot, progress=False).metrics
        row.update({k: metrics[k] for k in METRIC_COLUMNS}, status=metrics["status"], error=metrics["status_reason"])
    except Exception as exc:  # a sweep records every failure and goes on  # noqa: BLE001
        row.update({k: float("nan") for k in METRIC_COLUMNS}, status="error", error=f"{type(exc).__name__}: {exc}")
    return row


def _attempt_log(folder: str | None, run_id: str) -> Path | None:
    return Path(folder) / run_id if folder else None


def attempts_of(folder: str | None, run_id: str) -> list[int]:
    """The pids of the processes that started run ``run_id`` (oldest first)."""
    path = _attempt_log(folder, run_id)
    if path is None or not path.is_file():
        return []
    return [int(line) for line in path.read_text().split() if line.isdigit()]


def _tracked_run_point(spec: SweepSpec, point: dict, folder: str | None) -> dict:
    """:func:`run_point`, its start logged (the pid of this worker) in ``folder``."""
    path = _attempt_log(folder, point["run_id"])
    if path is not None:
        with contextlib.suppress(OSError):  # a remote worker may not see the folder
            path.parent.mkdir(parents=True, exist_ok=True)
            with path.open("a") as fh:
                fh.write(f"{os.getpid()}\n")
    row = run_point(spec, point)
    row["attempts"] = len(attempts_of(folder, point["run_id"])) or 1
    return row


def _died(point: dict, folder: str | None, why: str) -> dict:
    """The row of a run whose worker died in each of its attempts."""
    n = len(attempts_of(folder, point["run_id"])) or MAX_ATTEMPTS
    return {
        "run_id": point["run_id"],
        "controller": point["controller"],
        **point["values"],
        **{k: float("nan") for k in METRIC_COLUMNS},
        "status": "error",
        "error": f"its worker process died in each of its {n} attempts ({why})",
        "attempts": n,
    }


def _write_table(rows: list[dict], path: Path, keys: list[str]) -> None:
    cols = ["run_id", "controller", *keys, *METRIC_COLUMNS, "status", "error", "attempts"]
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for row in sorted(rows, key=lambda r: r["run_id"]):
            w.writerow({c: row.get(c, "") for c in cols})
    tmp.replace(path)


def read_table(path: Path) -> list[dict]:
    """Rows of a ``results.csv`` (numbers parsed)."""
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for k, v in row.items():
            if k == "attempts":
                row[k] = int(v) if v.isdigit() else v
            elif k not in ("run_id", "controller", "status", "error"):
                try:
                    row[k] = float(v)
                except ValueError:
                    pass
    return rows


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _raise_interrupt(*_):
    raise KeyboardInterrupt


def _worker_signals() -> None:
    """Worker start-up: Ctrl-C to the process group is the main process's to handle (it stops
    the workers); a worker that took it would die mid-run with a traceback of its own, and a Dask
    nanny would start it again. SIGTERM ends a worker (a forked one inherits the main process's
    handler, which would only interrupt the run in hand)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


#: prctl(2) option: the signal the kernel sends this process when its parent dies.
PR_SET_PDEATHSIG = 1
#: How often a pool worker's watchdog checks that the sweep's main process lives [s].
WATCHDOG_PERIOD = 1.0


def _die_with_parent(parent: int) -> None:
    """End this worker when the process ``parent`` dies, even by SIGKILL: the kernel's parent-death
    signal (Linux ``prctl``), and a watchdog thread on the parent's pid (other systems, and a
    parent that died before the ``prctl``)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))

    def watch():
        while os.getppid() == parent:
            time.sleep(WATCHDOG_PERIOD)
        os._exit(1)  # reparented: the main process is gone

    threading.Thread(target=watch, name="ssmm-pin-parent-watchdog", daemon=True).start()


def _pool_worker(parent: int) -> None:
    """A pool worker's start-up: :func:`_worker_signals`, and die with the main process."""
    _worker_signals()
    _die_with_parent(parent)


def _stop_pool(pool) -> None:
    """Terminate the pool's workers at once (``shutdown`` alone would wait for every queued run)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # no public API before Python 3.14
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=1.0)
        if proc.is_alive():
            proc.kill()
    pool.shutdown(wait=False, cancel_futures=True)


def _run_pool(spec, todo, finished, workers: int, attempts: str | None = None) -> None:
    """The runs on a local process pool; on an interrupt the pending runs are cancelled and the
    workers terminated.

    A worker that dies breaks the pool (Python then terminates the others, SIGTERM): every run
    not finished is submitted again on a new pool. A run whose own worker died (by another
    signal than the pool's SIGTERM; its pid is the last in its ``attempts`` log) is given up
    after :data:`MAX_ATTEMPTS` such deaths; the runs stopped with the pool are not charged.
    """
    pending, deaths = list(todo), dict.fromkeys((p["run_id"] for p in todo), 0)
    while pending:
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_pool_worker, initargs=(os.getpid(),))
        lost = []
        try:
            futures = {}
            for p in pending:
                try:
                    futures[pool.submit(_tracked_run_point, spec, p, attempts)] = p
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
            _stop_pool(pool)
            raise
        pool.shutdown()
        died = {pid for pid, proc in procs.items() if proc.exitcode not in (None, 0, -signal.SIGTERM)}
        pending = []
        for p in lost:
            starts = attempts_of(attempts, p["run_id"])
            if starts and (starts[-1] in died or not procs):  # no process list: charge every started run
                deaths[p["run_id"]] += 1
            if deaths[p["run_id"]] >= MAX_ATTEMPTS:
                finished(_died(p, attempts, "killed while it ran"))
            else:
                pending.append(p)
        if lost:
            logging.getLogger(__name__).warning(
                "sweep: a worker died; %d run(s) started again, %d given up", len(pending), len(lost) - len(pending)
            )


def _run_dask(spec, todo, finished, workers: int, scheduler: str | None, attempts: str | None = None) -> None:
    """The runs on Dask (a scheduler's cluster, or a LocalCluster of ``workers`` processes); on an
    interrupt the futures are cancelled; a LocalCluster's workers are killed, not restarted by
    their nannies, before it is closed (a restarted worker would outlive the sweep).

    A worker that dies mid-run is restarted by its nanny and the scheduler starts the run again
    (a LocalCluster's scheduler allows :data:`MAX_ATTEMPTS` - 1 such failures per run; an existing
    scheduler its own ``distributed.scheduler.allowed-failures``); a run that still fails
    (``KilledWorker``) is recorded as an error and the sweep goes on.
    """
    import dask
    from dask.distributed import Client, KilledWorker, LocalCluster, WorkerPlugin
    from dask.distributed import as_completed as dask_completed

    class WorkerSignals(WorkerPlugin):
        def setup(self, worker):  # runs on the worker process's main thread
            _worker_signals()

    with dask.config.set({"distributed.scheduler.allowed-failures": MAX_ATTEMPTS - 1}):
        cluster = (
            None
            if scheduler
            else LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        )
    client = Client(scheduler or cluster)
    futures = []
    log = logging.getLogger("distributed")
    level = log.level
    try:
        if cluster is not None:
            client.register_plugin(WorkerSignals(), name="ssmm-pin-worker-signals")
        points = {}
        for p in todo:
            points[client.submit(_tracked_run_point, spec, p, attempts, pure=False, retries=0)] = p
        futures = list(points)
        for fut in dask_completed(futures):
            try:
                row = fut.result()
            except KilledWorker as exc:
                row = _died(points[fut], attempts, f"Dask: {exc}")
            finished(row)
    except BaseException:
        log.setLevel(logging.ERROR)  # a stopped sweep's "lost computed tasks" warnings: known
        if cluster is None:
            client.cancel(futures, force=True)
        else:
            _kill_local_workers(cluster)
        raise
    finally:
        try:
            client.close(timeout=2)
            if cluster is not None:
                cluster.close(timeout=2)
        except TimeoutError:  # a loaded machine (or a worker just restarted): the runs are done
            log.warning("sweep: the Dask cluster did not close within 2 s; its processes end with this one")
        finally:
            log.setLevel(level)


def _kill_local_workers(cluster, wait: float = 2.0) -> None:
    """Kill a LocalCluster's worker processes at once, their nannies told first not to restart
    them (a run cannot be cancelled mid-step anyway; its row is simply not written)."""
    nannies = list(cluster.workers.values())
    for nanny in nannies:
        nanny.close_gracefully(reason="sweep interrupted")
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in [n.pid for n in nannies if n.is_alive()]:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait / 2
        while time.monotonic() < deadline and any(n.is_alive() for n in nannies):
            time.sleep(0.05)


def sweep(
    spec: SweepSpec,
    out: str | Path,
    workers: int = 1,
    scheduler: str | None = None,
    dask_local: bool = False,
    max_runs: int | None = None,
    progress: bool = True,
) -> list[dict]:
    """Run the sweep into ``out`` (``results.csv`` and figures); returns the rows.

    Args:
        workers: processes of the local pool (or Dask LocalCluster workers).
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``).
        dask_local: run on a Dask LocalCluster of ``workers`` processes.
        max_runs: stop after this many new runs (for tests of interruption; None: all).

    Raises:
        KeyboardInterrupt: on Ctrl-C or SIGTERM, after the workers are stopped; its message says
            how many runs ``results.csv`` holds and how to resume.
    """
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = out / "results.csv"
    keys = sorted(spec.vary)
    done = {r["run_id"]: r for r in read_table(table)}
    todo = [p for p in spec.points() if p["run_id"] not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    rows = list(done.values())
    bar = tqdm(total=len(todo), desc=f"sweep {spec.scenario}", unit="run", disable=not progress)

    def finished(row):
        rows.append(row)
        _write_table(rows, table, keys)
        bar.update(1)

    # Ctrl-C (SIGINT to the process group or to this process) and SIGTERM stop the sweep: the
    # pending runs are cancelled and the workers stopped, results.csv keeps every finished run.
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if _main_thread() else None
    attempts = str(out / ATTEMPTS_DIR)
    shutil.rmtree(attempts, ignore_errors=True)  # every run to do starts with no attempt
    try:
        if scheduler or dask_local:
            _run_dask(spec, todo, finished, workers, scheduler, attempts)
        elif workers > 1:
            _run_pool(spec, todo, finished, workers, attempts)
        else:
            for p in todo:
                finished(_tracked_run_point(spec, p, attempts))
    except KeyboardInterrupt:
        bar.close()
        raise KeyboardInterrupt(
            f"sweep stopped: {len(rows)} of {len(done) + len(todo)} runs are in {table}; "
            "run the same command again to resume (finished runs are not redone)"
        ) from None
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    bar.close()
    shutil.rmtree(attempts, ignore_errors=True)
    (out / "sweep.json").write_text(
        json.dumps(
            {
                "scenario": spec.scenario,
                "controllers": list(spec.controllers),
                "vary": spec.vary,
                "samples": spec.samples,
                "seed": spec.seed,
                "duration": spec.duration,
                "overrides": list(spec.overrides),
            },
            indent=2,
        )
    )
    final = read_table(table)
    summary = reliability_summary(final)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    figures(final, keys, out)
    return final


#: Per-run counts that the sweep's summary totals.
EVENT_COLUMNS = ("solver_failures", "input_bound_violations", "non_finite_inputs")


def reliability_summary(rows: list[dict]) -> dict[str, dict]:
    """Per controller: runs, runs that did not succeed (``failed_runs``: status failed or error;
    ``error_runs``: those that raised), and the totals of solver failures, input
    bound violations and non-finite inputs over the finished runs, each with the run ids where
    they happened (``summary.json``)."""
    out: dict[str, dict] = {}
    for row in rows:
        c = out.setdefault(
            row["controller"],
            {
                "runs": 0,
                "failed_runs": 0,
                "failed_run_ids": [],
                "error_runs": 0,
                **{k: 0 for k in EVENT_COLUMNS},
                **{f"{k}_run_ids": [] for k in EVENT_COLUMNS},
            },
        )
        c["runs"] += 1
        if row.get("status") != "ok":
            c["failed_runs"] += 1
            c["failed_run_ids"].append(row["run_id"])
            if row.get("status") != "failed":  # raised: no metrics to total
                c["error_runs"] += 1
                continue
        for k in EVENT_COLUMNS:
            n = int(row.get(k) or 0)
            if n:
                c[k] += n
                c[f"{k}_run_ids"].append(row["run_id"])
    return out


#: Above this many distinct values of a key (random draws), the figures bin them.
FIGURE_BINS = 8


def figure_groups(values: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """The x positions and members (indices into ``values``) of a sweep figure's groups: one per
    distinct value of a grid, or :data:`FIGURE_BINS` equal bins when the values are random draws."""
    distinct = np.unique(values)
    if distinct.size <= FIGURE_BINS + 2:
        return distinct, [np.flatnonzero(values == x) for x in distinct]
    edges = np.linspace(distinct[0], distinct[-1], FIGURE_BINS + 1)
    which = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, FIGURE_BINS - 1)
    members = [np.flatnonzero(which == b) for b in range(FIGURE_BINS)]
    centers = 0.5 * (edges[:-1] + edges[1:])
    keep = [k for k, m in enumerate(members) if m.size]
    return centers[keep], [members[k] for k in keep]


def figures(rows: list[dict], keys: list[str], out: Path) -> None:
    """C_zeta_b of every successful run (dots) with the median per grid value, or per bin of
    random draws (line), and the success rate, against each varied parameter, per controller."""
    import matplotlib.pyplot as plt

    from ssmm_pin.viz.figures import COLORS, LABELS, save_figure

    for key in keys:
        fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
        binned = False
        for ctrl in sorted({r["controller"] for r in rows}):
            mine = [r for r in rows if r["controller"] == ctrl]
            x = np.array([float(r[key]) for r in mine])
            ok = np.array([r["status"] == "ok" for r in mine])
            cost = np.array([float(r["C_zeta_b"]) if r["status"] == "ok" else np.nan for r in mine])
            centers, members = figure_groups(x)
            binned |= centers.size < np.unique(x).size
            color, label = COLORS.get(ctrl), LABELS.get(ctrl, ctrl)
            a.scatter(x[ok], cost[ok], s=12, alpha=0.35, color=color, edgecolors="none")
            med = [np.median(cost[m][ok[m]]) if ok[m].any() else np.nan for m in members]
            a.plot(centers, med, "o-", color=color, label=label)
            b.plot(centers, [ok[m].mean() for m in members], "o-", color=color, label=label)
        per = f"bin ({FIGURE_BINS} bins)" if binned else "value"
        a.set(xlabel=key, ylabel=f"C_zeta_b (dots: runs; line: median per {per})", yscale="log")
        b.set(xlabel=key, ylabel=f"success rate (per {per})", ylim=(-0.05, 1.05))
        a.legend(fontsize=8)
        fig.tight_layout()
        save_figure(fig, out / f"sweep_{key.replace('.', '_')}.png")
