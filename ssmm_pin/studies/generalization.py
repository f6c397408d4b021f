"""Judged on what it never saw: the controllers on random held-out conditions of one world.

Each condition is a seed of the ``held-out`` split (:mod:`ssmm_pin.scenarios.conditions`,
disjoint from the tuner's training seeds), on the path kinds of the given scenarios in turn;
every controller runs every condition with the world's shipped gains (or ``gains``). The rows go
to ``results.csv`` as each run ends (a run started again into the same folder resumes), then
``summary.json`` (per controller the median and worst C_zeta_b and C_zeta_a, the median base
input variation, the failed solves and runs, the median step time; the share of conditions where
each controller beats the ``reference`` one, the PID by default, and where R-NMPC beats each
other controller), ``table.md`` and the figures ``heldout_pairs.png`` (per-condition dots, each
controller against the reference) and ``heldout_box.png``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ssmm_pin.errors import RunAborted, RunFailedWarning
from ssmm_pin.files import write_text_atomic

#: results.csv's metric columns.
COLUMNS = (
    "C_zeta_b", "C_zeta_a", "C_u_b", "max_position_error_b", "du_tau_b", "du_F_b", "solver_failures",
    "solve_time_ms_median",
)  # fmt: skip
#: A run farther than this from the reference is stopped and counted as diverged [m].
ABORT_ERROR = 5.0


@dataclass(frozen=True)
class HeldOut:
    """``n`` held-out conditions from the ``start``-th seed, on the path kinds of ``scenarios`` in
    turn, ``duration`` [s] each, with ``overrides`` (e.g. ``plant.engine=mujoco``) and ``gains``
    files over the world's shipped gains, for ``controllers``."""

    n: int = 50
    duration: float = 60.0
    scenarios: tuple[str, ...] = ("circle-disturbance", "lemniscate-disturbance", "square-mismatch")
    controllers: tuple[str, ...] = ("pid", "nmpc", "rnmpc")
    start: int = 0
    overrides: tuple[str, ...] = ()
    gains: tuple[str, ...] = ()

    def tasks(self) -> list[dict]:
        from ssmm_pin.scenarios.conditions import seeds

        out = []
        for i, seed in enumerate(seeds("held-out", self.n, self.start)):
            name = self.scenarios[i % len(self.scenarios)]
            sets = [*self.overrides, f"condition.seed={seed}", 'condition.split="held-out"']
            for ctrl in self.controllers:
                out.append({"seed": seed, "scenario": name, "controller": ctrl, "overrides": sets, "spec": self})
        return out


def run_task(task: dict) -> dict:
    """One held-out run; its row (``status`` ok, diverged, or failed with the error)."""
    from ssmm_pin.closed_loop.runner import run
    from ssmm_pin.model import load_robot
    from ssmm_pin.scenarios.scenario import load_scenario
    from ssmm_pin.studies.compare import controller_robot, scenario_controller

    spec: HeldOut = task["spec"]
    row = {"seed": task["seed"], "scenario": task["scenario"], "controller": task["controller"]}
    scen = load_scenario(task["scenario"], task["overrides"], gains=list(spec.gains)).with_duration(spec.duration)
    robot = load_robot()
    with tempfile.TemporaryDirectory() as tmp:
        model = controller_robot(scen, robot, Path(tmp))
        ctrl = scenario_controller(scen, task["controller"], model)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RunFailedWarning)  # recorded in the row's status
                metrics = run(scen, ctrl, robot, progress=False, abort_error=ABORT_ERROR).metrics
        except RunAborted as exc:
            return {**row, **dict.fromkeys(COLUMNS, math.nan), "status": "diverged", "error": str(exc)}
    if metrics["status"] != "ok":
        return {**row, **dict.fromkeys(COLUMNS, math.nan), "status": "failed", "error": metrics["status_reason"]}
    return {
        **row,
        **{k: float(metrics[k]) for k in COLUMNS},
        "status": "ok",
        "error": "",
        "gains": "+".join(scen.gains),
    }


FIELDS = ("seed", "scenario", "controller", *COLUMNS, "status", "error", "gains")


def _write(rows: list[dict], path: Path) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=FIELDS)
    w.writeheader()
    for r in sorted(rows, key=lambda r: (r["seed"], r["controller"])):
        w.writerow({k: r.get(k, "") for k in FIELDS})
    write_text_atomic(path, buf.getvalue())


