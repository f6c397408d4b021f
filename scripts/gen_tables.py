"""Write every results table of the README and the manual from the results files.

A table lives between ``<!-- table:NAME -->`` and ``<!-- /table -->`` in any page (README.md,
docs/**/*.md); the same NAME may stand in several pages and is written alike in each. The tables
(:data:`TABLES`) read:

- ``docs/results/verdict-*.json``: the held-out verdict of each world
  (``scripts/generalization.py --results``), every controller row a file has;
- ``docs/results/paper-*.json``: the paper's five tests (``scripts/reproduce_paper.py
  --results``), beside the paper's own percentages
  (:data:`~ssmm_pin.studies.compare.PAPER_CLAIMS`);
- the ``[tune_*]`` records of the shipped gains files (``ssmm_pin/scenarios/gains/tuned-*.toml``,
  written by ``scripts/ship_gains.py``);
- ``docs/results/bench-peers.json``: our NMPC against Crocoddyl's and mim-solvers' solvers
  (``scripts/bench_peers.py --results``): its tables, its model checks and the sentences of
  ``docs/peers.md``'s "Reading it", computed from the rows.
- ``docs/results/bench-*.json``: the benchmarks (``scripts/bench_*.py --results``);
- the shipped model files (``ssmm_pin/scenarios/models/*.toml``, written by ``ssmm-pin identify``:
  the fit's values and held-out errors) and ``docs/results/models-*.json``: the paper's tests
  with the identified model (``scripts/compare_models.py --results``), beside the PID and nominal
  NMPC runs of ``paper-table2-*.json`` they are checked to share.
- ``docs/results/passivity-*.json``: the passivity study (``scripts/passivity_study.py
  finding|sweep|rnmpc|variants --results``), the tables and sentences of ``docs/passivity.md``.

No controller list is fixed here beyond the order and the names of :data:`LABELS`: a results file
with more rows gives a table with more rows, and the verdict's sentences (which controller tracks
best, on how many conditions) are computed from the rows.

    python scripts/gen_tables.py          # rewrite the pages
    python scripts/gen_tables.py --check  # exit 1 if a page is out of date or a figure has no source

``--check`` also applies the figure rule of :func:`unsourced_figures` to the user pages
(:data:`USER_PAGES`); ``tests/test_tables.py`` runs both checks.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
import tomllib
from collections.abc import Callable
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
GAINS = ROOT / "ssmm_pin" / "scenarios" / "gains"
REGION = re.compile(r"(<!-- table:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /table -->)", re.DOTALL)

#: Controllers' names in the tables, in this order; a controller not listed keeps its own name, after them.
LABELS = {
    "pid": "PID",
    "nmpc": "NMPC",
    "rnmpc": "R-NMPC",
    "ofnmpc": "offset-free NMPC",
    "adrc": "ADRC (in R-NMPC)",
    "offset_free": "offset-free observer (in the offset-free NMPC)",
}
WORLDS = {"pinocchio": "our plant", "mujoco": "MuJoCo"}
MPCS = ("nmpc", "rnmpc", "ofnmpc")
#: The results files of the paper's tests that the verdict's percentages come from, per world.
CLAIMS_FROM = "paper-tuned-{world}.json"


def label(name: str) -> str:
    return LABELS.get(name, name)


def world_label(world: str) -> str:
    """A world's name in the tables; a world not in :data:`WORLDS` keeps its own."""
    return WORLDS.get(world, world)


def _order_key(name: str) -> tuple[int, str]:
    """Where a controller sorts: by :data:`LABELS`' order, the others after them by name."""
    rank = list(LABELS)
    return (rank.index(name) if name in rank else len(rank), name)


def order(names) -> list[str]:
    """``names`` in :data:`LABELS`' order, the others after them by name."""
    return sorted(names, key=_order_key)


def _world_key(world: str) -> int:
    """Where a world sorts: by :data:`WORLDS`' order, the others after them."""
    rank = list(WORLDS)
    return rank.index(world) if world in rank else len(rank)


def fmt(x, digits: int = 3) -> str:
    """A figure to ``digits`` significant digits, without an exponent; "-" for none."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) >= 10 ** (digits - 1):
        return f"{x:.0f}"
    return f"{x:#.{digits}g}".rstrip(".")


def percent(x: float, spec: str = ".0f") -> str:
    """The share ``x`` in percent, formatted by ``spec`` ("25 %")."""
    return f"{100 * x:{spec}} %"


def _span(values, digits: int = 2, unit: str = "") -> str:
    """The range of ``values`` as "a–b" (one figure when they format alike), with ``unit``."""
    lo, hi = fmt(min(values), digits), fmt(max(values), digits)
    return (lo if lo == hi else f"{lo}–{hi}") + unit


def _and(items: list[str]) -> str:
    """``items`` as a list in words: "a, b and c"."""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def load(name: str) -> dict:
    """The results file ``docs/results/<name>``.

    Raises:
        SystemExit: there is no such file (a page holds a table of it).
    """
    path = RESULTS / name
    if not path.is_file():
        raise SystemExit(
            f"docs/results/{name}: no such results file; the script that measures it writes it with --results"
        )
    return json.loads(path.read_text())


def with_data(lines: list[str], data: str, note: str | None = None) -> str:
    """A table's ``lines``, then its ``note`` (if any) and ``data``, where its figures come from."""
    return "\n".join([*lines, "", *([note, ""] if note is not None else []), data])


def with_sources(lines: list[str], files: list[str], note: str | None = None) -> str:
    """A table's ``lines``, then its ``note`` (if any) and the :func:`source_line` of ``files``."""
    return with_data(lines, source_line(files), note)


def source_line(files: list[str]) -> str:
    """Where a table's figures come from: each file with its command, commit, date and machine
    (and its note, when it has one)."""
    parts = []
    for name in files:
        d = load(name)
        date = str(d.get("date", "?"))[:10]
        machine = d.get("machine")
        where = f"{machine['cpus']} × {machine['cpu']}" if isinstance(machine, dict) else "machine not recorded"
        note = f"; {d['note']}" if d.get("note") else ""
        parts.append(
            f"- `docs/results/{name}`: `{d.get('command', '?')}` (commit {d.get('commit', '?')}, {date}, {where}{note})"
        )
    return _data_list(parts)


def _data_list(items: list[str]) -> str:
    """The "Data:" paragraph of a table: its sources' ``items``, one a line."""
    return "\n".join(["Data:", "", *items])


# ----------------------------------------------------------------------------------------------
# the held-out verdict


def _override(overrides, key: str, default: str | None = None) -> str | None:
    """The value that the first ``key=value`` of ``overrides`` sets, else ``default``."""
    return next((o.split("=", 1)[1] for o in overrides if o.startswith(f"{key}=")), default)


def _world_of(overrides) -> str:
    return str(_override(overrides, "plant.engine", "pinocchio"))


def _model_of(overrides) -> str:
    return "identified" if _override(overrides, "model.file") is not None else "nominal"


def weights_of(data: dict, controller: str) -> str:
    """Whose weights an MPC of a verdict file ran on: "tuned" (a gains file's) or "Table 2", as
    the file's ``weights`` record says (``scripts/generalization.py --results`` writes it)."""
    if controller not in MPCS:
        return "tuned"
    recorded = data.get("weights", {}).get(controller)
    if recorded is not None:
        # "gains file paper (...)" is Table 2's, as --gains paper gives them; another file's are tuned
        return (
            "tuned" if recorded.startswith("gains file") and not recorded.startswith("gains file paper ") else "Table 2"
        )
    return "Table 2" if "paper" in data["spec"].get("gains", []) else "not recorded"


def verdict_rows() -> list[dict]:
    """Every controller row of every verdict file, by world: its label, the file, its summary
    and its wins against the file's reference. A reference row that another file of the same
    world already has (the same runs, copied) is given once. Each row says whether its file ran
    the world's conditions (those of ``verdict-<world>.json``, else of the world's first file):
    only those rows are compared in the verdict; another file's rows say their conditions."""
    rows: list[dict] = []
    seen: list[tuple[str, str, dict]] = []
    files = [(p, load(p.name)) for p in sorted(RESULTS.glob("verdict-*.json"))]
    main: dict[str, tuple] = {}
    for _path, data in sorted(
        files, key=lambda f: not f[0].name.startswith(f"verdict-{_world_of(f[1]['spec']['overrides'])}.")
    ):
        main.setdefault(_world_of(data["spec"]["overrides"]), _conditions(data["spec"]))
    for path, data in files:
        spec, summary = data["spec"], data["summary"]
        world, model = _world_of(spec["overrides"]), _model_of(spec["overrides"])
        same = _conditions(spec) == main[world]
        other = (
            "" if same else f", other conditions: {spec['n']} × {spec['duration']:g} s from seed {spec.get('start', 0)}"
        )
        ref = summary.get("reference", "pid")
        for c in order(summary["controllers"]):
            s = summary["controllers"][c]
            if (world, c, s) in seen:
                continue
            seen.append((world, c, s))
            weights = weights_of(data, c)
            what = (
                "tuned gains"
                if c not in MPCS
                else f"{weights} weights"
                if weights != "Table 2"
                else "Table 2's weights"
            )
            rows.append(
                {
                    "world": world,
                    "controller": c,
                    "label": f"{label(c)} ({what}, {model} model{other})"
                    if c in MPCS
                    else f"{label(c)} ({what}{other})",
                    "compared": same,
                    "file": path.name,
                    "summary": s,
                    "reference": ref,
                    "wins": summary.get(f"{c}_beats_{ref}"),
                    "conditions": summary["conditions"],
                }
            )
    return sorted(rows, key=lambda r: (_world_key(r["world"]), _order_key(r["controller"]), r["label"]))


def _conditions(spec: dict) -> tuple:
    """What makes two verdict files' runs the same conditions: their number, first seed, length
    and path kinds."""
    return spec["n"], spec.get("start", 0), spec["duration"], tuple(spec["scenarios"])


def _best(rows: list[dict], key: str) -> dict:
    ok = [r for r in rows if r["compared"] and math.isfinite(r["summary"][key])]
    return min(ok, key=lambda r: r["summary"][key])


def _verdict_worlds(rows: list[dict]) -> list[tuple[str, list[dict], dict, dict]]:
    """Per world of the verdict's ``rows``: (world, its rows, the row of the lowest median C_zeta_b,
    the row of the lowest worst case), among the rows compared."""
    out = []
    for world in dict.fromkeys(r["world"] for r in rows):
        mine = [r for r in rows if r["world"] == world]
        out.append((world, mine, _best(mine, "median_C_zeta_b"), _best(mine, "worst_C_zeta_b")))
    return out


