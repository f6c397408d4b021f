"""The controllers with and without an identified prediction model, side by side on the paper's
five tests in one world; writes one run folder per (test, variant), REPORT.md with the indices
and the step times, and with ``--results`` the results file the identification page's tables of
these runs are generated from.

    python scripts/compare_models.py --model runs/mujoco/model.toml --engine mujoco \\
        [--out runs/models-mujoco] [--duration S] [--tests a,b,...] [--variants a,b,...] \\
        [--gains FILE ...] [--set KEY=VALUE ...] [--repeats N] [--results docs/results/models-mujoco.json]

The variants (:data:`VARIANTS`) are a controller on the world's nominal prediction model or on
the identified one (``--model``, from ``ssmm-pin identify``, given as ``model.file``); the default
runs :data:`DEFAULT_VARIANTS`. The identified model must come from other runs than these (e.g.
``ssmm-pin identify --excite``): the tests are held out of the fit.

``--gains`` and ``--set`` apply to every run, as in ``scripts/reproduce_paper.py`` (e.g.
``--gains paper``: the MPCs on Table 2's weights).

``--results PATH`` writes the command, date, machine and commit, the world (engine, gains,
overrides), the model file with the command its second line records, each variant's controller
and overrides, and per test its duration and every variant's metrics
(:data:`~ssmm_pin.closed_loop.metrics.REPORTED`; its control steps ``steps``, the times of
its failed steps ``failed_at_s`` [s] and its wall time ``wall_s``) of the first run, and
``repeats``: :data:`REPEATED` of every run (``--repeats``; the first run is the first entry).

Two runs of the same command are the same to the last bit in most tests; where a run amplifies
last-bit floating-point differences (which vary between processes) into another outcome,
``--repeats`` shows the spread.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.closed_loop.metrics import REPORTED
from ssmm_pin.files import provenance, write_results, write_text_atomic
from ssmm_pin.model.robot import Robot
from ssmm_pin.scenarios import available_scenarios, load_scenario
from ssmm_pin.scenarios.scenario import ENGINES, Scenario
from ssmm_pin.studies.compare import run_one

#: The variants: name -> (controller, extra --set overrides; {model} is the model file).
VARIANTS = {
    "pid": ("pid", []),
    "nmpc": ("nmpc", []),
    "nmpc-identified": ("nmpc", ["model.file={model}"]),
    "ofnmpc": ("ofnmpc", []),
    "ofnmpc-identified": ("ofnmpc", ["model.file={model}"]),
    "rnmpc": ("rnmpc", []),
    "rnmpc-identified": ("rnmpc", ["model.file={model}"]),
}
#: What runs without ``--variants``: the PID, and the NMPC on the nominal and the identified model,
#: and the offset-free NMPC on the identified one.
DEFAULT_VARIANTS = ("pid", "nmpc", "nmpc-identified", "ofnmpc-identified")
#: What each repeat of a run keeps (``--repeats``).
REPEATED = ("C_zeta_b", "C_zeta_a", "solver_failures", "failed_at_s", "solve_time_ms_median", "solve_time_ms_max")
#: The indices REPORT.md shows, one table each.
SHOWN = ("C_zeta_b", "C_zeta_a", "C_u_b", "C_u_a", "solve_time_ms_median", "solve_time_ms_p95", "solver_failures")


def _one_run(scen: Scenario, controller: str, robot: Robot, folder: Path) -> dict:
    """One run into ``folder``: its :data:`REPORTED` metrics, its control steps, the times of
    its failed steps [s] and its wall time [s]."""
    t0 = time.perf_counter()
    res = run_one(scen, controller, robot, folder, progress=False, figures=False)
    failed = np.asarray(res["failed"], dtype=bool)
    return {k: res.metrics[k] for k in REPORTED} | {
        "steps": int(failed.size),
        "failed_at_s": [float(t) for t in np.asarray(res["t"])[failed]],
        "wall_s": time.perf_counter() - t0,
    }


def model_command(path: str | Path) -> str | None:
    """The command a model file's second line records (``# Made by `...` ...``), or None."""
    lines = Path(path).read_text().splitlines()
    if len(lines) > 1 and "`" in lines[1]:
        return lines[1].split("`")[1]
    return None


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", required=True, help="the identified model file (ssmm-pin identify --out)")
    ap.add_argument("--engine", choices=ENGINES, default="pinocchio")
    ap.add_argument("--out", default=None, help="the run folders (default runs/models-<engine>)")
    ap.add_argument("--duration", type=float, default=None, help="shorten every test (default: full length)")
    ap.add_argument("--tests", default=",".join(available_scenarios()))
    ap.add_argument(
        "--variants", default=",".join(DEFAULT_VARIANTS), help=f"comma-separated, of: {', '.join(VARIANTS)}"
    )
    ap.add_argument("--gains", action="append", default=[], metavar="FILE", help="gains file(s) of every run")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every run")
    ap.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="run each (test, variant) this many times (default 1): runs that amplify last-bit "
        "floating-point differences between processes into another outcome show their spread",
    )
    ap.add_argument("--results", metavar="PATH", help="also write the results file (docs/results/models-*.json)")
    return ap


