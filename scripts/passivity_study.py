"""What the passivity constraint does: measured (the modes of ``control.passivity``).

    python scripts/passivity_study.py finding --out runs/passivity [--duration S] [--tests a,b]
    python scripts/passivity_study.py sweep --out runs/passivity [--horizons 2,3,5,10,20]
        [--modes false,energy,error] [--conditions 20] [--duration 60] [--seed 31]
    python scripts/passivity_study.py rnmpc --out runs/passivity [--duration S]
    python scripts/passivity_study.py variants --out runs/passivity

Each takes ``--results PATH``: also write the results file that ``docs/passivity.md``'s tables
and sentences are generated from (``scripts/gen_tables.py``): ``docs/results/passivity-<what>.json``.

``finding``: the five shipped tests with the paper's constraint ("energy") and without it: how
often its rows are active at the plan (per step: rows on their bound; the first interval's), the
second-order corrections, what it changes (C_zeta_b, input variation, step time); and the energy
argument checked on the plans' stages: the prediction model's energy balance
``dV/dt = v^T B u - v^T R(x)`` (``R``: friction and ground resistance; ``v^T R >= 0``) evaluated
symbolically, and per interval the dissipated energy, RK4's energy error (the step's ``V(F) - V(x)``
against a 400-step RK4 of the same interval) and the trapezoidal rule's error on the supplied
energy, next to the row ``V(F) - V(x) - dt/2 (v + v')^T B u`` they add up to.
Writes ``finding.md``, ``finding.json``, ``energy.png``.

``sweep``: held-out conditions (random model mismatch and slip on the circle and lemniscate, seeded;
none of them a shipped test) for each horizon and mode: C_zeta_b, max base error, diverged runs
(base farther than 3 m from the reference, or a non-finite input), failed solves, step time, and
for "error" how often its soft row needed its slack. Resumable (``sweep.csv`` is rewritten after
each run). Writes ``sweep.md``, ``czb_vs_horizon.png``.

``rnmpc``: R-NMPC with each mode on the five tests. Writes ``rnmpc.md``.

``variants``: single runs of the disturbed circle: the "error" row's settings at N = 3, and the
RTI against the converged SQP with the row (``passivity_variants.py``). Writes ``variants.md``.

Long: run with ``nice -n 10``; one run at a time (the machine's cores are shared). The studies
are in ``passivity_finding.py``, ``passivity_sweep.py`` and ``passivity_variants.py`` beside this file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from passivity_common import MODES  # next to this file
from passivity_finding import finding
from passivity_sweep import sweep
from passivity_variants import variants
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control import make_controller
from ssmm_pin.errors import SsmmError
from ssmm_pin.files import provenance, write_results, write_text_atomic
from ssmm_pin.scenarios import available_scenarios, load_scenario
from ssmm_pin.studies.compare import controller_robot

#: The metrics of each R-NMPC run that the results file keeps.
RNMPC_METRICS = ("C_zeta_b", "max_position_error_b", "du_tau_b", "du_F_b", "solver_failures", "solve_time_ms_median")


def rnmpc(args, started: dict | None = None) -> int:
    """The R-NMPC with each mode on the tests; with ``args.results``, also the results file
    (``spec`` and, per test and mode, the run's metrics)."""
    robot = load_robot()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tests = args.tests.split(",") if args.tests else list(available_scenarios())
    runs: list[dict] = []
    lines = [
        "# R-NMPC with each passivity mode",
        "",
        "| test | "
        + " | ".join(f"C_zeta_b {m}" for m in MODES)
        + " | "
        + " | ".join(f"step [ms] {m}" for m in MODES)
        + " |",
        "|---" * (1 + 2 * len(MODES)) + "|",
    ]
    for name in tqdm(tests, desc="tests", unit="test"):
        scen = load_scenario(name)
        if args.duration:
            scen = scen.with_duration(args.duration)
        model_robot = controller_robot(scen, robot, out / "models")
        czb, step = [], []
        for key, mode in MODES.items():
            opts = {**scen.nmpc_options("rnmpc"), "passivity": mode}
            ctrl = make_controller("rnmpc", model_robot, scen.timing.control_period, adrc=scen.adrc, **opts)
            m = run(scen, ctrl, robot, progress=False).metrics
            runs.append({"test": name, "mode": key, "duration": scen.duration, **{k: m[k] for k in RNMPC_METRICS}})
            czb.append(f"{m['C_zeta_b']:.4g}")
            step.append(f"{m['solve_time_ms_median']:.2f}")
        lines.append(f"| {name} | " + " | ".join(czb) + " | " + " | ".join(step) + " |")
        tqdm.write(lines[-1])
    write_text_atomic(out / "rnmpc.md", "\n".join(lines) + "\n")
    if args.results:
        spec = {"tests": tests, "duration": args.duration, "modes": list(MODES)}
        write_results(args.results, {"spec": spec, "runs": runs}, started)
    print((out / "rnmpc.md").read_text())
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    f = sub.add_parser("finding", help="the paper's constraint on the five tests; the energy balance")
    f.add_argument("--out", default="runs/passivity")
    f.add_argument("--duration", type=float, default=None, help="shorten every test (default: full length)")
    f.add_argument("--tests", default="")
    s = sub.add_parser("sweep", help="horizon x mode on held-out mismatch and slip")
    s.add_argument("--out", default="runs/passivity")
    s.add_argument("--horizons", default="2,3,5,10,20")
    s.add_argument("--modes", default="false,energy,error")
    s.add_argument("--conditions", type=int, default=20)
    s.add_argument("--duration", type=float, default=60.0)
    s.add_argument("--seed", type=int, default=31)
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every run")
    r = sub.add_parser("rnmpc", help="R-NMPC with each mode on the five tests")
    r.add_argument("--out", default="runs/passivity")
    r.add_argument("--duration", type=float, default=None)
    r.add_argument("--tests", default="")
    v = sub.add_parser("variants", help="the error row's settings at N = 3, and RTI against converged SQP")
    v.add_argument("--out", default="runs/passivity")
    for p in (f, s, r, v):
        p.add_argument("--results", metavar="PATH", help="also write the results file (docs/results/passivity-*.json)")
    started = provenance(None if argv is None else [__file__, *argv])  # what a results file records
    args = ap.parse_args(argv)
    try:
        return {"finding": finding, "sweep": sweep, "rnmpc": rnmpc, "variants": variants}[args.what](args, started)
    except SsmmError as exc:
        print(f"passivity_study.py {args.what}: {exc}", file=sys.stderr)
        return exc.exit_status


if __name__ == "__main__":
    raise SystemExit(main())