def verdict_table() -> str:
    rows = verdict_rows()
    head = (
        "| world | controller | C_zeta_b median / worst | C_zeta_a median / worst | mean abs input change per step, "
        "tau_b [N m] / F_b [N] (median) | failed solves (runs) | runs not finished | step median [ms] | "
        "C_zeta_b below the reference's |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for world, mine, best, safest in _verdict_worlds(rows):
        for r in mine:
            s, w = r["summary"], r["wins"]
            med, worst = fmt(s["median_C_zeta_b"]), fmt(s["worst_C_zeta_b"])
            med = f"**{med}**" if r is best else med
            worst = f"**{worst}**" if r is safest else worst
            name = f"**{r['label']}**" if r is best else r["label"]
            step = fmt(s["median_step_ms"]) if s["median_step_ms"] else "-"
            wins = f"{w['wins']} of {w['of']} ({label(r['reference'])})" if w else "-"
            lines.append(
                f"| {world_label(world)} | {name} | {med} / {worst} | {fmt(s['median_C_zeta_a'])} / "
                f"{fmt(s['worst_C_zeta_a'])} | {fmt(s['median_du_tau_b'])} / {fmt(s['median_du_F_b'])} | "
                f"{s['solver_failures']:g} ({s['runs_with_failed_solves']}) | {s['not_finished']} | {step} | {wins} |"
            )
    files = sorted(dict.fromkeys(r["file"] for r in rows))
    return with_sources(lines, files)


def verdict_lines() -> str:
    """Per world, the controller with the lowest median C_zeta_b on the held-out conditions, and
    the one with the lowest worst case when another."""
    rows = verdict_rows()
    out = []
    for world, _, best, safest in _verdict_worlds(rows):
        s, w = best["summary"], best["wins"]
        vs = f", below the {label(best['reference'])}'s on {w['wins']} of {w['of']} conditions" if w else ""
        line = (
            f"- **{_capital(world_label(world))}**: the {best['label']} tracks the base best on "
            f"{best['conditions']} held-out conditions (median C_zeta_b {fmt(s['median_C_zeta_b'])}{vs}"
        )
        if safest is not best:
            line += f"; the smallest worst case: {safest['label']}, {fmt(safest['summary']['worst_C_zeta_b'])}"
        out.append(line + ").")
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------
# the paper's tests


#: The same tests with ``--gains paper``: the MPCs on Table 2's weights (the "paper weights" block).
TABLE2_FROM = "paper-table2-{world}.json"


def paper_files(pattern: str = CLAIMS_FROM) -> dict[str, dict]:
    """The results files of the paper's tests by world, as ``pattern`` (default
    :data:`CLAIMS_FROM`) names them."""
    out = {}
    for world in WORLDS:
        name = pattern.format(world=world)
        if (RESULTS / name).is_file():
            out[world] = load(name)
    return out


def _no_results(pattern: str) -> SystemExit:
    """The error of a table whose results files (``pattern``, per world) none exists of."""
    return SystemExit(f"gen_tables: no results file {pattern.format(world='<world>')} in {RESULTS}")


def change(metrics: dict, metric: str, controller: str, baseline: str) -> float:
    """``controller``'s change of ``metric`` against ``baseline`` [%]."""
    a, b = metrics[controller][metric], metrics[baseline][metric]
    return 100 * (a - b) / b


def reproduced(paper: float, ours: float) -> str:
    """ "yes": the same sign and at least half the paper's size; "in part": the same sign,
    smaller; "no": the other sign."""
    if paper * ours <= 0:
        return "no"
    return "yes" if abs(ours) >= abs(paper) / 2 else "in part"


def claims_table() -> str:
    """The paper's percentages for the R-NMPC beside ours, on Table 2's weights (the paper's
    setting) and on the shipped tuned gains, per world, each with its "reproduced?"."""
    from ssmm_pin.paper import PAPER_CLAIMS

    found = [
        (name, pattern, paper_files(pattern)) for name, pattern in (("Table 2", TABLE2_FROM), ("tuned", CLAIMS_FROM))
    ]
    patterns = {name: pattern for name, pattern, files in found if files}
    sets = [(name, files) for name, _, files in found if files]
    if not sets:
        raise _no_results(CLAIMS_FROM)
    cols = [(name, files, w) for name, files in sets for w in files]
    head = (
        "| test | metric | R-NMPC against | the paper | "
        + " | ".join(f"{name}, {WORLDS[w]}" for name, _, w in cols)
        + " | "
        + " | ".join(f"reproduced? {name} ({' / '.join(WORLDS[w] for w in files)})" for name, files in sets)
        + " |"
    )
    lines = [head, "|---|---|---|---|" + "---|" * (len(cols) + len(sets))]
    for test, claims in PAPER_CLAIMS.items():
        for metric, controller, baseline, paper in claims:
            if controller != "rnmpc":
                continue
            ours = {
                (name, w): change(files[w]["tests"][test]["metrics"], metric, controller, baseline)
                for name, files, w in cols
            }
            cells = " | ".join(f"{ours[name, w]:+.0f} %" for name, _, w in cols)
            verdicts = " | ".join(" / ".join(reproduced(paper, ours[name, w]) for w in files) for name, files in sets)
            lines.append(f"| {test} | {metric} | {label(baseline)} | {paper:+.0f} % | {cells} | {verdicts} |")
    names = [patterns[name].format(world=w) for name, files in sets for w in files]
    what = "; ".join(f"{name}, {WORLDS[w]}: {_world_words(files[w])}" for name, files, w in cols)
    return with_sources(
        lines,
        names,
        f'Ours: the paper\'s tests at full length ({what}). "reproduced?": yes, the same '
        "sign and at least half the paper's size; in part, the same sign, smaller; no, the other sign.",
    )


def _world_words(data: dict) -> str:
    world = data["world"]
    gains = "Table 2's weights" if "paper" in world.get("gains", []) else "the shipped gains"
    return f"{gains}, the {_model_of(world.get('overrides', []))} model"


def paper_tests_table(pattern: str = CLAIMS_FROM) -> str:
    """C_zeta_b of every controller in each of the paper's tests, per world; the solver failures
    (the files ``pattern`` names: the shipped tuned gains, or Table 2's weights)."""
    files = paper_files(pattern)
    if not files:
        raise _no_results(pattern)
    lines = []
    worlds = list(files)
    names = {w: _paper_controllers(files[w]) for w in worlds}
    cols = [f"{WORLDS[w]}: {' / '.join(label(c) for c in names[w])}" for w in worlds]
    lines += ["| test | " + " | ".join(cols) + " | failed solves |", "|---|" + "---|" * len(worlds) + "---|"]
    for test in next(iter(files.values()))["tests"]:
        cells, fails = [], []
        for w in worlds:
            m = files[w]["tests"][test]["metrics"]
            cells.append(" / ".join(fmt(m[c]["C_zeta_b"]) for c in names[w]))
            fails += [
                f"{WORLDS[w]} {label(c)} {m[c]['solver_failures']:g}" for c in names[w] if m[c]["solver_failures"]
            ]
        lines.append(f"| {test} | " + " | ".join(cells) + f" | {', '.join(fails) or '0'} |")
    what = "; ".join(f"{WORLDS[w]}: {_world_words(files[w])}" for w in worlds)
    return with_sources(
        lines, [pattern.format(world=w) for w in worlds], f"C_zeta_b, the base's tracking error ({what})."
    )


def _paper_controllers(data: dict) -> list[str]:
    """The controllers of a paper-tests file (those of its first test), in :func:`order`."""
    return order(next(iter(data["tests"].values()))["metrics"])


def holding_table() -> str:
    """Per test and world, the share of each controller's C_u_b and C_u_a that only holds the
    reference (:func:`~ssmm_pin.closed_loop.effort.holding_effort`)."""
    files = paper_files()
    worlds = list(files)
    names = {w: _paper_controllers(files[w]) for w in worlds}
    cols = [
        f"{WORLDS[w]}, {key}: {' / '.join(label(c) for c in names[w])}" for w in worlds for key in ("C_u_b", "C_u_a")
    ]
    lines = ["| test | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for test in next(iter(files.values()))["tests"]:
        cells = []
        for w in worlds:
            t = files[w]["tests"][test]
            for key in ("C_u_b", "C_u_a"):
                cells.append(" / ".join(percent(t["holding"][key] / t["metrics"][c][key]) for c in names[w]))
        lines.append(f"| {test} | " + " | ".join(cells) + " |")
    return with_sources(lines, [CLAIMS_FROM.format(world=w) for w in worlds])


# ----------------------------------------------------------------------------------------------
# the tunes


def tune_records() -> list[tuple[str, str, dict]]:
    """(world, gains file, record) of every ``[tune_*]`` table of the shipped gains files."""
    out = []
    for path in sorted(GAINS.glob("tuned-*.toml")):
        data = tomllib.loads(path.read_text())
        for key, record in data.items():
            if key.startswith("tune_"):
                out.append((record["world"], path.name, record))
    return sorted(out, key=lambda t: (_world_key(t[0]), _order_key(t[2]["controller"])))


def _flat(table: dict, prefix: str = "") -> dict[str, object]:
    """A gains table's values by dotted key (``weights.ofnmpc.q_pos``), the records left out."""
    out: dict[str, object] = {}
    for key, value in table.items():
        if key.startswith("tune_"):
            continue
        if isinstance(value, dict):
            out |= _flat(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def _values(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return fmt(value) if isinstance(value, (int, float)) else str(value)


def shipped_gains_table() -> str:
    """Every value of the shipped gains files, per world, beside the hand-placed ones."""
    files = {w: GAINS / f"tuned-{w}.toml" for w in WORLDS if (GAINS / f"tuned-{w}.toml").is_file()}
    values = {w: _flat(tomllib.loads(p.read_text())) for w, p in files.items()}
    hand = _flat(tomllib.loads((GAINS / "hand-tuned.toml").read_text()))
    keys = list(dict.fromkeys(k for v in values.values() for k in v))
    lines = [
        "| key | " + " | ".join(WORLDS[w] for w in files) + " | hand-placed (`hand-tuned`) |",
        "|---|" + "---|" * (len(files) + 1),
    ]
    for key in keys:
        cells = [
            _values(values[w][key]) if key in values[w] else "Table 2's" if key.startswith("weights.") else "-"
            for w in files
        ]
        default = _values(hand[key]) if key in hand else "Table 2's" if key.startswith("weights.") else "-"
        lines.append(f"| `{key}` | " + " | ".join(cells) + f" | {default} |")
    names = ", ".join(f"`ssmm_pin/scenarios/gains/{p.name}`" for p in files.values())
    return with_data(lines, f"Data: {names} (units: {{doc}}`/reference/scenario-keys`).")


def arm_change(start: dict, tuned: dict) -> str:
    """The arm group's objective, start -> tuned; a tune of base knobs only has none ("-")."""
    if "arm" not in start or "arm" not in tuned:
        return "-"
    return f"{fmt(start['arm'], 4)} → {fmt(tuned['arm'], 4)}"


def tuning_table() -> str:
    lines = [
        "| world | controller | training set | evaluations (budget) | objective, base (start → tuned) | arm | "
        "worst ±20 % neighbour | date |",
        "|---|---|---|---|---|---|---|---|",
    ]
    records = tune_records()
    for world, _, r in records:
        t = r["training"]
        model = _override(t["overrides"], "model.file")
        name = label(r["controller"]) + (f", with `{Path(model).stem}` identified model" if model else "")
        s, e = r["objective_start"], r["objective_tuned"]
        lines.append(
            f"| {world_label(world)} | {name} | {t['n']} × {t['duration']:g} s | {r['evaluations']} ({r['budget']}) "
            f"| {fmt(s['base'])} → {fmt(e['base'])} | {arm_change(s, e)} "
            f"| {percent(r['worst_neighbour_change'], '+.1f')} | {r['date']} |"
        )
    files = sorted({f for _, f, _ in records})
    return with_data(
        lines, "Data: the `[tune_*]` records of " + ", ".join(f"`ssmm_pin/scenarios/gains/{f}`" for f in files) + "."
    )


def tuning_commands() -> str:
    """The ``ssmm-pin tune`` command of each shipped record: its training set, search settings and
    start gains (the record's overrides, as ``--set``)."""
    import shlex

    lines = ["```bash"]
    for world, _, r in tune_records():
        t = r["training"]
        sets = [o for o in t["overrides"] if not o.startswith("plant.engine=")]
        starts = [s for s in r.get("start", []) if s.split("=", 1)[0] not in {o.split("=", 1)[0] for o in sets}]
        parts = ["ssmm-pin", "tune", "--controller", r["controller"]]
        if world != "pinocchio":
            parts += ["--set", f"plant.engine={world}"]
        for o in [*sets, *starts]:
            parts += ["--set", o]
        parts += ["--conditions", str(t["n"]), "--duration", f"{t['duration']:g}", "--budget", str(r["budget"])]
        parts += ["--n-init", str(r["n_init"]), "--seed", str(r["seed"]), "--workers", "2"]
        parts += ["--out", f"runs/tune-{r['controller']}-{world}"]
        lines.append(shlex.join(parts))
    lines.append("```")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# the benchmarks


def _load_average(data: dict) -> float | None:
    """The 1-minute load average that a results file's machine record holds (None: not recorded)."""
    return data["machine"]["load"][0] if isinstance(data.get("machine"), dict) else None


def bench_dynamics_table() -> str:
    d = load("bench-dynamics.json")
    lines = [
        "| algorithm | Pinocchio | CasADi VM | generated C | VM batched | C batched | C batched / Pinocchio |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in d["rows"]:
        cells = [r["pinocchio"], r["casadi_vm"], r["casadi_c"], r["vm_batched"], r["c_batched"]]
        lines.append(
            f"| {r['algorithm']} | "
            + " | ".join(fmt(c) for c in cells)
            + f" | {fmt(r['c_batched'] / r['pinocchio'])} |"
        )
    return with_sources(
        lines, ["bench-dynamics.json"], f"µs per evaluation; batched: {d['batch']} evaluations in one call."
    )


def bench_plant_table() -> str:
    d = load("bench-plant.json")
    lines = ["| world | × real time | ms per simulated s | against ours (compiled) |", "|---|---|---|---|"]
    for r in d["rows"]:
        lines.append(
            f"| {r['world']} | {fmt(r['realtime_factor'])} | {fmt(r['ms_per_simulated_s'])} | {fmt(r['vs_ours_compiled'])} |"
        )
    return with_sources(
        lines, ["bench-plant.json"], f"Best of {d['repeats']} runs of {d['seconds']:g} simulated s each."
    )


def bench_arms_table() -> str:
    """A new arm's cold start (first closed-loop step and full speed, from a new process on an
    empty cache) and its steps once compiled, per arm (``scripts/bench_arms.py``)."""
    d = load("bench-arms.json")
    lines = [
        "| arm | DoF | first step [s] | full speed [s] | compilers' CPU [s] | step median / p95 [ms] | page [MB] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in d["rows"]:
        c = d.get("cold", {}).get(r["arm"], {})
        cold = (
            f"{fmt(c['first_step_s'])} | {fmt(c['full_speed_s'])} | {fmt(c['compilers_cpu_s'])}" if c else "- | - | -"
        )
        lines.append(
            f"| {r['arm']} | {r['dof']} | {cold} | {fmt(r['solve_time_ms_median'])} / "
            f"{fmt(r['solve_time_ms_p95'])} | {fmt(r['page_MB'])} |"
        )
    load_avg = _load_average(d)
    on = f"{d['machine']['cpus']} cores, load {fmt(load_avg)}" if load_avg is not None else "load not recorded"
    return with_sources(
        lines,
        ["bench-arms.json"],
        f"The NMPC, {d['duration']:g} s of the disturbed circle per arm ({on}); the cold start's "
        "first step runs on the interpreted functions while the library builds in the background.",
    )


def bench_tails_table() -> str:
    """Each MPC's step times on each arm, both clocks: median, p95 and p95 / median
    (``scripts/bench_tails.py``)."""
    d = load("bench-tails.json")
    lines = [
        "| arm | controller | wall median / p95 / max [ms] | wall p95 / median | CPU median / p95 [ms] | "
        "CPU p95 / median | steps with a second RTI iteration |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in d["rows"]:
        lines.append(
            f"| {r['arm']} | {label(r['controller'])} | {fmt(r['wall_median_ms'])} / {fmt(r['wall_p95_ms'])} / "
            f"{fmt(r['wall_max_ms'])} | {fmt(r['wall_p95_over_median'])} | {fmt(r['cpu_median_ms'])} / "
            f"{fmt(r['cpu_p95_ms'])} | {fmt(r['cpu_p95_over_median'])} | {percent(r['two_iteration_share'])} |"
        )
    return with_sources(
        lines,
        ["bench-tails.json"],
        f"One closed loop each, {d['duration']:g} s of {d['scenario']}, the world's shipped weights; "
        "wall: the step's solve time, CPU: its thread's CPU time.",
    )


def check_arms_table() -> str:
    """Every mountable arm with each controller: step median / p95, failed solves of the steps,
    the base's and the arm's RMS errors, and the run's status when it failed."""
    d = load("check-arms.json")
    rows = d["rows"]
    controllers = order(dict.fromkeys(r["controller"] for r in rows))
    names = " / ".join(label(c) for c in controllers)
    lines = [
        f"| arm | DoF | step median / p95 [ms], {names} | failed solves (of the steps) | RMS base [m] | RMS arm [rad] | status |",
        "|---|---|---|---|---|---|---|",
    ]
    for arm in dict.fromkeys(r["arm"] for r in rows):
        mine = {r["controller"]: r for r in rows if r["arm"] == arm}
        got = [mine[c] for c in controllers if c in mine]
        centre = next(
            (r["arm square centre [m]"] for r in got if r["arm square centre [m]"] not in ("shipped", "-")), None
        )
        name = f"{arm} (square at {centre})" if centre else arm

        def cells(key: str, digits: int = 3, rs=got) -> str:
            return " / ".join(fmt(r[key], digits) if isinstance(r[key], float) else str(r[key]) for r in rs)

        steps = " / ".join(
            f"{fmt(r['median [ms]'])} / {fmt(r['p95 [ms]'])}" if isinstance(r["median [ms]"], float) else "-"
            for r in got
        )
        fails = " / ".join(
            f"{r['failures']:g} of {r['steps']:g}" if isinstance(r["failures"], float) else "-" for r in got
        )
        status = " / ".join("ok" if r["status"] == "ok" else str(r["status"]).split(":")[0] for r in got)
        lines.append(
            f"| {name} | {int(dof) if isinstance(dof := got[0]['DoF'], float) else dof} | {steps} | {fails} | {cells('RMS base [m]')} | {cells('RMS arm [rad]')} | {status} |"
        )
    return with_sources(lines, ["check-arms.json"], f"{d['duration']:g} s of circle-disturbance per run.")


# ----------------------------------------------------------------------------------------------
# docs/peers.md: our default NMPC against Crocoddyl's and mim-solvers' solvers


PEERS_FROM = "bench-peers.json"
#: Our controllers in the peers' bench (``scripts/bench_peers.py``'s OURS): the reference row, and
#: the same without its passivity constraint.
PEERS_OURS, PEERS_NOPASS = "ours", "ours-nopass"
#: Tracking counts as alike when a peer's C_zeta_b is within this share of ours.
PEERS_ALIKE = 0.10
#: Two of our loops count as the same trajectory when C_zeta_b and du agree to this relative share.
PEERS_SAME = 1e-6


def _robot_label(robot: str) -> str:
    return "3R" if robot == "3r" else robot


def _on_3r(rows: list[dict]) -> bool:
    """Whether a case's ``rows`` are on the paper's 3R arm (else on another arm)."""
    return rows[0]["robot"] == "3r"


def peers_cases(data: dict) -> dict[str, list[dict]]:
    """The rows of ``bench-peers.json`` by case (in the run's order), each row with its ratios to
    our default's: ``time_ratio`` (CPU median), ``czb_ratio``."""
    cases: dict[str, list[dict]] = {}
    for r in data["rows"]:
        cases.setdefault(r["case"], []).append(dict(r))
    for rows in cases.values():
        base = _solver(rows, PEERS_OURS)
        for r in rows:
            r["time_ratio"], r["czb_ratio"] = r["median"] / base["median"], r["czb"] / base["czb"]
    return cases


def _solver(rows: list[dict], name: str) -> dict | None:
    """The row of the solver ``name`` among a case's ``rows`` (None: it did not run)."""
    return next((r for r in rows if r["solver"] == name), None)


def _is_peer(row: dict) -> bool:
    return row["solver"] not in (PEERS_OURS, PEERS_NOPASS)


def peers_rows_lines(cases: dict[str, list[dict]]) -> list[str]:
    """The table of every solver of ``cases`` (:func:`peers_cases`): the step's CPU and wall
    times, linearizations, C_zeta_b and the input variation, with the ratios to ours
    (``docs/peers.md``'s tables and ``scripts/bench_peers.py``'s report)."""
    lines = [
        "| case | solver | CPU median [ms] | CPU p95 [ms] | median / ours | outside Python [ms] | wall median [ms] | "
        "failures | lin. | C_zeta_b | / ours | du tau_b [N m] | du F_b [N] | du arm [N m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for rows in cases.values():
        for r in rows:
            du = r["du"]
            lines.append(
                f"| {_robot_label(r['robot'])} {r['scenario']} | `{r['solver']}` | {fmt(r['median'])} | {fmt(r['p95'])} | "
                f"{fmt(r['time_ratio'])} | {fmt(r['alone']) if r['alone'] is not None else ''} | {fmt(r['wall'])} | "
                f"{r['fail']} | {fmt(r['iters'])} | {fmt(r['czb'])} | {fmt(r['czb_ratio'])} | {fmt(du[0])} | "
                f"{fmt(du[1])} | {fmt(du[2])} |"
            )
    return lines


def peers_lengths(rows: list[dict]) -> str:
    """How long the cases of ``rows`` ran: "30 s (600 control steps)", "or" between lengths."""
    length = {(r["duration"], r["steps"]) for r in rows}
    return " or ".join(f"{dur:g} s ({steps} control steps)" for dur, steps in sorted(length))


def peers_table(arms: bool) -> str:
    """Every solver of the 3R's cases (``arms`` False) or of the arms' cases (:func:`peers_rows_lines`)."""
    d = load(PEERS_FROM)
    mine = {c: rows for c, rows in peers_cases(d).items() if _on_3r(rows) != arms}
    lines = peers_rows_lines(mine)
    runs = peers_lengths([r for rows in mine.values() for r in rows])
    only = sorted(
        {r["solver"] for rows in peers_cases(d).values() for r in rows}
        - {r["solver"] for rows in mine.values() for r in rows}
    )
    note = f"Each case ran {runs}, every solver interleaved in one process"
    if only:
        note += f" (not run here: {', '.join(f'`{s}`' for s in only)})"
    return with_sources(lines, [PEERS_FROM], note + ". " + _peers_columns())


def _peers_columns() -> str:
    return (
        'CPU times per control step. "outside Python": the peer\'s CPU time outside the Python bodies of its '
        "callbacks (Crocoddyl's and Pinocchio's C++ and the callbacks' dispatch). \"lin.\": linearizations per "
        "step (RTI or SQP iterations). du: the mean input change per step; arm: the arm's worst joint."
    )


def peers_floor_lines(floors: dict[str, dict]) -> list[str]:
    """Per robot, the floor of our step (its parts, at a plan of the run), our step in the loop and
    hot, and Crocoddyl's all-C++ floor, with their ratios (``floors``: ``bench-peers.json``'s;
    ``docs/peers.md``'s table and ``scripts/bench_peers.py``'s report)."""
    lines = [
        "| robot | stage functions (N x `nmpc_dyn`) | condensing (2 kernels) | QP (predicted active set) | floor | "
        "ProxQP on the same QP | QP data (all of it) | our step in the loop | loop / floor | "
        "our step hot (starts with 2+ RTI iterations) | hot / floor | Crocoddyl, all C++: one linearization | "
        "one FDDP iteration | FDDP iteration / our step in the loop | / our step hot |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for robot, f in floors.items():
        c, hot = f["crocoddyl"], f["hot"]
        lines.append(
            f"| {_robot_label(robot)} | {fmt(f['stages'])} | {fmt(f['condensing'])} | {fmt(f['qp'])} | "
            f"{fmt(f['floor'])} | {fmt(f['proxqp'])} | {fmt(f['qp_data'])} | {fmt(f['step'])} | "
            f"{fmt(f['step'] / f['floor'])} | {fmt(hot['step'])} ({percent(hot['multi_share'])}) | "
            f"{fmt(hot['step'] / f['floor'])} | {fmt(c['linearization'])} | {fmt(c['fddp_iteration'])} | "
            f"{fmt(c['fddp_iteration'] / f['step'])} | {fmt(c['fddp_iteration'] / hot['step'])} |"
        )
    return lines


def peers_floor_table() -> str:
    """The floors of ``bench-peers.json`` (:func:`peers_floor_lines`) with what they are."""
    d = load(PEERS_FROM)
    spec = d["spec"]
    return with_sources(
        peers_floor_lines(d["floors"]),
        [PEERS_FROM],
        f"CPU time [ms]. The parts: medians of {spec['floor_repeats']} calls at the plan "
        f"{spec['floor_offset']} steps before the end of each robot's first case. Our step hot: the whole step "
        f"re-planned {spec['hot_repeats']} times from each of up to {spec['hot_steps']} starts of that closed loop, "
        "the median over the starts. In the loop: our default's CPU median of the tables above.",
    )


def peers_versions_table() -> str:
    """The packages of the peers' environment as the run found them, beside ours."""
    d = load(PEERS_FROM)
    ours = d.get("ours_versions", {})
    lines = ["| package | the peers' | ours |", "|---|---|---|"]
    for name, version in d["versions"].items():
        lines.append(f"| {name} | {version} | {ours.get(name, 'not installed')} |")
    return with_sources(lines, [PEERS_FROM])


def peers_checks_lines() -> str:
    """What the peers' side computes of each robot against Pinocchio and ours (the bench's
    ``checks``): Crocoddyl's forward dynamics against the ABA, Crocoddyl's RK4 against ours."""
    d = load(PEERS_FROM)
    checks = d["checks"]
    native = _and([f"{fmt(c['native_rk4']['difference'])} on {_robot_label(r)}" for r, c in checks.items()])
    vel = next(iter(checks.values()))["native_rk4"]["velocity"]
    grav = [c["gravity"] for c in checks.values()]
    worst = max(g["difference"] for g in grav)
    agree = "agree to the last bit (difference 0)" if worst == 0 else f"differ by up to {fmt(worst)} m/s²"
    return with_sources(
        [
            f"- One interval from the scenario's start, with every velocity at {vel:g} (m/s, rad/s) and "
            f"`u = u_ref`: Crocoddyl's RK4 and ours end in states that differ by {native} (largest entry).",
            f"- In the peers' environment, Crocoddyl's forward dynamics and Pinocchio's ABA {agree} at a random "
            "configuration at rest without torque, where gravity accelerates the arm's joints by up to "
            + _and([fmt(c["gravity"]["arm_acceleration"]) + f" rad/s² ({_robot_label(r)})" for r, c in checks.items()])
            + ".",
        ],
        [PEERS_FROM],
    )


def peers_reading_lines() -> str:
    """The bench's findings as sentences, computed from ``bench-peers.json``: whether the peers
    track alike, how fast each is against ours, what the callbacks and the floor cost, where a
    peer does better, what the passivity rows change and cost."""
    d = load(PEERS_FROM)
    cases = peers_cases(d)
    floors = d["floors"]
    out = [
        _peers_tracking(cases),
        *_peers_speed(cases),
        _peers_callbacks(cases, floors),
        _peers_wins(cases),
        _peers_passivity(cases),
        _peers_floor(cases, floors),
    ]
    return with_sources(out, [PEERS_FROM])


def _where(cases: dict, names: list[str]) -> str:
    """The cases ``names`` in words: "both 3R scenarios", "z1", ..."""
    robots = dict.fromkeys(cases[c][0]["robot"] for c in names)
    words = []
    for robot in robots:
        mine = [c for c in names if cases[c][0]["robot"] == robot]
        every = [c for c in cases if cases[c][0]["robot"] == robot]
        if len(every) > 1 and len(mine) == len(every):
            words.append(f"{'both' if len(every) == 2 else 'all'} {_robot_label(robot)} scenarios")
        elif len(every) > 1:
            words.append(_and([f"{_robot_label(robot)} {cases[c][0]['scenario']}" for c in mine]))
        else:
            words.append(_robot_label(robot))
    return _and(words)


def _peers_tracking(cases: dict) -> str:
    alike, apart = [], []
    for c, rs in cases.items():
        (alike if all(abs(r["czb_ratio"] - 1) <= PEERS_ALIKE for r in rs if _is_peer(r)) else apart).append(c)
    failed = sum(r["fail"] for rs in cases.values() for r in rs)
    fail = "No solver failed." if not failed else f"{failed} solves failed (the tables' failures column)."
    share = percent(PEERS_ALIKE)
    if not apart:
        return (
            f"- **Tracking is comparable.** Every peer's C_zeta_b is within {share} of ours in every case "
            f"({_span([r['czb_ratio'] for rs in cases.values() for r in rs if _is_peer(r)], 3)} times ours), so the "
            f"speed figures compare solvers that track alike. {fail}"
        )
    head = f"- **Tracking is comparable, except on {_where(cases, apart)}.**"
    if alike:
        ratios = [r["czb_ratio"] for c in alike for r in cases[c] if _is_peer(r)]
        head += (
            f" Every peer's C_zeta_b is within {share} of ours on {_where(cases, alike)} "
            f"({_span(ratios, 3)} times ours), so the speed figures there compare solvers that track alike."
        )
    for c in apart:
        ps = [r for r in cases[c] if _is_peer(r)]
        ratios = [r["czb_ratio"] for r in ps]
        head += f" On {_where(cases, [c])} the peers' C_zeta_b is {_span(ratios, 3)} times ours"
        if max(ratios) - min(ratios) <= PEERS_ALIKE / 2:
            head += (
                ": converged or not, every peer lands on about the same figure, so the difference comes from the "
                "problem they solve (Crocoddyl's formulation), not from the solver"
            )
        exact = [r for r in ps if r["solver"].startswith("exact-")]
        if not exact:
            probed = [k for k, rs in cases.items() if any(r["solver"].startswith("exact-") for r in rs)]
            if probed:
                fixed = all(
                    abs(r["czb_ratio"] - 1) <= PEERS_ALIKE
                    for k in probed
                    for r in cases[k]
                    if r["solver"].startswith("exact-")
                )
                head += (
                    f"; the exact formulation {'tracks as ours' if fixed else 'does not track as ours either'} on "
                    f"{_where(cases, probed)}, but it ran only there, so on {_where(cases, [c])} this is not checked"
                )
        head += "."
    return f"{head} {fail}"


def _fastest_peer(rs: list[dict]) -> dict:
    return min((r for r in rs if _is_peer(r)), key=lambda r: r["median"])


def _faster(ratio_span: list[float]) -> str:
    """ "ours is 5.4–5.6× faster" from the peers' time ratios (peer / ours)."""
    if min(ratio_span) >= 1:
        return f"ours is {_span(ratio_span)}× faster"
    if max(ratio_span) <= 1:
        return f"ours is {_span([1 / r for r in ratio_span])}× slower"
    return f"it takes {_span(ratio_span)} times our step"


def _peers_speed(cases: dict) -> list[str]:
    three = {c: rs for c, rs in cases.items() if _on_3r(rs)}
    arms = {c: rs for c, rs in cases.items() if not _on_3r(rs)}
    out = []
    if three:
        ours = [r["median"] for rs in three.values() for r in rs if r["solver"] == PEERS_OURS]
        fast = [_fastest_peer(rs) for rs in three.values()]
        names = sorted({r["solver"] for r in fast})
        line = (
            f"- **Speed, 3R.** Our default takes {_span(ours, 2, ' ms')} per step (CPU, median, in the interleaved "
            f"loop). The fastest peer, {_and([f'`{n}`' for n in names])}, takes {_span([r['median'] for r in fast], 2, ' ms')}: "
            f"{_faster([r['time_ratio'] for r in fast])}."
        )
        others = dict.fromkeys(
            r["solver"] for rs in three.values() for r in rs if _is_peer(r) and r["solver"] not in names
        )
        parts = []
        for name in others:
            mine = [r for rs in three.values() for r in rs if r["solver"] == name]
            parts.append(
                f"`{name}` ({_span([r['iters'] for r in mine])} linearizations per step) {_span([r['time_ratio'] for r in mine])}"
            )
        if parts:
            line += f" The others take, in times our step: {'; '.join(parts)}."
        out.append(line)
    if arms:
        parts = []
        for rs in arms.values():
            robot, scen = rs[0]["robot"], rs[0]["scenario"]
            ours = _solver(rs, PEERS_OURS)
            fast = _fastest_peer(rs)
            part = (
                f"on {robot} ours takes {fmt(ours['median'], 2)} ms and `{fast['solver']}` "
                f"{fmt(fast['median'], 2)} ms ({fmt(fast['time_ratio'], 2)} times ours)"
            )
            base = next((c for c, b in three.items() if b[0]["scenario"] == scen), None)
            if base is not None:
                o3 = _solver(three[base], PEERS_OURS)
                p3 = _solver(three[base], fast["solver"])
                if p3 is not None:
                    part += (
                        f"; from the 3R our step grew {fmt(ours['median'] / o3['median'], 2)}×, "
                        f"`{fast['solver']}`'s {fmt(fast['median'] / p3['median'], 2)}×"
                    )
            parts.append(part)
        three_ratio = [_fastest_peer(rs)["time_ratio"] for rs in three.values()]
        arm_ratio = [_fastest_peer(rs)["time_ratio"] for rs in arms.values()]
        trend = ""
        if three_ratio:
            trend = (
                " With the DoF the gap narrows: from the 3R the fastest peer's step grows less than ours."
                if max(arm_ratio) < min(three_ratio)
                else " The gap does not narrow with the DoF."
            )
        out.append(f"- **Speed, arms ({arms[next(iter(arms))][0]['scenario']}).**{trend} {_capital('; '.join(parts))}.")
    return out


def _peers_callbacks(cases: dict, floors: dict) -> str:
    three = [rs for rs in cases.values() if _on_3r(rs)] or list(cases.values())
    fast = [_fastest_peer(rs) for rs in three]
    name = fast[0]["solver"]
    outside = [r["alone"] for r in fast if r["alone"] is not None]
    line = (
        f"- **How much of that is the Python callbacks.** `{name}` spends {_span(outside, 2, ' ms')} of its "
        f"{_span([r['median'] for r in fast], 2, ' ms')} outside the Python bodies of its two callbacks: Crocoddyl's "
        "C++ work plus the dispatch of several hundred callback calls per iteration (16 per interval for each "
        "linearization, 8 per interval for each trial of the line search). The bound that does not depend on the "
        "callbacks is Crocoddyl's all-C++ floor (the floor table): "
    )
    it = [
        f"{fmt(f['crocoddyl']['fddp_iteration'] / f['hot']['step'], 2)} ({_robot_label(r)})" for r, f in floors.items()
    ]
    lin = [f"{fmt(f['crocoddyl']['linearization'] / f['qp_data'], 2)} ({_robot_label(r)})" for r, f in floors.items()]
    line += (
        f"one FDDP iteration there, without our resistance and costs, costs {_and(it)} times our whole step timed "
        f"alike (hot); one linearization {_and(lin)} times all of our QP data. There are two likely reasons, not "
        "measured apart: the generated stage code, with common subexpressions eliminated, and the frozen "
        "sensitivities (one ODE Jacobian per stage, against the exact Jacobians of 4 RK4 stages chained by Crocoddyl)."
    )
    return line


def _peers_wins(cases: dict) -> str:
    peers = [r for rs in cases.values() for r in rs if _is_peer(r)]
    base = {c: _solver(rs, PEERS_OURS) for c, rs in cases.items()}
    items = []
    native = [r for r in peers if not r["solver"].startswith("exact-")]
    fast = [_fastest_peer(rs) for rs in cases.values() if _on_3r(rs)]
    if fast:
        ratios = [r["czb_ratio"] for r in fast]
        how = "lower than" if max(ratios) < 1 else "higher than" if min(ratios) > 1 else "about"
        items.append(
            f"  - *Tracking.* With Crocoddyl's own formulation, `{fast[0]['solver']}`'s C_zeta_b on the 3R is "
            f'{_span(ratios, 3)} times ours ({how} ours; the 3R table\'s "/ ours").'
        )
    rel = [r["du"][2] / base[r["case"]]["du"][2] - 1 for r in native]
    if rel:
        more = sum(x > 0 for x in rel)
        who = (
            "Every peer on Crocoddyl's formulation varies"
            if more == len(rel)
            else f"On {more} of {len(rel)} peer rows on Crocoddyl's formulation the peer varies"
        )
        items.append(
            f"  - *Arm inputs.* {who} the arm's input more than ours "
            f"({_span([100 * x for x in rel if x > 0], 2, ' %')} more; du arm)."
            if more
            else "  - *Arm inputs.* No peer on Crocoddyl's formulation varies the arm's input more than ours."
        )
    exact = [r for r in peers if r["solver"].startswith("exact-")]
    if exact:
        same_du = all(math.isclose(r["du"][2], base[r["case"]]["du"][2], rel_tol=PEERS_ALIKE / 20) for r in exact)
        alike = all(abs(r["czb_ratio"] - 1) <= PEERS_ALIKE / 2 for r in exact)
        names = _and(sorted({f"`{r['solver']}`" for r in exact}))
        words = f"  - *What the formulation does.* {names}, exactly our formulation, "
        words += "varies the arm's input as ours" if same_du else "varies the arm's input otherwise than ours"
        words += f" and tracks with {_span([r['czb_ratio'] for r in exact], 3)} times our C_zeta_b"
        if same_du and alike:
            words += (
                ": the differences of the other peers come from Crocoddyl's formulation (one RK4 step per "
                "interval, the running cost integrated along it), not from the solver."
            )
        else:
            words += "."
        items.append(words)
    faster = [f"`{r['solver']}` on {r['case']}" for r in peers if r["time_ratio"] < 1]
    items.append("  - *Speed.* No peer is faster." if not faster else f"  - *Speed.* Faster than ours: {_and(faster)}.")
    return "\n".join(["- **Where a peer differs.**", *items])


def _peers_passivity(cases: dict) -> str:
    same, cost3, costa, share3, sharea = [], [], [], [], []
    for rs in cases.values():
        a = _solver(rs, PEERS_OURS)
        b = _solver(rs, PEERS_NOPASS)
        if b is None:
            continue
        same.append(
            all(
                math.isclose(x, y, rel_tol=PEERS_SAME, abs_tol=0)
                for x, y in zip([a["czb"], *a["du"]], [b["czb"], *b["du"]], strict=True)
            )
        )
        cost, share = (cost3, share3) if _on_3r(rs) else (costa, sharea)
        cost.append(a["median"] - b["median"])
        share.append(100 * (a["median"] - b["median"]) / a["median"])
    if not same:
        return "- **Passivity.** The run has no loop without the constraint."
    head = (
        "With and without the constraint our loops produced the same trajectory in every case (C_zeta_b and du "
        f"equal to {round(-math.log10(PEERS_SAME))} digits), so no passivity row changed a plan in these runs."
        if all(same)
        else f"With and without the constraint our loops differ in {sum(not s for s in same)} of {len(same)} cases."
    )
    costs = []
    if cost3:
        costs.append(f"{_span(cost3, 2, ' ms')} per step on the 3R ({_span(share3, 2, ' %')} of it)")
    if costa:
        costs.append(f"{_span(costa, 2, ' ms')} on the arms ({_span(sharea, 2, ' %')})")
    return f"- **Passivity.** {head} The rows cost {_and(costs)}."


def _peers_floor(cases: dict, floors: dict) -> str:
    names = [_robot_label(r) for r in floors]
    f = list(floors.values())
    ours = [r["iters"] for rs in cases.values() for r in rs if r["solver"] == PEERS_OURS]
    fddp = [x["crocoddyl"]["fddp_iteration"] / x["step"] for x in f]
    least = _and([fmt(x["floor"], 2) + f" ms on {n}" for x, n in zip(f, names)])
    hot = _and([fmt(x["hot"]["step"] / x["floor"], 2) + f"× ({n})" for x, n in zip(f, names)])
    multi = _and([percent(x["hot"]["multi_share"]) for x in f])
    loop = _and([fmt(x["step"] / x["floor"], 2) + f"× ({n})" for x, n in zip(f, names)])
    return "\n".join(
        [
            f"- **The floor.** One linearization of the horizon and one QP cost at least {least}. Our step timed "
            f"alike (hot) takes {hot} that, although {multi} of the starts take a second RTI iteration. "
            f"In the interleaved loop it takes {loop} its floor, and "
            f"one FDDP iteration of Crocoddyl's C++ costs {_span(fddp)} times our step: there every step of ours "
            "starts on caches that the plant and the other solvers used. Beyond the floor the step also does "
            '({doc}`design/rti`, "Where the time goes", has the 3R\'s step by phase):',
            f"  - further RTI iterations ({_span(ours)} linearizations per step);",
            "  - the passivity corrections (the QP re-solved);",
            "  - the parameters, the warm start and the plan's passivity rows of the step's statistics;",
            "  - the buffers' copies and the Python between the compiled calls.",
        ]
    )


# ----------------------------------------------------------------------------------------------
# the identification page

#: The shipped identified models: they are the fits' results files (``ssmm-pin identify`` wrote
#: them; the second line records its command).
MODELS = ROOT / "ssmm_pin" / "scenarios" / "models"
#: The paper's tests with the identified model, per world (``scripts/compare_models.py --results``).
MODELS_FROM = "models-{world}.json"
#: The columns of the identified-model tables: variant -> (header, the file pattern it is read
#: from, the controller's name there). The PID and the NMPC on the nominal model are the runs of
#: :data:`TABLE2_FROM`, which :func:`identified_runs` checks are the same runs.
ID_COLUMNS = {
    "pid": ("PID", TABLE2_FROM, "pid"),
    "nmpc": ("NMPC, nominal model", TABLE2_FROM, "nmpc"),
    "nmpc-identified": ("NMPC, identified model", MODELS_FROM, "nmpc-identified"),
    "ofnmpc-identified": ("offset-free NMPC, identified model", MODELS_FROM, "ofnmpc-identified"),
}
#: The columns of the runs with the identified model.
ID_IDENTIFIED = [c for c in ID_COLUMNS if c.endswith("-identified")]
#: The identified-model columns in a sentence.
ID_WORDS = {
    "nmpc-identified": "NMPC with the identified model",
    "ofnmpc-identified": "offset-free NMPC with the identified model",
}
#: The held-out prediction errors of a model file's ``[fit.errors]``: key -> what.
ERRORS = {
    "base_position_m": "base position [m]",
    "heading_rad": "heading [rad]",
    "arm_rad": "arm joints [rad]",
    "velocity": "velocity (all DoF, RMS)",
}


def model_files() -> dict[str, dict]:
    """The shipped model file of each world, read, with its ``path`` and the ``command`` its
    second line records.

    Raises:
        SystemExit: a world has no model file.
    """
    out = {}
    for world in WORLDS:
        path = MODELS / f"{world}.toml"
        if not path.is_file():
            raise SystemExit(f"{path.relative_to(ROOT)}: no such model file (ssmm-pin identify --excite writes it)")
        text = path.read_text()
        lines = text.splitlines()
        command = lines[1].split("`")[1] if len(lines) > 1 and "`" in lines[1] else "?"
        out[world] = {**tomllib.loads(text), "path": str(path.relative_to(ROOT)), "command": command}
    return out


def model_source_line(models: dict[str, dict]) -> str:
    """Where the identification tables' figures come from: each model file with its command, and
    what it does not record."""
    return _data_list(
        [
            f"- `{m['path']}`: `{m['command']}` (the file records the command, the logs fitted and held out, "
            "the fit's iterations and errors; not its commit, date or machine)"
            for m in models.values()
        ]
    )


def identified_values_table() -> str:
    """Each fitted parameter's nominal and identified value ± standard error, per world."""
    models = model_files()
    params = {w: m["parameters"] for w, m in models.items()}
    names = list(dict.fromkeys(n for p in params.values() for n in p))
    lines = [
        "| parameter | unit | nominal | " + " | ".join(WORLDS[w] for w in params) + " |",
        "|---|---|---|" + "---|" * len(params),
    ]
    for name in names:
        have = [p[name] for p in params.values() if name in p]
        nominals = sorted({fmt(h["nominal"]) for h in have})
        cells = [
            f"{fmt(p[name]['value'])} ± {fmt(p[name]['standard_error'], 2)}" if name in p else "-"
            for p in params.values()
        ]
        lines.append(f"| {name} | {have[0]['unit']} | {' / '.join(nominals)} | " + " | ".join(cells) + " |")
    return with_data(lines, model_source_line(models))


def identification_fit_table() -> str:
    """Per world, the fit: its logs, rollout length, Gauss-Newton iterations, the residuals' RMS
    before and after, and its wall time."""
    models = model_files()
    lines = [
        "| world | fitted / held-out logs | rollout [steps] | Gauss-Newton iterations | residual RMS, nominal → identified | fit and held-out check, wall time [s] |",
        "|---|---|---|---|---|---|",
    ]
    for world, m in models.items():
        f = m["fit"]
        lines.append(
            f"| {WORLDS[world]} | {', '.join(f['logs'])} / {', '.join(f['holdout'])} | {f['rollout_steps']} | "
            f"{f['iterations']} | {fmt(f['residual_rms_before'])} → {fmt(f['residual_rms_after'])} | "
            f"{fmt(f['errors']['fit_wall_time_s'])} |"
        )
    return with_data(lines, model_source_line(models))


def _horizons(errors: dict) -> list[str]:
    return sorted((k for k in errors["nominal"]), key=int)


def prediction_errors_table() -> str:
    """The held-out prediction errors of the nominal and the identified model, one step and a
    rollout ahead, per world, with their ratio."""
    models = model_files()
    errs = {w: m["fit"]["errors"] for w, m in models.items()}
    head = " | ".join(f"{WORLDS[w]}: nominal | identified | ratio" for w in errs)
    lines = [f"| held-out prediction error | {head} |", "|---|" + "---|" * (3 * len(errs))]
    first = next(iter(errs.values()))
    for h in _horizons(first):
        for key, what in ERRORS.items():
            cells = []
            for e in errs.values():
                a, b = e["nominal"][h][key], e["identified"][h][key]
                cells += [fmt(a), fmt(b), fmt(b / a if a else None)]
            lines.append(
                f"| {round(first['nominal'][h]['horizon_s'], 6):g} s ahead: {what} | " + " | ".join(cells) + " |"
            )
    return with_data(
        lines,
        model_source_line(models),
        "RMS over the rollout starts of the held-out log; ratio: identified / nominal.",
    )


def prediction_errors_lines() -> str:
    """Per world, the rollout-ahead base position and heading errors of the identified model as a
    share of the nominal's, and whether the one-step base position error shrinks."""
    out = []
    for world, m in model_files().items():
        e = m["fit"]["errors"]
        one, far = _horizons(e)[0], _horizons(e)[-1]
        share = {k: e["identified"][far][k] / e["nominal"][far][k] for k in ("base_position_m", "heading_rad")}
        step = e["identified"][one]["base_position_m"] / e["nominal"][one]["base_position_m"]
        out.append(
            f"- **{_capital(WORLDS[world])}**: {round(e['nominal'][far]['horizon_s'], 6):g} s ahead, the identified "
            f"model's base position error is {percent(share['base_position_m'])} of the nominal model's and its "
            f"heading error {percent(share['heading_rad'])}; one step ahead, its base position error is "
            f"{fmt(step)} times the nominal's ({'not smaller' if step >= 1 else 'smaller'})."
        )
    return "\n".join(out)


def _over_repeats(metrics: dict) -> dict:
    """A column's figures over the runs of its command (``repeats``; one run when the file has
    none): C_zeta_b's median and range, every run's C_zeta_a, the failed steps' range, the runs."""
    runs = metrics.get("repeats") or [metrics]
    zeta = sorted(r["C_zeta_b"] for r in runs)
    fails = [r["solver_failures"] for r in runs]
    return {
        "C_zeta_b": statistics.median(zeta),
        "C_zeta_b_range": (zeta[0], zeta[-1]),
        "C_zeta_a": [r["C_zeta_a"] for r in runs],
        "failures": (min(fails), max(fails)),
        "runs": len(runs),
    }


def identified_runs(world: str) -> tuple[dict[str, dict], dict[str, dict], list[str]]:
    """The paper's tests with and without the identified model in ``world``: per test each
    column's figures over its runs (:data:`ID_COLUMNS`, :func:`_over_repeats`), the tests'
    durations, and the files read.

    Raises:
        SystemExit: a file is missing, or the runs of :data:`TABLE2_FROM` are not those this table
            needs: another engine or gains files, an override the identified runs do not have, or
            other tests or lengths.
    """
    names = sorted({pattern.format(world=world) for _, pattern, _ in ID_COLUMNS.values()})
    files = {n: load(n) for n in names}
    ours, other = files[MODELS_FROM.format(world=world)], files[TABLE2_FROM.format(world=world)]
    a, b = ours["world"], other["world"]
    extra = set(a["overrides"]) - set(b["overrides"])
    lengths = {t: r["duration"] for t, r in ours["tests"].items()}
    if (
        a["engine"] != b["engine"]
        or a["gains"] != b["gains"]
        or extra
        or lengths != {t: r["duration"] for t, r in other["tests"].items()}
    ):
        raise SystemExit(
            f"gen_tables: docs/results/{TABLE2_FROM.format(world=world)} did not run the tests as "
            f"docs/results/{MODELS_FROM.format(world=world)} did (engine, gains, overrides {sorted(extra)}, "
            "tests and lengths): its PID and NMPC rows are not the same runs"
        )
    table = {
        test: {
            col: _over_repeats(files[pattern.format(world=world)]["tests"][test]["metrics"][name])
            for col, (_, pattern, name) in ID_COLUMNS.items()
        }
        for test in ours["tests"]
    }
    return table, lengths, names


def identified_tests_table(world: str) -> str:
    """C_zeta_b of each column of :data:`ID_COLUMNS` on the paper's tests in ``world``, the best
    in bold, and the identified-model runs' failed steps."""
    table, lengths, names = identified_runs(world)
    ident = ID_IDENTIFIED
    lines = [
        f"| {WORLDS[world]} | "
        + " | ".join(h for h, _, _ in ID_COLUMNS.values())
        + f" | failed steps ({' / '.join(ID_COLUMNS[c][0] for c in ident)}) |",
        "|---|" + "---|" * (len(ID_COLUMNS) + 1),
    ]
    for test, row in table.items():
        best = min(row, key=lambda c: row[c]["C_zeta_b"])
        cells = []
        for c, m in row.items():
            cell = f"**{fmt(m['C_zeta_b'])}**" if c == best else fmt(m["C_zeta_b"])
            spread = _span(m["C_zeta_b_range"], 3)
            cells.append(cell if "–" not in spread else f"{cell} ({spread})")
        fails = " / ".join("–".join(dict.fromkeys(f"{n:g}" for n in row[c]["failures"])) for c in ident)
        lines.append(f"| {test} ({lengths[test]:g} s) | " + " | ".join(cells) + f" | {fails} |")
    runs = {c: sorted({r[c]["runs"] for r in table.values()}) for c in ID_COLUMNS}
    each = "; ".join(f"{ID_COLUMNS[c][0]}: {' / '.join(map(str, n))}" for c, n in runs.items())
    return with_sources(
        lines,
        names,
        "C_zeta_b, the base's tracking error (lower is better): the median of the runs of each command, "
        f"in brackets their range where they differ, and the failed steps' range (runs per command: {each}).",
    )


def identified_tests_lines() -> str:
    """Per world: on how many tests the offset-free NMPC and the NMPC with the identified model
    track the base better than the PID (and by how much), how much better the NMPC tracks with
    the identified model than with the nominal one, the identified runs' C_zeta_a and failed
    steps."""
    out = []
    for world in WORLDS:
        table, _, _ = identified_runs(world)
        n = len(table)
        parts = []
        for col in ("ofnmpc-identified", "nmpc-identified"):
            ratios = {t: r["pid"]["C_zeta_b"] / r[col]["C_zeta_b"] for t, r in table.items()}
            wins = [t for t, x in ratios.items() if x > 1]
            by = f", by {_span([ratios[t] for t in wins], 2, '×')}" if wins else ""
            which = f" ({', '.join(wins)})" if wins and len(wins) < n else ""
            parts.append(
                f"the {ID_WORDS[col]} tracks the base better than the PID on {len(wins)} of {n} tests{which}{by}"
            )
        gain = {t: r["nmpc"]["C_zeta_b"] / r["nmpc-identified"]["C_zeta_b"] for t, r in table.items()}
        better = [t for t, x in gain.items() if x > 1]
        parts.append(
            f"the NMPC tracks it better with the identified model than with the nominal one on {len(better)} of {n}"
            + (f", by {_span([gain[t] for t in better], 2, '×')}" if better else "")
        )
        ident = ID_IDENTIFIED
        zeta_a = [z for r in table.values() for c in ident for z in r[c]["C_zeta_a"]]
        failing = [
            f"{t} ({'; '.join(ID_COLUMNS[c][0] for c in ident if r[c]['failures'][1])})"
            for t, r in table.items()
            if any(r[c]["failures"][1] for c in ident)
        ]
        parts.append(
            f"C_zeta_a of the identified-model runs is {_span(zeta_a)}; "
            + (f"steps failed on {', '.join(failing)}" if failing else "no step of theirs failed")
        )
        out.append(f"- **{_capital(WORLDS[world])}**: " + "; ".join(parts) + ".")
    return "\n".join(out)


def identified_steps_table() -> str:
    """The step times of the identified-model runs per world and controller: the range over the
    tests of the median, p99 and max (the step's wall clock)."""
    lines = [
        "| world | controller | step median [ms] | p99 [ms] | max [ms] | load average at the start |",
        "|---|---|---|---|---|---|",
    ]
    names, tests = [], set()
    for world in WORLDS:
        name = MODELS_FROM.format(world=world)
        d = load(name)
        names.append(name)
        tests.add(len(d["tests"]))
        load_avg = _load_average(d)
        for col in d["variants"]:
            ms = [t["metrics"][col] for t in d["tests"].values()]
            lines.append(
                f"| {WORLDS[world]} | {ID_COLUMNS[col][0] if col in ID_COLUMNS else col} | "
                f"{_span([m['solve_time_ms_median'] for m in ms])} | {_span([m['solve_time_ms_p99'] for m in ms])} | "
                f"{_span([m['solve_time_ms_max'] for m in ms])} | {fmt(load_avg)} |"
            )
    return with_sources(
        lines,
        names,
        f"Ranges over the {' / '.join(map(str, sorted(tests)))} tests (the first run of each command); the step's "
        "wall-clock time (parameters, warm start and solve), on two cores shared with other work.",
    )


# ----------------------------------------------------------------------------------------------
# the passivity study

#: The passivity modes in the order of the study's tables, and how the sentences name them.
PASSIVITY_MODES = {"false": "no constraint", "energy": '"energy"', "error": '"error"'}
#: The mode the NMPC runs by default (``NmpcParams.passivity``): the paper's row.
PASSIVITY_DEFAULT = "energy"
#: Two runs' figures "equal" when their relative difference is below this.
SAME = 1e-9


def _finite(values) -> list[float]:
    """``values`` that are figures (not None, not nan or inf), sorted."""
    return sorted(x for x in values if x is not None and math.isfinite(x))


def _median(values) -> float:
    """The median of the finite ``values`` (nan: none)."""
    v = _finite(values)
    return statistics.median(v) if v else math.nan


def _quantile(values, q: float) -> float:
    """The ``q`` quantile of ``values`` (linear between the order statistics, as numpy's)."""
    v = _finite(values)
    if not v:
        return math.nan
    pos = q * (len(v) - 1)
    lo = math.floor(pos)
    return v[lo] + (v[min(lo + 1, len(v) - 1)] - v[lo]) * (pos - lo)


def _g(x, digits: int = 3) -> str:
    """A figure to ``digits`` significant digits, an exponent where it is small ("-" for none)."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{digits}g}"


def _pct(x: float) -> str:
    """A signed change in percent, with a minus sign ("−1.5 %")."""
    return percent(x, "+.1f").replace("-", "−")


def _share(x: float) -> str:
    return percent(x, ".1f")


def _relative(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def _bound(x: float) -> str:
    """How far two figures agree whose relative difference is ``x``: "exactly", or "to a relative"
    and the power of ten at or above ``x`` ("to a relative 1e-12")."""
    return f"to a relative 1e{math.ceil(math.log10(x)):d}" if x > 0 else "exactly"


def _by_test_mode(d: dict) -> dict[tuple[str, str], dict]:
    """A study's runs by (test, passivity mode)."""
    return {(r["test"], r["mode"]): r for r in d["runs"]}


def _test_length(spec: dict, whole: str = "each at full length") -> str:
    """How much of each test a study ran: "the first 20 s of each", or ``whole``."""
    d = spec.get("duration")
    return f"the first {d:g} s of each" if d else whole


def passivity_finding_table() -> str:
    """Per shipped test, the paper's row ("energy") against none: how often its rows are on their
    bound at the returned plan, its corrections, and what it changes (``passivity-finding.json``)."""
    d = load("passivity-finding.json")
    by = _by_test_mode(d)
    lines = [
        "| test | steps with a row active at the plan | active rows per step (of N) | steps with corrections | "
        "C_zeta_b energy / false | max error [m] energy / false | mean abs Δτ_b per step [N m] energy / false | "
        "failed solves | step median [ms] energy / false |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for test in d["spec"]["tests"]:
        e, f = by[test, "energy"], by[test, "false"]
        lines.append(
            f"| {test} | {_share(e['active_steps'])} | {e['active_rows_mean']:.2f} of {e['horizon']} | "
            f"{_share(e['socs_steps'])} | {fmt(e['C_zeta_b'], 4)} / {fmt(f['C_zeta_b'], 4)} | "
            f"{fmt(e['max_error'])} / {fmt(f['max_error'])} | {fmt(e['du_tau_b'])} / {fmt(f['du_tau_b'])} | "
            f"{e['failures'] + f['failures']:g} | {fmt(e['step_ms'])} / {fmt(f['step_ms'])} |"
        )
    return with_sources(
        lines,
        ["passivity-finding.json"],
        f"The NMPC at its shipped settings on the {len(d['spec']['tests'])} shipped tests, "
        f"{_test_length(d['spec'])}, with the paper's row and without it.",
    )


def passivity_finding_lines() -> str:
    """Whether the paper's row was ever on its bound at the returned plan, and whether it changed
    a run's figures (``passivity-finding.json``)."""
    d = load("passivity-finding.json")
    energy = [r for r in d["runs"] if r["mode"] == "energy"]
    by = _by_test_mode(d)
    steps = sum(r["steps"] for r in energy)
    active = round(sum(r["active_steps"] * r["steps"] for r in energy))
    keys = ("C_zeta_b", "max_error", "du_tau_b", "du_F_b")
    worst = max(_relative(by[r["test"], "energy"][k], by[r["test"], "false"][k]) for r in energy for k in keys)
    where = "none" if active == 0 else f"{active}"
    same = (
        f"are the same with and without the row {_bound(worst)}"
        if worst < SAME
        else f"differ by up to {percent(worst, '.2g')} with and without the row"
    )
    return (
        f"On the shipped tests the paper's row is on its bound at the returned plan in {where} of "
        f"{steps} control steps, and C_zeta_b, the maximum error and the input variation {same} "
        "(the table below)."
    )


#: The energy balance's rows: the sample's key, the quantity, whether the row gives its minimum.
ENERGY_ROWS = (
    ("balance_residual", "symbolic dV/dt − (vᵀ B u − vᵀ R) [W]"),
    ("dissipation_rate", "dissipation vᵀ R [W]"),
    ("fine_balance_residual", "fine RK4: dV − (supplied − dissipated) [J]"),
    ("dissipated", "energy dissipated per interval [J]"),
    ("rk4_energy_error", "RK4's energy error per interval [J]"),
    ("trapezoid_error", "trapezoidal supply's error per interval [J]"),
    ("row", "the row V(F) − V(x) − trapezoid [J]"),
)


def _energy(d: dict) -> dict[str, list[float]]:
    return {k: [s[k] for s in d["energy_samples"]] for k, _ in ENERGY_ROWS}


def passivity_energy_table() -> str:
    """The energy balance on the plans' stages: median, 95 % and max of each quantity's absolute
    value, and the signed extremes that the argument needs (``passivity-finding.json``)."""
    d = load("passivity-finding.json")
    s, spec = _energy(d), d["spec"]
    lines = ["| quantity | median | 95 % | max | signed min / max |", "|---|---|---|---|---|"]
    for key, name in ENERGY_ROWS:
        a = [abs(v) for v in s[key]]
        lines.append(
            f"| {name} | {_g(_median(a))} | {_g(_quantile(a, 0.95))} | {_g(max(a))} | "
            f"{_g(min(s[key]))} / {_g(max(s[key]))} |"
        )
    n = len(d["energy_samples"])
    return with_sources(
        lines,
        ["passivity-finding.json"],
        f'Absolute values over {n} stages of the plans of the finding\'s "energy" runs '
        f"({_test_length(spec)}): every {spec['plan_every']}th control step's "
        f"plan, all its N stages, about {round(n / len(spec['tests']))} per test. Fine RK4: "
        f"{spec['fine_steps']} RK4 steps over the same interval, integrating the supplied and the "
        "dissipated energy along the way; the reference for RK4's energy error.",
    )


def passivity_energy_lines() -> str:
    """What the energy table shows, in sentences: the row's margin to its bound, the sign of the
    dissipation, the two errors against the energy friction takes out (``passivity-finding.json``)."""
    d = load("passivity-finding.json")
    s, eps = _energy(d), d["spec"]["eps"]
    n = len(s["row"])
    below = sum(r < eps - 1e-6 for r in s["row"])
    positive = sum(v > 0 for v in s["dissipation_rate"])
    covered = sum(
        abs(a) + abs(b) < c
        for a, b, c in zip(s["rk4_energy_error"], s["trapezoid_error"], s["dissipated"], strict=True)
    )
    rk4 = max(abs(v) for v in s["rk4_energy_error"])
    share = max(abs(r) / c for r, c in zip(s["balance_residual"], s["dissipation_rate"], strict=True) if c > 0)
    row = (
        f"Every stage's row is below its bound eps = {eps:g} J (its largest value: {_g(max(s['row']))} J)."
        if below == n
        else f"On {n - below} of {n} stages the row is within 1e-6 J of its bound eps = {eps:g} J or above it."
    )
    diss = (
        f"The dissipation is positive at every stage (minimum {_g(min(s['dissipation_rate']))} W)."
        if positive == n
        else f"The dissipation is positive at {positive} of {n} stages."
    )
    errors = (
        f"RK4's energy error is at most {_g(rk4)} J per interval, {'below' if rk4 < eps else 'above'} eps, and "
        f"the two errors together (RK4's and the trapezoidal rule's) are smaller than the energy that "
        f"friction takes out of the same interval on {'every stage' if covered == n else f'{covered} of {n} stages'}."
    )
    return (
        f"{row} {diss} {errors} The symbolic balance's residual is at most {percent(share, '.2g')} of the "
        "dissipation at its stage."
    )


def _sweep_cells(d: dict) -> dict[tuple[int, str], list[dict]]:
    cells: dict[tuple[int, str], list[dict]] = {}
    for r in d["runs"]:
        cells.setdefault((r["horizon"], r["mode"]), []).append(r)
    return cells


def _mean(rows: list[dict], key: str) -> float:
    return sum(r[key] for r in rows) / len(rows)


def _finished(rows: list[dict], key: str) -> list[float]:
    return [r[key] for r in rows if not r["diverged"] and r[key] is not None]


def _box(box, scale: float = 100, unit: str = " %") -> str:
    lo, hi = (f"{scale * v:+g}".replace("-", "−") if v else "0" for v in box)
    return f"{lo}…{hi}{unit}"


def _sweep_spec(d: dict) -> str:
    """The sweep's conditions: how many, how long, their bases and the boxes they are drawn from."""
    s = d["spec"]
    sets = f", every run with {', '.join(f'`{o}`' for o in s['sets'])}" if s["sets"] else ""
    text = (
        f"{s['conditions']} held-out conditions (seed {s['seed']}), {s['duration']:g} s each{sets}, "
        f"{len(d['runs'])} runs"
    )
    w = s.get("draws")
    if w:
        top = max(w["slip_levels"]) * w["slip_scale"][1]
        text += (
            f", on {_and(s['bases'])} in turn: mismatch drawn uniformly in "
            + ", ".join(f"{k.replace('_', ' ')} {_box(b)}" for k, b in w["mismatch"].items())
            + f"; the slip schedule's linear levels scaled by {_box(w['slip_scale'], 1, '').replace('+', '')} "
            f"(up to {top:.3g} m/s); angular slip {_box(w['angular_amplitude'], 1, ' rad/s').replace('+', '')} "
            f"from {_box(w['angular_start'], 100, ' %').replace('+', '')} of the run"
        )
    return text


def passivity_sweep_table() -> str:
    """Per horizon and mode on the held-out conditions: C_zeta_b, max error and input variation
    over the runs that finished, diverged runs, failed solves, step time and the shares of steps
    on the slack, with a row active and with corrections (``passivity-sweep.json``)."""
    d = load("passivity-sweep.json")
    cells = _sweep_cells(d)
    lines = [
        "| N | mode | runs | C_zeta_b median [IQR] | max error median [m] | mean abs Δτ_b per step, median [N m] | "
        "diverged | failed solves | step median [ms] | steps on the slack | steps with a row active | "
        "steps with corrections |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in sorted(d["spec"]["horizons"]):
        for m in PASSIVITY_MODES:
            rs = cells.get((n, m))
            if not rs:
                continue
            czb = _finished(rs, "C_zeta_b")
            lines.append(
                f"| {n} | {m} | {len(rs)} | {fmt(_median(czb), 4)} [{fmt(_quantile(czb, 0.25))}, "
                f"{fmt(_quantile(czb, 0.75))}] | {fmt(_median(_finished(rs, 'max_error')))} | "
                f"{fmt(_median(_finished(rs, 'du_tau_b')))} | {sum(int(r['diverged']) for r in rs)} | "
                f"{sum(r['failures'] or 0 for r in rs):g} | {fmt(_median(r['step_ms'] for r in rs))} | "
                f"{_share(_mean(rs, 'slack_steps'))} | {_share(_mean(rs, 'active_steps'))} | "
                f"{_share(_mean(rs, 'soc_steps'))} |"
            )
    return with_sources(
        lines,
        ["passivity-sweep.json"],
        f"{_sweep_spec(d)}. C_zeta_b, max error and Δτ_b: medians over the runs that did not "
        f"diverge (base farther than {d['spec']['diverged_m']:g} m from the reference), C_zeta_b "
        "with its interquartile range.",
    )


def _per_condition(d: dict, a: tuple[int, str], b: tuple[int, str], key: str = "C_zeta_b") -> list[tuple[float, float]]:
    """(a's, b's) ``key`` on each condition where both runs finished."""
    by = {(r["horizon"], r["mode"], r["condition"]): r for r in d["runs"]}
    out = []
    for c in d["conditions"]:
        ra, rb = by.get((*a, c["id"])), by.get((*b, c["id"]))
        if ra and rb and not ra["diverged"] and not rb["diverged"]:
            out.append((ra[key], rb[key]))
    return out


def _against(d: dict, a: tuple[int, str], b: tuple[int, str]) -> str:
    """a's median C_zeta_b against b's, the conditions where a is lower and the per-condition range."""
    cells = _sweep_cells(d)
    ma, mb = (_median(_finished(cells[x], "C_zeta_b")) for x in (a, b))
    pairs = _per_condition(d, a, b)
    rel = [x / y - 1 for x, y in pairs]
    return (
        f"{_pct(ma / mb - 1)} on the median ({fmt(ma, 4)} against {fmt(mb, 4)}), lower on {sum(r < 0 for r in rel)} "
        f"of the {len(pairs)} conditions (per condition from {_pct(min(rel))} to {_pct(max(rel))})"
    )


def passivity_sweep_lines() -> str:
    """The sweep in sentences: the short horizon's ``"error"`` row against the long horizon's
    default, the row's effect at each horizon, against the next horizon up, and the paper's row
    against none (``passivity-sweep.json``)."""
    d = load("passivity-sweep.json")
    cells = _sweep_cells(d)
    hs = sorted(n for n in d["spec"]["horizons"] if (n, "error") in cells and (n, "false") in cells)
    if not hs:
        return 'The sweep has no horizon with both the "error" row and no constraint.'
    short, long_ = hs[0] if 3 not in hs else 3, hs[-1]
    out = []
    czb = {k: _median(_finished(v, "C_zeta_b")) for k, v in cells.items()}
    step = {k: _median(r["step_ms"] for r in v) for k, v in cells.items()}
    default = (long_, PASSIVITY_DEFAULT) if (long_, PASSIVITY_DEFAULT) in cells else (long_, "false")
    ratio = czb[short, "error"] / czb[default]
    per = [x / y for x, y in _per_condition(d, (short, "error"), default)]
    verb = "does not close" if ratio > 1 else "closes"
    out.append(
        f'**At N = {short} the "error" row {verb} the gap to N = {long_}.** At N = {short} it changes C_zeta_b by '
        f"{_against(d, (short, 'error'), (short, 'false'))}. That leaves its median {fmt(ratio)}× the "
        f"N = {long_} NMPC's (default mode; per condition {fmt(min(per))}× to {fmt(max(per))}×, median "
        f"{fmt(_median(per))}×), at {fmt(step[short, 'error'] / step[default])}× its step time."
    )
    others = [n for n in hs if n != short]
    if others:
        out += ["", "At the other horizons the row changes C_zeta_b by:", ""]
        out += [f"- N = {n}: {_against(d, (n, 'error'), (n, 'false'))};" for n in others]
        out[-1] = out[-1][:-1] + "."
        out.append("")
    ups = [(n, m) for n, m in zip(hs, hs[1:], strict=False)]
    if ups:
        rs = [(n, m, czb[n, "error"] / czb[m, "false"]) for n, m in ups]
        word = "above" if all(r > 1 for _, _, r in rs) else "against"
        out.append(
            f"Its median C_zeta_b stays {word} that of the next horizon up without a constraint: "
            + ", ".join(f"{fmt(r)}× at N = {n} (against N = {m})" for n, m, r in rs)
            + "."
        )
    # the paper's row against none, per horizon
    same, differ = [], []
    for n in sorted(d["spec"]["horizons"]):
        pairs = _per_condition(d, (n, "energy"), (n, "false"))
        if not pairs:
            continue
        rel = [_relative(a, b) for a, b in pairs]
        if max(rel) < SAME:
            same.append((n, max(rel)))
        else:
            differ.append((n, max(rel), sum(r < SAME for r in rel), len(rel)))
    active = max((r["active_steps"] for r in d["runs"] if r["mode"] == "energy"), default=0.0)
    never = "never" if active == 0 else f"in at most {_share(active)} of a run's steps"
    parts = []
    if same:
        parts.append(
            f"at N = {_and([str(n) for n, _ in same])} its C_zeta_b equals no constraint's "
            f"{_bound(max(r for _, r in same))} on every run"
        )
    if differ:
        parts.append(
            f"at N = {_and([str(n) for n, *_ in differ])} it differs by up to "
            + _and([percent(r, ".2g") for _, r, _, _ in differ])
            + " (the same on "
            + _and([str(k) for *_, k, _ in differ])
            + f" of the {differ[0][3]} conditions)"
        )
    out.append(
        f'The paper\'s "energy" row: {"; ".join(parts)}; its rows are {never} on their bound at the returned plan.'
    )
    du = {m: [_median(_finished(cells[n, m], "du_tau_b")) for n in hs] for m in ("error", "false")}
    out.append(
        f'The inputs vary more with the "error" row: the median Δτ_b per step is {fmt(min(du["error"]))} to '
        f"{fmt(max(du['error']))} N m with it, {fmt(min(du['false']))} to {fmt(max(du['false']))} N m "
        "without a constraint."
    )
    failed = sum(r["failures"] or 0 for r in d["runs"])
    diverged = sum(int(r["diverged"]) for r in d["runs"])
    out.append(f"Of the {len(d['runs'])} runs, {diverged} diverged, with {failed:g} failed solves in all.")
    return "\n".join(out)


def _variant_settings(r: dict, run: bool = True) -> str:
    """A variant's settings: the horizon and solver (``run``), and the row's K, Λ and lateral share."""
    head = [f"N = {r['horizon']}", r["solver"]] if run else []
    if r["mode"] == "error":
        head += [f"K = {r['error_gain']:g}", f"Λ = {r['error_lambda']:g}"]
        head += [f"lateral {r['error_lateral']:g}"] if r["error_lateral"] else []
    return ", ".join(head)


def passivity_variants_table() -> str:
    """The single runs of the disturbed circle (``passivity-variants.json``): each group's runs
    with their settings, C_zeta_b, input variation of every input and failed solves."""
    d = load("passivity-variants.json")
    lines = [
        "| group | mode | settings | length [s] | C_zeta_b | mean abs Δu per step: τ_b [N m] / F_b [N] / arm, worst "
        "joint [N m] | failed solves | step median [ms] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in d["runs"]:
        du = r["du"]
        lines.append(
            f"| {r['group']} | {r['mode']} | {_variant_settings(r)} | {r['duration']:g} | {fmt(r['C_zeta_b'], 4)} | "
            f"{fmt(du[0])} / {fmt(du[1])} / {fmt(max(du[2:]))} | {r['failures']:g} | {fmt(r['step_ms'])} |"
        )
    return with_sources(
        lines,
        ["passivity-variants.json"],
        f"The NMPC on {d['spec']['scenario']}; K: `error_gain`, Λ: `error_lambda`, lateral: `error_lateral`.",
    )


def passivity_variants_lines() -> str:
    """The single runs in sentences: the best setting of the row at the short horizon against no
    constraint, and the RTI's input variation against the converged SQP's (``passivity-variants.json``)."""
    d = load("passivity-variants.json")
    out = []
    settings = [r for r in d["runs"] if r["group"] == "settings"]
    none = next((r for r in settings if r["mode"] == "false"), None)
    rows = [r for r in settings if r["mode"] == "error"]
    if none and rows:
        best = min(rows, key=lambda r: r["C_zeta_b"])
        n, length = none["horizon"], none["duration"]
        if best["C_zeta_b"] < none["C_zeta_b"]:
            verdict = f"the best of them ({_variant_settings(best, False)}) is {_pct(best['C_zeta_b'] / none['C_zeta_b'] - 1)}"
        else:
            verdict = (
                f"none of them reaches C_zeta_b without a constraint; the best ({_variant_settings(best, False)}) is "
                f"{_pct(best['C_zeta_b'] / none['C_zeta_b'] - 1)}"
            )
        out.append(
            f"At N = {n} over {length:g} s of the disturbed circle, with {len(rows)} settings of the row, {verdict} against no constraint (the table)."
        )
    solver = [r for r in d["runs"] if r["group"] == "solver"]
    rti = next((r for r in solver if r["mode"] == "error" and r["solver"] == "rti"), None)
    sqp = next((r for r in solver if r["mode"] == "error" and r["solver"] == "sqp"), None)
    free = next((r for r in solver if r["mode"] == "false"), None)
    if rti and sqp and free:
        worst = max(a / b for a, b in zip(rti["du"], sqp["du"], strict=True) if b > 0)
        fails = rti["failures"] + sqp["failures"]
        out.append(
            f"At N = {rti['horizon']}, the row's mean |Δτ_b| per step is {fmt(rti['du'][0])} N m with the RTI and "
            f"{fmt(sqp['du'][0])} N m with the SQP iterated to convergence, against {fmt(free['du'][0])} N m "
            f"without the row; the RTI's variation is at most {fmt(worst)}× the converged SQP's on every input, "
            f"its C_zeta_b differs by {_pct(rti['C_zeta_b'] / sqp['C_zeta_b'] - 1)} from the converged one's, "
            f"and {fails:g} solves failed (the table)."
        )
    return "\n".join(out)


def passivity_rnmpc_table() -> str:
    """The R-NMPC with each mode on the shipped tests (``passivity-rnmpc.json``)."""
    d = load("passivity-rnmpc.json")
    by = _by_test_mode(d)
    modes = [m for m in PASSIVITY_MODES if m in d["spec"]["modes"]]
    lines = [
        "| test | "
        + " | ".join(f"C_zeta_b {m}" for m in modes)
        + " | "
        + " | ".join(f"step median [ms] {m}" for m in modes)
        + " | failed solves |",
        "|---|" + "---|" * (2 * len(modes) + 1),
    ]
    for t in d["spec"]["tests"]:
        rs = [by[t, m] for m in modes]
        lines.append(
            f"| {t} | "
            + " | ".join(fmt(r["C_zeta_b"], 4) for r in rs)
            + " | "
            + " | ".join(fmt(r["solve_time_ms_median"]) for r in rs)
            + f" | {sum(r['solver_failures'] for r in rs):g} |"
        )
    return with_sources(
        lines,
        ["passivity-rnmpc.json"],
        f"The R-NMPC (the NMPC at its shipped settings with the ADRC, shipped gains) on the {len(d['spec']['tests'])} "
        f"shipped tests, {_test_length(d['spec'], 'at full length')}.",
    )


def passivity_rnmpc_lines() -> str:
    """Which mode the R-NMPC tracks best with, test by test (``passivity-rnmpc.json``)."""
    d = load("passivity-rnmpc.json")
    by = {k: r["C_zeta_b"] for k, r in _by_test_mode(d).items()}
    tests = d["spec"]["tests"]
    worst = max(_relative(by[t, "energy"], by[t, "false"]) for t in tests)
    energy = (
        f'The paper\'s "energy" row equals no constraint {_bound(worst)} on every test.'
        if worst < SAME
        else f'The paper\'s "energy" row differs from no constraint by up to {percent(worst, ".2g")}.'
    )
    rel = {t: by[t, "error"] / by[t, "false"] - 1 for t in tests}
    worse = [t for t in tests if rel[t] > 0]
    better = [t for t in tests if rel[t] < 0]
    parts = []
    if worse:
        parts.append(
            f"worse on {len(worse)} of the {len(tests)} tests ({_pct(min(rel[t] for t in worse))} to "
            f"{_pct(max(rel[t] for t in worse))} C_zeta_b)"
        )
    if better:
        parts.append(f"better on {len(better)} ({', '.join(f'{t} {_pct(rel[t])}' for t in better)})")
    return f'{energy} With "error" the R-NMPC is {" and ".join(parts) or "unchanged"}.'


#: Every table a page can hold: its name in the markers -> the function that writes it.
TABLES: dict[str, Callable[[], str]] = {
    "verdict": verdict_lines,
    "verdict-table": verdict_table,
    "paper-claims": claims_table,
    "paper-tests": paper_tests_table,
    "paper-tests-table2": lambda: paper_tests_table(TABLE2_FROM),
    "holding": holding_table,
    "tuning": tuning_table,
    "shipped-gains": shipped_gains_table,
    "tuning-commands": tuning_commands,
    "check-arms": check_arms_table,
    "bench-dynamics": bench_dynamics_table,
    "bench-plant": bench_plant_table,
    "bench-arms": bench_arms_table,
    "bench-tails": bench_tails_table,
    "peers-versions": peers_versions_table,
    "peers-checks": peers_checks_lines,
    "peers-3r": lambda: peers_table(arms=False),
    "peers-arms": lambda: peers_table(arms=True),
    "peers-floor": peers_floor_table,
    "peers-reading": peers_reading_lines,
    "id-values": identified_values_table,
    "id-fit": identification_fit_table,
    "id-errors": prediction_errors_table,
    "id-errors-lines": prediction_errors_lines,
    "id-tests-mujoco": lambda: identified_tests_table("mujoco"),
    "id-tests-pinocchio": lambda: identified_tests_table("pinocchio"),
    "id-tests-lines": identified_tests_lines,
    "id-steps": identified_steps_table,
    "passivity-finding": passivity_finding_table,
    "passivity-finding-lines": passivity_finding_lines,
    "passivity-energy": passivity_energy_table,
    "passivity-energy-lines": passivity_energy_lines,
    "passivity-sweep": passivity_sweep_table,
    "passivity-sweep-lines": passivity_sweep_lines,
    "passivity-variants": passivity_variants_table,
    "passivity-variants-lines": passivity_variants_lines,
    "passivity-rnmpc": passivity_rnmpc_table,
    "passivity-rnmpc-lines": passivity_rnmpc_lines,
}


# ----------------------------------------------------------------------------------------------
# the pages


def pages() -> list[Path]:
    """README.md and every page of the manual (not its build, not the results folder)."""
    docs = [p for p in sorted((ROOT / "docs").rglob("*.md")) if "_build" not in p.parts and RESULTS not in p.parents]
    return [ROOT / "README.md", *docs]


def render(text: str, where: str = "") -> str:
    """``text`` with every table region written anew.

    Raises:
        SystemExit: a region names no table of :data:`TABLES`.
    """
    bodies: dict[str, str] = {}

    def one(m: re.Match) -> str:
        name = m["name"]
        if name not in TABLES:
            raise SystemExit(f"{where}: <!-- table:{name} --> names no table (known: {', '.join(TABLES)})")
        if name not in bodies:
            bodies[name] = TABLES[name]()
        return f"{m.group(1)}{bodies[name]}\n{m.group(4)}"

    return REGION.sub(one, text)


def generated() -> dict[Path, str]:
    """Each page that has a table region, as this script writes it."""
    out = {}
    for page in pages():
        text = page.read_text()
        if "<!-- table:" in text:
            out[page] = render(text, str(page.relative_to(ROOT)))
    return out


# ----------------------------------------------------------------------------------------------
# the figure rule

#: The user pages: what the software does and measures, the studies among them. Only the design
#: notes and the changelog keep figures as they were measured (:data:`OUTSIDE_THE_RULE`).
USER_PAGES = (
    "README.md",
    "docs/architecture.md",
    "docs/index.md",
    "docs/getting-started.md",
    "docs/results.md",
    "docs/concepts/*.md",
    "docs/howto/*.md",
    "docs/reference/*.md",
    "docs/robustness.md",
    "docs/deviations.md",
    "docs/peers.md",
    "docs/identification.md",
    "docs/passivity.md",
)
#: The pages outside the rule, and why: each page of the manual is a user page or listed here.
OUTSIDE_THE_RULE = {
    "docs/design/*.md": "design notes (their measurements are kept as they were measured)",
    "docs/changelog.md": "the changelog (figures as measured when a change landed)",
}
#: The files whose number literals are constants a page may state: the paper's values, the
#: scenarios, the parameter dataclasses, the search boxes (not the tuned or identified gains).
CONSTANT_SOURCES = ("ssmm_pin/**/*.py", "ssmm_pin/scenarios/*.toml", "urdf/*.urdf")
#: Numbers the pages may state that no source file spells, each with its reason.
ALLOWED = {
    "±20 %": "the neighbour check's step (tuning.NEIGHBOUR_STEP = 0.2)",
    "5 %": "the failed-run share robustness.md guarantees",
    "3.11": "the Python version the package needs",
    "1200×": "the browser tests' frame, 1200 × 800 pixels (tests/test_viewer.py)",
}
NUMBER = r"[−-]?\d+(?:\.\d+)*"
UNITS = r"%|×|x\b|ms\b|µs\b|s\b|min\b|minutes?\b|hours?\b|MB\b|kB\b|m/s\b|rad/s\b|rad/m\b|rad\b|m\b|mm\b|N m\b|N\b|kg\b"
FIGURE = re.compile(rf"(?<![\w.±/])(?P<num>{NUMBER})(?:\s*[–-]\s*(?P<num2>{NUMBER}))?(?:\s*(?P<unit>{UNITS}))?")


@cache
def constants() -> frozenset[float]:
    """Every number literal of :data:`CONSTANT_SOURCES`, as a value."""
    values: set[float] = set()
    for pattern in CONSTANT_SOURCES:
        for path in ROOT.glob(pattern):
            for m in re.finditer(r"(?<![\w.])\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", path.read_text()):
                values.add(float(m.group()))
    return frozenset(values)


def prose(text: str) -> list[tuple[int, str]]:
    """The lines of a page that the rule reads, with their numbers: not in a code block, a table
    region or a generated key reference, without inline code, link targets and HTML comments."""
    out, fence, region = [], False, False
    for i, line in enumerate(text.splitlines(), 1):
        if line.startswith("```"):
            fence = not fence
            continue
        if re.match(r"<!-- (table:[\w-]+|keys:\w+ begin)", line):
            region = True
        if re.match(r"<!-- (/table|keys:\w+ end) -->", line):
            region = False
            continue
        if fence or region:
            continue
        line = re.sub(r"`[^`]*`", "", line)
        line = re.sub(r"\]\([^)]*\)|<!--.*?-->|\{\w+\}|<[^>]+>", "", line)
        out.append((i, line))
    return out


def unsourced_figures(text: str) -> list[tuple[int, str]]:
    """The figures of ``text`` (a page) that have no source: a figure is a number with a decimal
    point, or a number with a unit (``60 s``, ``2–11×``, ``22 %``), outside code, links and the
    generated regions; it has a source when every number of it is a constant (a literal of
    :data:`CONSTANT_SOURCES`) or the figure is in :data:`ALLOWED`. A measured result (a time, a
    percentage, a ratio, an index) belongs in a generated table, and the prose cites that table."""
    bad = []
    for i, line in prose(text):
        for m in FIGURE.finditer(line):
            nums = [n for n in (m["num"], m["num2"]) if n]
            unit = m["unit"]
            decimal = any("." in n for n in nums)
            if not decimal and unit is None:
                continue
            if m.group().strip() in ALLOWED or any(n.count(".") > 1 for n in nums):  # a version: 4.1.0
                continue
            values = [abs(float(n.replace("−", "-"))) for n in nums]
            if all(v in constants() for v in values):
                continue
            bad.append((i, m.group().strip()))
    return bad


def user_pages() -> list[Path]:
    return sorted({p for pattern in USER_PAGES for p in ROOT.glob(pattern)})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--check", action="store_true", help="exit 1 if a page is out of date or a figure has no source"
    )
    args = parser.parse_args(argv)
    pages_now = generated()
    stale = [page for page, text in pages_now.items() if page.read_text() != text]
    if args.check:
        for page in stale:
            print(f"{page.relative_to(ROOT)} is out of date: run python scripts/gen_tables.py", file=sys.stderr)
        figures = [(p, i, f) for p in user_pages() for i, f in unsourced_figures(p.read_text())]
        for page, i, fig in figures:
            print(
                f"{page.relative_to(ROOT)}:{i}: {fig!r} has no source (a generated table, or a constant)",
                file=sys.stderr,
            )
        return 1 if stale or figures else 0
    for page in stale:
        tmp = page.with_name(f".{page.name}.tmp")
        tmp.write_text(pages_now[page])
        tmp.replace(page)
    print(f"wrote {', '.join(str(p.relative_to(ROOT)) for p in stale) or 'nothing (up to date)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
