"""The sweep itself: the points missing from ``results.csv`` run on the chosen backend, each row
written as it finishes, and at the end the spec, the summary and the figures."""

from __future__ import annotations

import functools
import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from ssmm_pin.errors import Interrupted
from ssmm_pin.files import mark_output, output_kind, refuse_foreign, write_text_atomic
from ssmm_pin.interrupts import handled_signals, interrupt_signal
from ssmm_pin.studies.pool import Executor, Retries
from ssmm_pin.studies.sweep.plots import figures
from ssmm_pin.studies.sweep.points import ATTEMPTS_DIR, MAX_ATTEMPTS, attempts_of, died_row, tracked_run_point
from ssmm_pin.studies.sweep.spec import SweepSpec
from ssmm_pin.studies.sweep.table import read_table, reliability_summary, write_table

if TYPE_CHECKING:
    from collections.abc import Callable


def _run_all(
    spec: SweepSpec,
    todo: list[dict],
    finished: Callable[[dict], None],
    workers: int,
    scheduler: str | None,
    dask_local: bool,
    attempts: str,
) -> None:
    """The runs ``todo`` in this process, on a local pool or on Dask; a run whose worker died each
    of :data:`MAX_ATTEMPTS` times is an error row, and the sweep goes on."""
    retries: Retries[dict, dict] = Retries(
        max_deaths=MAX_ATTEMPTS,
        started_by=lambda p: attempts_of(attempts, p["run_id"]),
        given_up=lambda p, why: died_row(p, attempts, why),
    )
    executor = Executor(workers, scheduler, dask_local, allowed_failures=MAX_ATTEMPTS - 1)
    try:
        executor.run_each(functools.partial(tracked_run_point, spec, folder=attempts), todo, finished, retries)
    finally:
        executor.close()


def resumes(folder: str | Path, spec: SweepSpec) -> bool:
    """Whether a sweep of ``spec`` into ``folder`` continues the sweep there: a sweep folder of
    the same spec (its ``sweep.json``), or one interrupted before it wrote that."""
    folder = Path(folder)
    if output_kind(folder) != "sweep":
        return False
    recorded = folder / "sweep.json"
    if not recorded.is_file():
        return True
    try:
        return json.loads(recorded.read_text()) == json.loads(json.dumps(spec.as_dict()))
    except (OSError, ValueError):  # unreadable: another sweep's, for all we know
        return False


def _write_outputs(out: Path, table: Path, keys: list[str]) -> list[dict]:
    """``summary.json`` and the figures of the finished table; returns its rows."""
    final = read_table(table)
    summary = reliability_summary(final)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    figures(final, keys, out)
    return final


def sweep(
    spec: SweepSpec,
    out: str | Path,
    workers: int = 1,
    scheduler: str | None = None,
    dask_local: bool = False,
    max_runs: int | None = None,
    progress: bool = True,
) -> list[dict]:
    """Run the sweep into ``out`` (``results.csv`` and figures); returns the rows. A sweep into
    a sweep folder goes on from its ``results.csv`` (finished runs are not redone).

    Args:
        workers: processes of the local pool (or Dask LocalCluster workers).
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``).
        dask_local: run on a Dask LocalCluster of ``workers`` processes.
        max_runs: stop after this many new runs (for tests of interruption; None: all).

    Returns:
        The rows of ``results.csv`` (one per run, earlier runs of a resumed sweep included).

    Raises:
        OutputFolderError: ``out`` is a file, or a folder of files that are not ssmm-pin's output.
        Interrupted: on Ctrl-C or SIGTERM (its ``signal``), after the workers are stopped; its
            message says how many runs ``results.csv`` holds and how to resume.
    """
    from tqdm import tqdm

    from ssmm_pin.model import load_robot

    if spec.arm is not None:  # a bad arm is an error before any run; its URDF is composed once, here
        load_robot(arm=spec.arm)
    out = Path(out)
    refuse_foreign(out)
    out.mkdir(parents=True, exist_ok=True)
    mark_output(out, "sweep")
    write_text_atomic(out / "sweep.json", json.dumps(spec.as_dict(), indent=2))  # before any run: resumes() reads it
    table = out / "results.csv"
    keys = sorted(spec.vary)
    done = {r["run_id"]: r for r in read_table(table)}
    todo = [p for p in spec.points() if p["run_id"] not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    rows = list(done.values())
    bar = tqdm(total=len(todo), desc=f"sweep {spec.scenario}", unit="run", disable=not progress)

    def finished(row: dict) -> None:
        rows.append(row)
        write_table(rows, table, keys)
        bar.update(1)

    # Ctrl-C (SIGINT to the process group or to this process) and SIGTERM stop the sweep: the
    # pending runs are cancelled and the workers stopped, results.csv keeps every finished run.
    attempts = str(out / ATTEMPTS_DIR)
    shutil.rmtree(attempts, ignore_errors=True)  # every run to do starts with no attempt
    try:
        with handled_signals():
            _run_all(spec, todo, finished, workers, scheduler, dask_local, attempts)
    except KeyboardInterrupt as exc:
        bar.close()
        raise Interrupted(
            f"sweep stopped: {len(rows)} of {len(done) + len(todo)} runs are in {table}; "
            "run the same command again to resume (finished runs are not redone)",
            interrupt_signal(exc),
        ) from None
    bar.close()
    shutil.rmtree(attempts, ignore_errors=True)
    return _write_outputs(out, table, keys)
