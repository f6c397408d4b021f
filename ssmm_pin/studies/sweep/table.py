"""A sweep's ``results.csv`` (one row per point, rewritten atomically after each run) and its
reliability summary per controller (``summary.json``)."""

from __future__ import annotations

import contextlib
import csv
from pathlib import Path

from ssmm_pin.closed_loop.metrics import REPORTED

#: Columns whose values depend on the machine's load, not on the run (left out of comparisons);
#: the steps cut by ``control.time_limit`` are among them, and ``interpreted_steps``: the steps run
#: before the controller's compiled code was built.
TIMING_COLUMNS = (
    "solve_time_ms_median",
    "solve_time_ms_p95",
    "solve_time_ms_p99",
    "solve_time_ms_max",
    "time_limited_steps",
    "realtime_factor",
    "interpreted_steps",
)
#: results.csv's metric columns: the reported indices, the machine-dependent ones last.
METRIC_COLUMNS = (*(k for k in REPORTED if k not in TIMING_COLUMNS), *TIMING_COLUMNS)
#: Per-run counts that the sweep's summary totals.
EVENT_COLUMNS = ("solver_failures", "input_bound_violations", "non_finite_inputs")
#: results.csv's columns that are not numbers.
TEXT_COLUMNS = ("run_id", "controller", "status", "error")


def write_table(rows: list[dict], path: Path, keys: list[str]) -> None:
    """``rows`` (sorted by run id) as ``path``, written to a temporary file and renamed."""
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
            elif k not in TEXT_COLUMNS:
                with contextlib.suppress(ValueError):  # an empty cell stays text
                    row[k] = float(v)
    return rows


def _empty_counts() -> dict:
    return {
        "runs": 0,
        "failed_runs": 0,
        "failed_run_ids": [],
        "error_runs": 0,
        **{k: 0 for k in EVENT_COLUMNS},
        **{f"{k}_run_ids": [] for k in EVENT_COLUMNS},
    }


def reliability_summary(rows: list[dict]) -> dict[str, dict]:
    """Per controller: runs, runs that did not succeed (``failed_runs``: status failed or error;
    ``error_runs``: those that raised), and the totals of solver failures, input
    bound violations and non-finite inputs over the finished runs, each with the run ids where
    they happened (``summary.json``)."""
    out: dict[str, dict] = {}
    for row in rows:
        c = out.setdefault(row["controller"], _empty_counts())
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
