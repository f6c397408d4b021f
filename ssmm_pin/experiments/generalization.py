"""Judged on what it never saw: the controllers on random held-out conditions of one world.

Each condition is a seed of the ``held-out`` split (:mod:`ssmm_pin.experiments.conditions`,
disjoint from the tuner's training seeds), on the path kinds of the given scenarios in turn;
every controller runs every condition with the world's shipped gains (or ``gains``). The rows go
to ``results.csv`` as each run ends (a run started again into the same folder resumes), then
``summary.json`` (per controller the median and worst C_zeta_b, the failed runs; the share of
conditions where R-NMPC beats each other controller), ``table.md`` and the figures
``heldout_pairs.png`` (per-condition dots, R-NMPC against each other controller) and
``heldout_box.png``.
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
COLUMNS = ("C_zeta_b", "C_zeta_a", "C_u_b", "max_position_error_b", "du_tau_b", "solver_failures")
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
        from ssmm_pin.experiments.conditions import seeds

        out = []
        for i, seed in enumerate(seeds("held-out", self.n, self.start)):
            name = self.scenarios[i % len(self.scenarios)]
            sets = [*self.overrides, f"condition.seed={seed}", 'condition.split="held-out"']
            for ctrl in self.controllers:
                out.append({"seed": seed, "scenario": name, "controller": ctrl, "overrides": sets, "spec": self})
        return out


def run_task(task: dict) -> dict:
    """One held-out run; its row (``status`` ok, diverged, or failed with the error)."""
    from ssmm_pin.experiments.compare import controller_robot, scenario_controller
    from ssmm_pin.experiments.runner import run
    from ssmm_pin.experiments.scenario import load_scenario
    from ssmm_pin.model import load_robot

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
        for k in COLUMNS:
            r[k] = float(r[k]) if r[k] not in ("", "nan") else math.nan
    return rows


def evaluate(spec: HeldOut, out: str | Path, workers: int = 1, progress: bool = True) -> dict:
    """Run ``spec`` into ``out`` (see the module docstring); returns the summary."""
    from tqdm import tqdm

    from ssmm_pin.experiments.executor import Executor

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
    summary = summarize(rows, spec.controllers)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    write_text_atomic(out / "table.md", table_markdown(summary))
    figures(rows, spec.controllers, out)
    return summary


def summarize(rows: list[dict], controllers) -> dict:
    """Per controller: runs, diverged or failed runs, median and worst C_zeta_b (over its finished
    runs); and for R-NMPC against each other controller, the share of conditions (both finished,
    or the other one diverged) where R-NMPC's C_zeta_b is lower."""
    by = {(r["seed"], r["controller"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    out: dict = {"conditions": len(seeds), "controllers": {}}
    for c in controllers:
        mine = [by[s, c] for s in seeds if (s, c) in by]
        ok = np.array([r["C_zeta_b"] for r in mine if r["status"] == "ok"])
        out["controllers"][c] = {
            "runs": len(mine),
            "not_finished": sum(r["status"] != "ok" for r in mine),
            "median_C_zeta_b": float(np.median(ok)) if ok.size else math.nan,
            "worst_C_zeta_b": float(np.max(ok)) if ok.size else math.nan,
        }
    if "rnmpc" in controllers:
        for c in controllers:
            if c == "rnmpc":
                continue
            wins = total = 0
            for s in seeds:
                a, b = by.get((s, "rnmpc")), by.get((s, c))
                if a is None or b is None or a["status"] != "ok":
                    total += a is not None and b is not None
                    continue
                total += 1
                wins += b["status"] != "ok" or a["C_zeta_b"] < b["C_zeta_b"]
            out[f"rnmpc_beats_{c}"] = {"wins": wins, "of": total, "share": wins / total if total else math.nan}
    return out


def table_markdown(summary: dict) -> str:
    """The summary as Markdown."""
    lines = [
        f"{summary['conditions']} held-out conditions",
        "",
        "| controller | median C_zeta_b | worst C_zeta_b | not finished |",
        "|---|---|---|---|",
    ]
    for c, s in summary["controllers"].items():
        lines.append(f"| {c} | {s['median_C_zeta_b']:.3f} | {s['worst_C_zeta_b']:.3f} | {s['not_finished']} |")
    lines.append("")
    for k, v in summary.items():
        if k.startswith("rnmpc_beats_"):
            lines.append(
                f"- R-NMPC below {k.removeprefix('rnmpc_beats_')}: {v['wins']} of {v['of']} ({v['share']:.0%})"
            )
    return "\n".join(lines) + "\n"


def figures(rows: list[dict], controllers, out: Path) -> None:
    """Per-condition dots, R-NMPC's C_zeta_b against each other controller's (below the diagonal:
    R-NMPC better), by path kind; and the distribution per controller."""
    from ssmm_pin.viz.figures import COLORS, LABELS, save_figure, subplots

    by = {(r["seed"], r["controller"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    others = [c for c in controllers if c != "rnmpc"]
    if "rnmpc" in controllers and others:
        fig, axes = subplots(1, len(others), figsize=(5 * len(others), 4.6), squeeze=False)
        from ssmm_pin.experiments.scenario import load_scenario

        kinds = sorted({r["scenario"] for r in rows})
        for ax, c in zip(axes[0], others):
            for kind, marker in zip(kinds, "os^Dv"):
                path = load_scenario(kind).path.kind
                pts = [
                    (by[s, c]["C_zeta_b"], by[s, "rnmpc"]["C_zeta_b"])
                    for s in seeds
                    if (s, c) in by and (s, "rnmpc") in by and by[s, c]["scenario"] == kind
                ]
                finite = np.array([p for p in pts if np.all(np.isfinite(p))])
                if finite.size:
                    ax.scatter(finite[:, 0], finite[:, 1], s=22, marker=marker, alpha=0.75, label=f"{path} paths")
            lim = [min(ax.get_xlim()[0], ax.get_ylim()[0]), max(ax.get_xlim()[1], ax.get_ylim()[1])]
            ax.plot(lim, lim, "k--", lw=1, label="equal")
            ax.set(xscale="log", yscale="log", xlabel=f"{LABELS.get(c, c)} C_zeta_b", ylabel="R-NMPC C_zeta_b")
            ax.set_title(f"R-NMPC against {LABELS.get(c, c)} (below the line: R-NMPC better)", fontsize=9)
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
