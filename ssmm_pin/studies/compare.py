"""Experiments the CLI and scripts run: one controller, or all of them side by side.

The controllers are built by :mod:`ssmm_pin.closed_loop.controllers` (``controller_robot`` and
``scenario_controller`` are importable from here too).
"""

from __future__ import annotations

import csv
import json
import shutil
import tempfile
from pathlib import Path

from ssmm_pin.closed_loop.controllers import check_controllers, controller_robot, scenario_controller
from ssmm_pin.closed_loop.controllers import controller_name as controller_name_of
from ssmm_pin.closed_loop.effort import holding_effort
from ssmm_pin.closed_loop.metrics import REPORTED
from ssmm_pin.closed_loop.runner import Result, run
from ssmm_pin.control import CONTROLLERS
from ssmm_pin.files import atomic_folder, mark_output, write_text_atomic
from ssmm_pin.model.urdf import default_urdf_path

__all__ = [
    "PAPER_CLAIMS",
    "compare",
    "controller_robot",
    "improvement",
    "report_markdown",
    "run_one",
    "scenario_controller",
]

#: The paper's reported changes (section 6), in %: (metric, controller, baseline) -> percent.
PAPER_CLAIMS: dict[str, list[tuple[str, str, str, float]]] = {
    "circle-disturbance": [
        ("C_zeta_b", "nmpc", "pid", -40),
        ("C_zeta_b", "rnmpc", "pid", -69),
        ("C_zeta_a", "rnmpc", "nmpc", +19),
        ("C_u_b", "rnmpc", "pid", -72),
        ("C_u_a", "rnmpc", "pid", -40),
    ],
    "lemniscate-disturbance": [
        ("C_zeta_b", "rnmpc", "pid", -89),
        ("C_zeta_b", "rnmpc", "nmpc", -79),
        ("C_zeta_a", "rnmpc", "pid", -14),
        ("C_zeta_a", "rnmpc", "nmpc", -27),
        ("C_u_b", "rnmpc", "pid", -76),
        ("C_u_b", "nmpc", "pid", -58),
    ],
    "circle-mismatch": [
        ("C_zeta_b", "nmpc", "pid", -55),
        ("C_zeta_b", "rnmpc", "pid", -76),
        ("C_u_b", "nmpc", "pid", -60),
        ("C_u_b", "rnmpc", "pid", -24),
        ("C_u_a", "nmpc", "pid", -90),
        ("C_u_a", "rnmpc", "pid", -90),
    ],
    "lemniscate-mismatch": [
        ("C_zeta_b", "pid", "nmpc", -80),
        ("C_zeta_b", "rnmpc", "nmpc", -95),
        ("C_zeta_a", "rnmpc", "pid", -48),
        ("C_zeta_a", "nmpc", "pid", -4),
        ("C_u_b", "nmpc", "pid", -81),
        ("C_u_b", "rnmpc", "pid", -79),
    ],
    "square-mismatch": [],
}