def _read(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["seed"] = int(r["seed"])
        for k in COLUMNS:  # a column an older results.csv lacks reads as nan
            r[k] = float(r[k]) if r.get(k) not in (None, "", "nan") else math.nan
    return rows


def evaluate(spec: HeldOut, out: str | Path, workers: int = 1, progress: bool = True, reference: str = "pid") -> dict:
    """Run ``spec`` into ``out`` (see the module docstring), win rates and dots against
    ``reference``; returns the summary."""
    from tqdm import tqdm

    from ssmm_pin.studies.executor import Executor

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = out / "results.csv"
    rows = _read(table)
    done = {(r["seed"], r["controller"]) for r in rows}
    todo = [t for t in spec.tasks() if (t["seed"], t["controller"]) not in done]
    write_text_atomic(out / "spec.json", json.dumps({k: v for k, v in spec.__dict__.items()}, indent=2, default=list))
    executor = Executor(workers)
    with tqdm(total=len(todo), desc="held-out runs", unit="run", disable=not progress) as bar:
        try:
            for _, row in executor.map(run_task, todo):
                rows.append(row)
                _write(rows, table)
                bar.update(1)
        finally:
            executor.close()
    summary = summarize(rows, spec.controllers, reference)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    write_text_atomic(out / "table.md", table_markdown(summary))
    figures(rows, spec.controllers, out, reference)
    return summary


def _wins(by: dict, seeds: list[int], a: str, b: str) -> dict:
    """On how many conditions (both run) ``a``'s C_zeta_b is below ``b``'s: ``a`` finished, and
    ``b`` finished higher or did not finish."""
    wins = total = 0
    for s in seeds:
        ra, rb = by.get((s, a)), by.get((s, b))
        if ra is None or rb is None:
            continue
        total += 1
        wins += ra["status"] == "ok" and (rb["status"] != "ok" or ra["C_zeta_b"] < rb["C_zeta_b"])
    return {"wins": wins, "of": total, "share": wins / total if total else math.nan}


def _stat(rows: list[dict], key: str, how) -> float:
    vals = np.array([r.get(key, math.nan) for r in rows], dtype=float)
    vals = vals[np.isfinite(vals)]
    return float(how(vals)) if vals.size else math.nan


def summarize(rows: list[dict], controllers, reference: str = "pid") -> dict:
    """Per controller, over its finished runs: runs, diverged or failed runs, median and worst
    C_zeta_b and C_zeta_a, median base input variation (du_tau_b, du_F_b), failed solves (in
    all and the runs with any), the median of the runs' median step times; for each controller
    against ``reference`` (``<c>_beats_<reference>``) and R-NMPC against each other controller
    (``rnmpc_beats_<c>``), the share of conditions where it is lower (see :func:`_wins`)."""
    by = {(r["seed"], r["controller"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    out: dict = {"conditions": len(seeds), "reference": reference, "controllers": {}}
    for c in controllers:
        mine = [by[s, c] for s in seeds if (s, c) in by]
        ok = [r for r in mine if r["status"] == "ok"]
        out["controllers"][c] = {
            "runs": len(mine),
            "not_finished": sum(r["status"] != "ok" for r in mine),
            "median_C_zeta_b": _stat(ok, "C_zeta_b", np.median),
            "worst_C_zeta_b": _stat(ok, "C_zeta_b", np.max),
            "median_C_zeta_a": _stat(ok, "C_zeta_a", np.median),
            "worst_C_zeta_a": _stat(ok, "C_zeta_a", np.max),
            "median_du_tau_b": _stat(ok, "du_tau_b", np.median),
            "median_du_F_b": _stat(ok, "du_F_b", np.median),
            "solver_failures": _stat(ok, "solver_failures", np.sum),
            "runs_with_failed_solves": sum(r.get("solver_failures", 0) > 0 for r in ok),
            "median_step_ms": _stat(ok, "solve_time_ms_median", np.median),
        }
    if reference in controllers:
        for c in controllers:
            if c != reference:
                out[f"{c}_beats_{reference}"] = _wins(by, seeds, c, reference)
    if "rnmpc" in controllers:
        for c in controllers:
            if c != "rnmpc":
                out[f"rnmpc_beats_{c}"] = _wins(by, seeds, "rnmpc", c)
    return out


def table_markdown(summary: dict) -> str:
    """The summary as Markdown."""
    ref = summary.get("reference", "pid")
    lines = [
        f"{summary['conditions']} held-out conditions",
        "",
        f"| controller | C_zeta_b median / worst | C_zeta_a median / worst | du_tau_b / du_F_b median "
        f"| failed solves (runs) | not finished | step median [ms] | below {ref} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c, s in summary["controllers"].items():
        w = summary.get(f"{c}_beats_{ref}")
        wins = f"{w['wins']} of {w['of']}" if w else "-"
        lines.append(
            f"| {c} | {s['median_C_zeta_b']:.4g} / {s['worst_C_zeta_b']:.4g} "
            f"| {s['median_C_zeta_a']:.4g} / {s['worst_C_zeta_a']:.4g} "
            f"| {s['median_du_tau_b']:.3g} / {s['median_du_F_b']:.3g} "
            f"| {s['solver_failures']:g} ({s['runs_with_failed_solves']}) | {s['not_finished']} "
            f"| {s['median_step_ms']:.3g} | {wins} |"
        )
    lines.append("")
    for k, v in summary.items():
        if k.startswith("rnmpc_beats_") and k != f"rnmpc_beats_{ref}":
            lines.append(
                f"- R-NMPC below {k.removeprefix('rnmpc_beats_')}: {v['wins']} of {v['of']} ({v['share']:.0%})"
            )
    return "\n".join(lines) + "\n"


def figures(rows: list[dict], controllers, out: Path, reference: str = "pid") -> None:
    """Per-condition dots, each controller's C_zeta_b against the ``reference`` one's (below the
    diagonal: that controller better), by path kind; and the distribution per controller."""
    from ssmm_pin.viz.figures import COLORS, LABELS, save_figure, subplots

    by = {(r["seed"], r["controller"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    others = [c for c in controllers if c != reference]
    if reference in controllers and others:
        fig, axes = subplots(1, len(others), figsize=(5 * len(others), 4.6), squeeze=False)
        from ssmm_pin.scenarios.scenario import load_scenario

        kinds = sorted({r["scenario"] for r in rows})
        ref_label = LABELS.get(reference, reference)
        for ax, c in zip(axes[0], others):
            label = LABELS.get(c, c)
            for kind, marker in zip(kinds, "os^Dv"):
                path = load_scenario(kind).path.kind
                pts = [
                    (by[s, reference]["C_zeta_b"], by[s, c]["C_zeta_b"])
                    for s in seeds
                    if (s, c) in by and (s, reference) in by and by[s, c]["scenario"] == kind
                ]
                finite = np.array([p for p in pts if np.all(np.isfinite(p))])
                if finite.size:
                    ax.scatter(finite[:, 0], finite[:, 1], s=22, marker=marker, alpha=0.75, label=f"{path} paths")
            lim = [min(ax.get_xlim()[0], ax.get_ylim()[0]), max(ax.get_xlim()[1], ax.get_ylim()[1])]
            ax.plot(lim, lim, "k--", lw=1, label="equal")
            ax.set(xscale="log", yscale="log", xlabel=f"{ref_label} C_zeta_b", ylabel=f"{label} C_zeta_b")
            ax.set_title(f"{label} against {ref_label} (below the line: {label} better)", fontsize=9)
            ax.legend(fontsize=7)
        fig.tight_layout()
        save_figure(fig, out / "heldout_pairs.png")
    fig, ax = subplots(figsize=(5.5, 4))
    data = [[by[s, c]["C_zeta_b"] for s in seeds if (s, c) in by and by[s, c]["status"] == "ok"] for c in controllers]
    parts = ax.boxplot(data, tick_labels=[LABELS.get(c, c) for c in controllers], patch_artist=True)
    for patch, c in zip(parts["boxes"], controllers):
        patch.set_facecolor(COLORS.get(c, "0.7"))
        patch.set_alpha(0.5)
    ax.set(yscale="log", ylabel="C_zeta_b", title=f"{len(seeds)} held-out conditions")
    fig.tight_layout()
    save_figure(fig, out / "heldout_box.png")