def main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    started = provenance(None if argv is None else [__file__, *argv])
    tests = [t for t in args.tests.split(",") if t]
    variants = [v for v in args.variants.split(",") if v]
    known = available_scenarios()
    for test in tests:
        if test not in known:
            ap.error(f"--tests: unknown test '{test}' (valid: {', '.join(known)})")
    for name in variants:
        if name not in VARIANTS:
            ap.error(f"--variants: unknown variant '{name}' (valid: {', '.join(VARIANTS)})")
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    if not Path(args.model).is_file():
        ap.error(f"--model: no such file '{args.model}' (a model file of ssmm-pin identify --out)")
    out = Path(args.out or f"runs/models-{args.engine}")
    world = [f"plant.engine={args.engine}", *args.set]
    scenarios = {
        (test, name): load_scenario(
            test, [*world, *(e.format(model=args.model) for e in VARIANTS[name][1])], gains=args.gains
        )
        for test in tests
        for name in variants
    }  # every scenario is read and checked before the first run
    if args.duration:
        scenarios = {key: scen.with_duration(args.duration) for key, scen in scenarios.items()}
    robot = load_robot()
    table: dict[str, dict] = {}
    bar = tqdm(total=len(scenarios) * args.repeats, desc=f"models on {args.engine}", unit="run")
    for (test, name), scen in scenarios.items():
        runs = []
        for k in range(args.repeats):
            folder = out / test / (name if k == 0 else f"{name}.{k + 1}")
            runs.append(_one_run(scen, VARIANTS[name][0], robot, folder))
            bar.update(1)
        row = table.setdefault(test, {"duration": scen.duration, "metrics": {}})
        row["metrics"][name] = runs[0] | {"repeats": [{k: r[k] for k in REPEATED} for r in runs]}
        write_text_atomic(out / "summary.json", json.dumps(table, indent=2))
    bar.close()
    lines = [
        f"# Controllers with and without the identified model on {args.engine}"
        + (f" ({args.duration:g} s per test)" if args.duration else ""),
        "",
        f"identified model: `{args.model}`",
        "",
    ]
    for key in SHOWN:
        lines += [f"## {key}", "", "| test | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
        for test, row in table.items():
            lines.append(f"| {test} | " + " | ".join(f"{row['metrics'][v][key]:.4g}" for v in variants) + " |")
        lines.append("")
    write_text_atomic(out / "REPORT.md", "\n".join(lines))
    print("\n".join(lines))
    if args.results:
        data = {
            "world": {"engine": args.engine, "overrides": list(args.set), "gains": list(args.gains)},
            "model": {"file": args.model, "command": model_command(args.model)},
            "repeats": args.repeats,
            "variants": {
                n: {"controller": VARIANTS[n][0], "overrides": [e.format(model=args.model) for e in VARIANTS[n][1]]}
                for n in variants
            },
            "tests": table,
        }
        write_results(args.results, data, started)
        print(f"results: {args.results} (the docs' tables: python scripts/gen_tables.py)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