def run_one(
    scenario,
    controller_name: str,
    robot,
    out: Path,
    progress: bool = True,
    figures: bool = True,
    observer=None,
    stop=None,
) -> Result:
    """One run of the controller ``controller_name`` (shipped, installed or ``module:factory``)
    into the folder ``out`` (metrics, time series, scenario, figures); ``observer`` and ``stop`` as
    in :func:`~ssmm_pin.closed_loop.runner.run` (e.g. a live view, a Ctrl-C)."""
    from ssmm_pin.viz.figures import tracking_figure

    work = Path(tempfile.mkdtemp(prefix="ssmm-model-"))
    try:
        model_robot = controller_robot(scenario, robot, work)
        ctrl = scenario_controller(scenario, controller_name, model_robot)
        res = run(scenario, ctrl, robot, progress=progress, observer=observer, stop=stop)
        if scenario.mismatch.enabled:
            res.extra_files.append(model_robot.urdf_path)
        model_path = scenario.model.path()
        if model_path is not None and controller_name in ("nmpc", "rnmpc", "ofnmpc"):  # the model predicted with, kept
            res.extra_files.append(model_path)
            res.metadata["model_file"] = str(model_path.resolve())
            res.metadata["model_values"] = scenario.model.values()
        if robot.urdf_path.resolve() != default_urdf_path().resolve():
            res.extra_files.append(robot.urdf_path)  # e.g. the composed URDF of another arm
        name = controller_name_of(controller_name)
        title = f"{scenario.name}: {name}"
        res.save(
            out,
            also=(lambda tmp: tracking_figure({name: res}, tmp / "tracking.png", title)) if figures else None,
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return res


def improvement(new: float, base: float) -> float:
    """Change of ``new`` against ``base`` in % (negative: lower, i.e. better for a cost)."""
    return 100.0 * (new - base) / base if base else float("nan")


def compare(
    scenario, robot, out: Path, controllers=CONTROLLERS, progress: bool = True, live=None, stop=None
) -> dict[str, Result]:
    """All ``controllers`` (shipped names, installed ones, ``module:factory``; default the
    shipped four) on ``scenario``: run folders (by controller name), metrics.csv, report.md and
    figures in ``out`` (written to a temporary folder beside it, then renamed into place: an
    interrupted comparison leaves no folder, and an earlier comparison there is replaced; a folder
    of other files is refused, :class:`~ssmm_pin.errors.OutputFolderError`); with ``live`` (a
    :class:`~ssmm_pin.viz.meshcat.LiveScene` with one robot per controller), each run is shown
    while it computes; ``stop`` as in :func:`~ssmm_pin.closed_loop.runner.run` (it stops the run
    in hand). Every controller is resolved and its table read before the first run."""
    out = Path(out)
    results = {}
    names = check_controllers(scenario, controllers)  # a bad name or table fails before any run
    scenario.build_reference(robot)  # fail early on an unreachable arm square, before any run
    with atomic_folder(out) as tmp:
        mark_output(tmp, "comparison")
        for spec, name in zip(controllers, names):
            observer = live.observer(name) if live is not None else None
            results[name] = run_one(
                scenario, spec, robot, tmp / name, progress=progress, figures=False, observer=observer, stop=stop
            )
        _comparison_files(scenario, robot, results, tmp)
    return results


def _comparison_files(scenario, robot, results: dict[str, Result], out: Path) -> None:
    """metrics.csv, the figures, scenario.toml, report.md and summary.json of a comparison."""
    from ssmm_pin.viz.figures import metrics_figure, tracking_figure

    keys = list(next(iter(results.values())).metrics)
    tmp = out / ".metrics.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for res in results.values():
            w.writerow(res.metrics)
    tmp.replace(out / "metrics.csv")
    tracking_figure(results, out / "tracking.png", f"{scenario.name} ({scenario.duration:.0f} s)")
    metrics_figure(
        {n: r.metrics for n, r in results.items()},
        out / "indices.png",
        scenario.name,
        PAPER_CLAIMS.get(scenario.name, ()),
    )
    (out / "scenario.toml").write_text(scenario.to_toml())
    first = next(iter(results.values()))
    holding = holding_effort(robot, scenario, first["t"])
    report = report_markdown(scenario, {n: r.metrics for n, r in results.items()}, holding)
    write_text_atomic(out / "report.md", report)
    summary = {**{n: r.metrics for n, r in results.items()}, "holding_effort": holding}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))


def report_markdown(scenario, metrics: dict[str, dict], holding: dict[str, float] | None = None) -> str:
    """The improvement table of one test, ours next to the paper's; with ``holding``
    (:func:`~ssmm_pin.closed_loop.effort.holding_effort`), the share of each controller's C_u
    that only holds the reference against the ground, friction and gravity."""
    lines = [f"# {scenario.name} ({scenario.duration:.0f} s)", "", scenario.description, ""]
    lines += ["| metric | " + " | ".join(metrics) + " |", "|---|" + "---|" * len(metrics)]
    for key in REPORTED:
        lines.append(f"| {key} | " + " | ".join(f"{m[key]:.4g}" for m in metrics.values()) + " |")
    if holding:
        for key in ("C_u_b", "C_u_a"):
            lines.append(
                f"| {key} holding the reference (any controller) | "
                + " | ".join(
                    f"{holding[key]:.4g} ({100 * holding[key] / m[key]:.0f} %)" if m[key] else f"{holding[key]:.4g}"
                    for m in metrics.values()
                )
                + " |"
            )
    claims = PAPER_CLAIMS.get(scenario.name, [])
    if claims:
        lines += ["", "| change | paper | ours |", "|---|---|---|"]
        for key, ctrl, base, paper in claims:
            if ctrl in metrics and base in metrics:
                ours = improvement(metrics[ctrl][key], metrics[base][key])
                lines.append(f"| {key}: {ctrl} vs {base} | {paper:+.0f} % | {ours:+.0f} % |")
    lines.append("")
    return "\n".join(lines)
