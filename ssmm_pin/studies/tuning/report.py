"""A tune's folder: the gains file, ``history.csv``, the neighbours' table and the figure."""

from __future__ import annotations

import json
from pathlib import Path

from ssmm_pin.files import atomic_folder, mark_output
from ssmm_pin.studies.tuning.evaluator import write_history
from ssmm_pin.studies.tuning.knobs import tunable, tuned_tables, values_of
from ssmm_pin.studies.tuning.result import TuneResult
from ssmm_pin.studies.tuning.search import NEIGHBOUR_STEP


def gains_toml(result: TuneResult) -> str:
    """The tuned gains as a gains file (their tables, e.g. ``[pid]``, or ``[weights.rnmpc]`` and
    ``[adrc]``, and ``[tune]``: how)."""
    import tomli_w

    info = {
        **result.settings,
        "objective_start": result.start_objective,
        "objective_tuned": result.objective,
        "worst_neighbour_change": result.worst_neighbour().change if result.neighbours else 0.0,
    }
    t = result.settings["training"]
    head = (
        f"# {result.controller} gains from `ssmm-pin tune` ({result.settings['date']}) on the {result.settings['world']} "
        f"world{' with the arm ' + t['arm'] if t.get('arm') else ''}: per group, the {result.settings['objective']['base'].split(' of ')[0]} of J = C_track + w C_var over "
        f"{t['n']} random {t['split']} conditions of {t['duration']:g} s (path kinds of {', '.join(t['scenarios'])}).\n"
        "# Use them with `--gains FILE` (run, compare, sweep, reproduce_paper.py).\n"
    )
    return head + tomli_w.dumps({**tuned_tables(result.controller, result.params), "tune": info})


def write_tune_folder(result: TuneResult, out: Path) -> Path:
    """``gains.toml``, ``history.csv`` (and the ``progress.json`` it resumes with),
    ``neighbours.md`` and ``tuning.png`` in ``out`` (written to a temporary folder, then renamed
    into place)."""
    from ssmm_pin.viz.figures import tuning_figure  # matplotlib, only when a figure is written

    settings = {k: v for k, v in result.settings.items() if k not in ("evaluations", "replayed", "date")}
    with atomic_folder(out) as tmp:
        mark_output(tmp, "tune")
        (tmp / "gains.toml").write_text(gains_toml(result))
        write_history(result.rows, [k.name for k in tunable(result.controller)], tmp / "history.csv")
        (tmp / "progress.json").write_text(json.dumps(settings, indent=2, sort_keys=True))
        (tmp / "neighbours.md").write_text(neighbours_markdown(result))
        tuning_figure(result, tmp / "tuning.png")
    return Path(out)


def neighbours_markdown(result: TuneResult) -> str:
    """The tuned gains and their ±20 % check as a Markdown table."""
    knobs = {k.name: k for k in tunable(result.controller)}
    lines = [
        f"# {result.controller}: tuned gains and their ±{NEIGHBOUR_STEP:.0%} neighbours",
        "",
        f"Objective per group ({result.settings['objective']['base'].split(' of ')[0]} of J over "
        f"{result.settings['training']['n']} {result.settings['training']['split']} conditions, "
        f"{result.settings['world']} world): "
        + ", ".join(
            f"{g}: {result.start_objective[g]:.5g} (start) -> {result.objective[g]:.5g} (tuned)"
            for g in result.objective
        ),
        "",
        "| knob | unit | start | tuned | objective change at -20 % | at +20 % |",
        "|---|---|---|---|---|---|",
    ]
    start = dict(zip(knobs, values_of(result.start, knobs.values())))
    tuned = dict(zip(knobs, values_of(result.params, knobs.values())))
    by = {(n.knob, n.factor < 1): n for n in result.neighbours}
    for name, k in knobs.items():
        lo, hi = by.get((name, True)), by.get((name, False))
        lines.append(
            f"| {name} | {k.unit} | {start[name]:.4g} | {tuned[name]:.4g} | {lo.change:+.2%} | {hi.change:+.2%} |"
            if lo and hi
            else f"| {name} | {k.unit} | {start[name]:.4g} | {tuned[name]:.4g} | - | - |"
        )
    lines.append("")
    return "\n".join(lines)
