"""The NMPC with the nominal model, with an identified model, offset-free, and the R-NMPC, side
by side on the paper's five tests in one world; writes one run folder per (test, variant) and
REPORT.md with the indices and the step times.

    python scripts/compare_models.py --model runs/mujoco/model.toml --engine mujoco \\
        [--out runs/models-mujoco] [--duration S] [--tests a,b,...]

The identified model (``--model``, from ``ssmm-pin identify``) must come from other runs than
these (e.g. ``ssmm-pin identify --excite``): the tests are held out of the fit.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.files import write_text_atomic
from ssmm_pin.scenarios import available_scenarios, load_scenario
from ssmm_pin.scenarios.scenario import ENGINES
from ssmm_pin.studies.compare import run_one

#: The variants: folder name -> (controller, extra --set overrides; {model} is the model file).
VARIANTS = {
    "nmpc": ("nmpc", []),
    "nmpc-identified": ("nmpc", ["model.file={model}"]),
    "ofnmpc": ("ofnmpc", []),
    "rnmpc": ("rnmpc", []),
}
KEYS = ("C_zeta_b", "C_zeta_a", "C_u_b", "C_u_a", "solve_time_ms_median", "solve_time_ms_p95", "solver_failures")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", required=True, help="the identified model file (ssmm-pin identify --out)")
    ap.add_argument("--engine", choices=ENGINES, default="pinocchio")
    ap.add_argument("--out", default=None)
    ap.add_argument("--duration", type=float, default=None, help="shorten every test (default: full length)")
    ap.add_argument("--tests", default=",".join(available_scenarios()))
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args = ap.parse_args(argv)
    out = Path(args.out or f"runs/models-{args.engine}")
    robot = load_robot()
    tests = [t for t in args.tests.split(",") if t]
    variants = [v for v in args.variants.split(",") if v]
    table: dict[str, dict[str, dict]] = {}
    bar = tqdm(total=len(tests) * len(variants), desc=f"models on {args.engine}", unit="run")
    for test in tests:
        table[test] = {}
        for name in variants:
            ctrl, extra = VARIANTS[name]
            sets = [f"plant.engine={args.engine}", *(e.format(model=args.model) for e in extra)]
            scen = load_scenario(test, sets)
            if args.duration:
                scen = scen.with_duration(args.duration)
            t0 = time.perf_counter()
            res = run_one(scen, ctrl, robot, out / test / name, progress=False, figures=False)
            table[test][name] = {k: res.metrics[k] for k in KEYS} | {"wall_s": time.perf_counter() - t0}
            bar.update(1)
            (out / "summary.json").write_text(json.dumps(table, indent=2))
    bar.close()
    lines = [
        f"# NMPC variants on {args.engine}" + (f" ({args.duration:g} s per test)" if args.duration else ""),
        "",
        f"identified model: `{args.model}`",
        "",
    ]
    for key in KEYS:
        lines += [f"## {key}", "", "| test | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
        for test, row in table.items():
            lines.append(f"| {test} | " + " | ".join(f"{row[v][key]:.4g}" for v in variants) + " |")
        lines.append("")
    write_text_atomic(out / "REPORT.md", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
