"""One point of a sweep run in a worker: its row (never an exception), and the log of its
starts (the pid of each worker that started it) that tells a run whose worker died."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from ssmm_pin.interrupts import temporary_directory
from ssmm_pin.studies.sweep.spec import SweepSpec
from ssmm_pin.studies.sweep.table import METRIC_COLUMNS

#: Starts of a run whose worker died before it is recorded as an error (one retry).
MAX_ATTEMPTS = 2
#: Folder (in the sweep's output) where each run's starts are logged, one line (pid) per start.
ATTEMPTS_DIR = ".attempts"


def point_scenario(spec: SweepSpec, point: dict):
    """The scenario of one point: the sweep's overrides, then the point's values, its duration.

    Raises:
        ScenarioError: a bad value.
    """
    from ssmm_pin.scenarios.scenario import load_scenario

    scen = load_scenario(spec.scenario, list(spec.overrides) + [f"{k}={v!r}" for k, v in point["values"].items()])
    return scen.with_duration(spec.duration) if spec.duration else scen


def run_point(spec: SweepSpec, point: dict) -> dict:
    """One closed-loop run of the sweep; never raises: errors are returned in the row."""
    from ssmm_pin.closed_loop.controllers import controller_name
    from ssmm_pin.closed_loop.runner import run
    from ssmm_pin.model import load_robot
    from ssmm_pin.studies.compare import controller_robot, scenario_controller

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    row = {"run_id": point["run_id"], "controller": point["controller"], **point["values"]}
    try:
        controller_name(point["controller"])  # one from outside resolved first: the scenario may hold its table
        scen = point_scenario(spec, point)
        robot = load_robot(arm=spec.arm)
        with temporary_directory(prefix="ssmm-sweep-") as tmp:
            model = controller_robot(scen, robot, tmp)
            ctrl = scenario_controller(scen, point["controller"], model)
            metrics = run(scen, ctrl, robot, progress=False).metrics
        row.update({k: metrics[k] for k in METRIC_COLUMNS}, status=metrics["status"], error=metrics["status_reason"])
    except Exception as exc:  # noqa: BLE001 (a sweep records every failure and goes on)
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


def tracked_run_point(spec: SweepSpec, point: dict, folder: str | None) -> dict:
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


def died_row(point: dict, folder: str | None, why: str) -> dict:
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
