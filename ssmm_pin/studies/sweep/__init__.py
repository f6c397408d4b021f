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

The modules: :mod:`.spec` (the points), :mod:`.points` (one run in a worker, its attempts),
:mod:`.table` (``results.csv``, ``summary.json``), :mod:`.backends` (pool, Dask),
:mod:`.plots` and :mod:`.driver` (``sweep`` itself); the workers' start-up and stopping are
:mod:`ssmm_pin.studies.workers`.
"""

from __future__ import annotations

from ssmm_pin.studies.sweep.driver import resumes, sweep
from ssmm_pin.studies.sweep.plots import FIGURE_BINS, figure_groups, figures
from ssmm_pin.studies.sweep.points import ATTEMPTS_DIR, MAX_ATTEMPTS, attempts_of, run_point
from ssmm_pin.studies.sweep.spec import SweepSpec, parse_vary
from ssmm_pin.studies.sweep.table import (
    EVENT_COLUMNS,
    METRIC_COLUMNS,
    TIMING_COLUMNS,
    read_table,
    reliability_summary,
)

__all__ = [
    "ATTEMPTS_DIR",
    "EVENT_COLUMNS",
    "FIGURE_BINS",
    "MAX_ATTEMPTS",
    "METRIC_COLUMNS",
    "TIMING_COLUMNS",
    "SweepSpec",
    "attempts_of",
    "figure_groups",
    "figures",
    "parse_vary",
    "read_table",
    "reliability_summary",
    "resumes",
    "run_point",
    "sweep",
]
